"""Structure images and coverage/margin against analytic box silhouettes (convex hull of the
projected corners, pixel centers tested), with the project's torch rasterizer and, for one
cross-check, a dense reference rasterizer (tests/losses/_losses_refs.py)."""

import numpy as np
import pytest
import torch
from _losses_refs import cams_to_torch, dense_rasterization, orbit_cameras
from scipy.spatial.transform import Rotation

from structuregs.losses.sat import box_corners
from structuregs.losses.structure import (
    box_points_world,
    box_structure_images,
    canonical_sigma,
    coverage_loss,
    default_inset,
    margin_loss,
    render_structure,
    sample_canonical_points,
)
from structuregs.model.visual_hull import convex_silhouette

W = H = 48
N_POINTS = 2048
# Tolerances for a box that exactly fits its mask, per pixel of the silhouette's boundary band
# (mask pixels with a 4-neighbour outside plus outside pixels with a 4-neighbour inside). Not
# zero: the mask is binary at pixel centers while the structure image is antialiased by the
# splats and the rasterizer's 0.3 px^2 dilation, so the boundary is soft. Measured at 48x48,
# 2048 points: coverage 0.02-0.05, margin 0.19-0.29 (a ~0.5 px outward spill); a box 20% too
# small gives coverage 0.6, 20% too large gives margin 1.05.
EXACT_COVERAGE_TOL = 0.1
EXACT_MARGIN_TOL = 0.35


def boundary_fraction(masks: torch.Tensor) -> float:
    """Boundary-band pixels / all pixels of masks [C, H, W]."""
    from scipy import ndimage

    m = masks.numpy() > 0
    st = np.zeros((3, 3, 3), bool)
    st[1] = ndimage.generate_binary_structure(2, 1)
    ring = ndimage.binary_dilation(m, st) & ~ndimage.binary_erosion(m, st)
    return ring.sum() / ring.size


def _rasterizer():
    from structuregs.render import rasterization

    return lambda **kw: rasterization(**kw, backend="torch")


@pytest.fixture(scope="module")
def scene():
    cams = orbit_cameras(3, radius=3.0, width=W, height=H)
    V, K = cams_to_torch(cams, torch.float32)
    s = torch.tensor([[0.5, 0.3, 0.15]])
    R0 = torch.tensor(Rotation.from_rotvec([0.1, -0.2, 0.4]).as_matrix(), dtype=torch.float32)[None]
    t0 = torch.tensor([[0.1, -0.05, 0.05]])
    corners = box_corners(t0, R0, s)[0].double().numpy()
    masks = torch.tensor(
        np.stack([convex_silhouette(corners, c) for c in cams]), dtype=torch.float32
    )
    g = torch.Generator().manual_seed(0)
    pts = sample_canonical_points(N_POINTS, g, inset=default_inset(N_POINTS))
    return {"cams": cams, "V": V, "K": K, "s": s, "R0": R0, "t0": t0, "masks": masks, "pts": pts}


def _losses(sc, scale, R0=None, t0=None, R1=None, t1=None, fn=None):
    parts, union = box_structure_images(
        sc["pts"],
        scale,
        sc["R0"] if R0 is None else R0,
        sc["t0"] if t0 is None else t0,
        sc["V"],
        sc["K"],
        W,
        H,
        R1=R1,
        t1=t1,
        rasterize_fn=fn or _rasterizer(),
    )
    return coverage_loss(union, sc["masks"]), margin_loss(parts, sc["masks"]), parts, union


def test_exact_fit_is_near_zero_and_wrong_sizes_are_not(scene):
    assert scene["masks"].mean().item() > 0.05  # the box is well inside the images
    band = boundary_fraction(scene["masks"])
    cov, mar, _, union = _losses(scene, scene["s"])
    assert cov.item() < EXACT_COVERAGE_TOL * band
    assert mar.item() < EXACT_MARGIN_TOL * band
    # the interior of the silhouette is solid: pixels deep inside the mask are ~1
    from scipy import ndimage

    inner = torch.tensor(
        ndimage.binary_erosion(
            scene["masks"].numpy() > 0, iterations=2, structure=np.ones((1, 3, 3))
        )
    )
    assert inner.sum() > 50
    assert union[inner].min().item() > 0.98
    cov_s, mar_s, _, _ = _losses(scene, scene["s"] * 0.8)
    cov_e, mar_e, _, _ = _losses(scene, scene["s"] * 1.2)
    assert cov_s.item() > 0.4 * band and cov_s.item() > 4 * cov.item()
    assert mar_e.item() > 0.8 * band and mar_e.item() > 3 * mar.item()
    assert mar_s.item() < mar.item() and cov_e.item() < cov.item()


