import numpy as np
import torch

from helpers.synth import drawer_capture
from structuregs.train.data import prepare_state  # noqa: E402


def _project(K, V, X):
    c = V[:3, :3] @ X + V[:3, 3]
    uv = K @ c
    return uv[:2] / uv[2]


def test_crop_and_resize_keep_cameras_consistent_with_pixels():
    cap, boxes = drawer_capture(n_views=3, size=48, n_gauss=800)
    full = prepare_state(cap, 0, None, "cpu")
    crop = prepare_state(cap, 0, 24, "cpu", crop_margin=0.1, structure_downscale=2)
    assert crop.images.shape == (3, 24, 24, 3) and crop.struct_masks.shape == (3, 12, 12)
    assert (full.width, full.height) == (48, 48)
    X = np.asarray(boxes[1].center, float)  # the drawer center: inside the object mask
    for i in range(3):
        V = full.viewmats[i].double().numpy()
        u, v = _project(full.Ks[i].double().numpy(), V, X)
        uc, vc = _project(crop.Ks[i].double().numpy(), V, X)
        us, vs = _project(crop.struct_Ks[i].double().numpy(), V, X)
        # the same world point lands on the same image content (its mask value and color)
        m_full = full.masks[i, int(v), int(u)]
        m_crop = crop.masks[i, int(vc), int(uc)]
        assert m_full > 0.99 and m_crop > 0.9
        assert crop.struct_masks[i, int(vs), int(us)] > 0.9
        assert torch.allclose(
            full.images[i, int(v), int(u)], crop.images[i, int(vc), int(uc)], atol=0.15
        )
    # the crop keeps the whole object: mask area scales with the pixel area
    frac = crop.masks.sum() / full.masks.sum()
    assert 0.15 < float(frac) < 1.0
    assert crop.masks[:, 0, :].max() < 0.5 and crop.masks[:, :, -1].max() < 0.5  # margin around it
