import numpy as np
import pytest
import torch
from scipy import ndimage

from structuregs.losses.photometric import image_loss, l1_loss, ssim, ssim_map


def _ssim_reference(x: np.ndarray, y: np.ndarray) -> float:
    """Independent SSIM: scipy gaussian_filter (sigma 1.5, radius 5 = 11x11, zero padding)."""
    C1, C2 = 0.01**2, 0.03**2

    def f(a):
        return ndimage.gaussian_filter(a, sigma=(0, 1.5, 1.5, 0), truncate=5 / 1.5, mode="constant")

    mx, my = f(x), f(y)
    sx, sy, sxy = f(x * x) - mx**2, f(y * y) - my**2, f(x * y) - mx * my
    m = ((2 * mx * my + C1) * (2 * sxy + C2)) / ((mx**2 + my**2 + C1) * (sx + sy + C2))
    return float(m.mean())


@pytest.fixture
def images():
    g = torch.Generator().manual_seed(0)
    gt = torch.rand((2, 24, 20, 3), generator=g, dtype=torch.float64)
    pred = (gt + 0.1 * torch.randn(gt.shape, generator=g, dtype=torch.float64)).clamp(0, 1)
    return pred, gt


def test_identical_images_have_zero_loss(images):
    _, gt = images
    assert l1_loss(gt, gt).item() == 0.0
    assert ssim(gt, gt).item() == pytest.approx(1.0, abs=1e-10)
    assert image_loss(gt, gt).item() == pytest.approx(0.0, abs=1e-10)


def test_ssim_matches_independent_reference(images):
    pred, gt = images
    ours = ssim(pred, gt).item()
    ref = _ssim_reference(pred.numpy(), gt.numpy())
    assert ours == pytest.approx(ref, abs=1e-6)
    assert 0.5 < ours < 0.99  # a noisy copy: neither identical nor unrelated
    noisier = (gt + 0.3 * (pred - gt) / 0.1).clamp(0, 1)
    assert ssim(noisier, gt).item() < ours - 0.05


def test_image_loss_combination_and_unbatched(images):
    pred, gt = images
    lam = 0.2
    expect = (1 - lam) * (pred - gt).abs().mean() + lam * (1 - ssim(pred, gt))
    assert image_loss(pred, gt, lam).item() == pytest.approx(expect.item(), rel=1e-12)
    # [H, W, 3] == one camera of the batch
    single = image_loss(pred[0], gt[0])
    assert single.item() == pytest.approx(image_loss(pred[:1], gt[:1]).item(), rel=1e-12)
    assert ssim_map(pred, gt).shape == pred.shape


def test_image_loss_gradient_and_shape_checks(images):
    pred, gt = images
    p = pred.clone().requires_grad_(True)
    image_loss(p, gt).backward()
    assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0
    # one gradient step towards gt lowers the loss
    with torch.no_grad():
        q = p - 1e-3 * p.grad / p.grad.norm()
    assert image_loss(q, gt) < image_loss(pred, gt)
    with pytest.raises(ValueError, match="differ in shape"):
        image_loss(pred, gt[:, :10])
    with pytest.raises(ValueError):
        image_loss(pred[0, 0], gt[0, 0])
    with pytest.raises(ValueError, match="lambda_ssim"):
        image_loss(pred, gt, 1.5)


def test_shifted_slice_blur_gives_the_convolution_ssim_and_gradients(images):
    """blur="shifts" (the compiled trainer's form) against the grouped convolutions."""
    pred, gt = images
    pred = pred.clone().requires_grad_()
    ref = image_loss(pred, gt, 0.2)
    (g_ref,) = torch.autograd.grad(ref, pred)
    got = image_loss(pred, gt, 0.2, blur="shifts")
    (g_got,) = torch.autograd.grad(got, pred)
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(g_got, g_ref, rtol=1e-4, atol=1e-7)
    torch.testing.assert_close(
        ssim_map(pred, gt, blur="shifts"), ssim_map(pred, gt), rtol=1e-4, atol=1e-5
    )
    with pytest.raises(ValueError, match="blur"):
        ssim(pred, gt, blur="fft")