def test_fitting_box_minimizes_the_weighted_fit_loss(scene):
    # lambda_coverage = 100, lambda_margin = 50 (supplementary): the true size is the minimum
    def fit(f):
        cov, mar, _, _ = _losses(scene, scene["s"] * f)
        return 100 * cov.item() + 50 * mar.item()

    at = {f: fit(f) for f in (0.9, 1.0, 1.1)}
    assert at[1.0] < at[0.9] and at[1.0] < at[1.1], at


def test_gradients_reach_T0_and_T1(scene):
    s = (scene["s"] * 1.2).requires_grad_(True)
    R0 = scene["R0"].clone().requires_grad_(True)
    t0 = scene["t0"].clone().requires_grad_(True)
    R1 = torch.eye(3)[None].clone().requires_grad_(True)
    t1 = torch.zeros(1, 3, requires_grad=True)
    cov, mar, _, _ = _losses(scene, s, R0, t0, R1, t1)
    (100 * cov + 50 * mar).backward()
    for name, t in {"s": s, "R0": R0, "t0": t0, "R1": R1, "t1": t1}.items():
        assert torch.isfinite(t.grad).all(), name
        assert t.grad.abs().max() > 1e-4, name
    assert (s.grad > 0).all()  # too big: every half-extent should shrink
    s2 = (scene["s"] * 0.8).requires_grad_(True)
    cov, _, _, _ = _losses(scene, s2)
    cov.backward()
    assert (s2.grad < 0).all()  # too small: every half-extent should grow
    # moving the box off its mask: the gradient w.r.t. t1 points back
    t1 = torch.tensor([[0.15, 0.0, 0.0]], requires_grad=True)
    cov, mar, _, _ = _losses(scene, scene["s"], R1=torch.eye(3)[None], t1=t1)
    (cov + mar).backward()
    assert t1.grad[0, 0] > 0


def test_state1_equals_moved_box(scene):
    R1 = torch.tensor(Rotation.from_rotvec([0.0, 0.3, 0.2]).as_matrix(), dtype=torch.float32)[None]
    t1 = torch.tensor([[0.05, 0.1, -0.02]])
    _, _, p1, _ = _losses(scene, scene["s"], R1=R1, t1=t1)
    R0b = R1 @ scene["R0"]
    t0b = (R1 @ scene["t0"][..., None])[..., 0] + t1
    _, _, p0, _ = _losses(scene, scene["s"], R0=R0b, t0=t0b)
    assert (p1 - p0).abs().max().item() < 1e-4
    pts = box_points_world(
        scene["pts"][:5], scene["s"][0], scene["R0"][0], scene["t0"][0], R1[0], t1[0]
    )
    mu = scene["pts"][:5]
    expect = (R1[0] @ (scene["R0"][0] @ (scene["s"][0] * mu).T + scene["t0"][0][:, None])).T + t1[0]
    assert torch.allclose(pts, expect, atol=1e-6)


def test_union_of_two_boxes_and_per_part_images(scene):
    s = torch.tensor([[0.3, 0.3, 0.3], [0.3, 0.3, 0.3]])
    R0 = torch.eye(3).expand(2, 3, 3)
    t0 = torch.tensor([[-0.55, 0.0, 0.0], [0.55, 0.0, 0.0]])
    parts, union = box_structure_images(
        scene["pts"], s, R0, t0, scene["V"], scene["K"], W, H, rasterize_fn=_rasterizer()
    )
    assert parts.shape == (2, 3, H, W) and union.shape == (3, H, W)
    assert (union >= parts.max(0).values - 1e-6).all()
    assert torch.allclose(union, 1 - (1 - parts[0]) * (1 - parts[1]))
    # each box's own mask explains its own image
    for k in range(2):
        corners = box_corners(t0[k], R0[k], s[k]).double().numpy()
        mk = torch.tensor(
            np.stack([convex_silhouette(corners, c) for c in scene["cams"]]), dtype=torch.float32
        )
        assert margin_loss(parts[k : k + 1], mk).item() < EXACT_MARGIN_TOL * boundary_fraction(mk)
        assert coverage_loss(parts[k], mk).item() < EXACT_COVERAGE_TOL * boundary_fraction(mk)


def test_isotropic_points_and_reference_rasterizer_agree(scene):
    # a cube: isotropic world splats of radius sigma_c * s equal the canonical-isotropic ones
    s = torch.full((1, 3), 0.3)
    pts_w = box_points_world(scene["pts"][:1024], s, torch.eye(3)[None], torch.zeros(1, 3))
    radius = canonical_sigma(1024) * 0.3
    p_iso, _ = render_structure(
        pts_w, scene["V"], scene["K"], W, H, point_radius=radius, rasterize_fn=_rasterizer()
    )
    p_ref, _ = render_structure(
        pts_w, scene["V"], scene["K"], W, H, point_radius=radius, rasterize_fn=dense_rasterization
    )
    # the reference has no 3-sigma footprint cut (gsplat's radius), hence small local differences
    assert (p_iso - p_ref).abs().max().item() < 2e-2
    assert (p_iso - p_ref).abs().mean().item() < 1e-3
    corners = box_corners(torch.zeros(3), torch.eye(3), s[0]).double().numpy()
    mk = torch.tensor(
        np.stack([convex_silhouette(corners, c) for c in scene["cams"]]), dtype=torch.float32
    )
    assert coverage_loss(p_iso[0], mk).item() < EXACT_COVERAGE_TOL * boundary_fraction(mk)


def test_shape_checks(scene):
    with pytest.raises(ValueError, match="exactly one"):
        render_structure([scene["pts"]], scene["V"], scene["K"], W, H, rasterize_fn=_rasterizer())
    with pytest.raises(ValueError, match="Ks"):
        render_structure(
            [scene["pts"]],
            scene["V"],
            scene["K"][:1],
            W,
            H,
            point_radius=0.01,
            rasterize_fn=_rasterizer(),
        )
    with pytest.raises(ValueError, match="must match"):
        coverage_loss(torch.zeros(3, H, W), torch.zeros(3, H, W + 1))
    with pytest.raises(ValueError, match=r"\[K, C, H, W\]"):
        margin_loss(torch.zeros(3, H, W), torch.zeros(3, H, W))
    with pytest.raises(ValueError, match="R1 and t1"):
        box_points_world(scene["pts"], scene["s"], scene["R0"], scene["t0"], R1=torch.eye(3)[None])
    with pytest.raises(ValueError, match="inset"):
        sample_canonical_points(10, inset=1.0)


def test_fit_losses_alone_pull_a_wrong_box_onto_its_masks():
    """30 Adam steps on 100 coverage + 50 margin from a box that is too narrow, too deep and
    shifted: the box moves onto the object (32 px, 4 views, 1024 points resampled each step)."""
    cams = orbit_cameras(4, radius=3.0, width=32, height=32, elevations=(0.6, -0.2))
    V, K = cams_to_torch(cams, torch.float32)
    s_true, t_true, R0 = (
        torch.tensor([[0.5, 0.3, 0.2]]),
        torch.tensor([[0.1, -0.05, 0.05]]),
        torch.eye(3)[None],
    )
    corners = box_corners(t_true, R0, s_true)[0].double().numpy()
    masks = torch.tensor(
        np.stack([convex_silhouette(corners, c) for c in cams]), dtype=torch.float32
    )
    log_s = torch.log(torch.tensor([[0.3, 0.45, 0.3]])).requires_grad_(True)
    t0 = torch.tensor([[-0.1, 0.1, -0.05]], requires_grad=True)
    err0 = ((log_s.exp() - s_true).norm().item(), (t0 - t_true).norm().item())
    opt = torch.optim.Adam([log_s, t0], lr=3e-2)
    g = torch.Generator().manual_seed(0)
    for _ in range(30):
        pts = sample_canonical_points(1024, g, inset=default_inset(1024))
        parts, union = box_structure_images(
            pts, log_s.exp(), R0, t0, V, K, 32, 32, rasterize_fn=_rasterizer()
        )
        loss = 100 * coverage_loss(union, masks) + 50 * margin_loss(parts, masks)
        opt.zero_grad()
        loss.backward()
        opt.step()
    err = ((log_s.exp() - s_true).norm().item(), (t0 - t_true).norm().item())
    assert err[0] < 0.4 * err0[0] and err[1] < 0.3 * err0[1], (err0, err)
