"""The batched step objective equals its per-state, per-part definition."""

import numpy as np
import pytest
import torch

from helpers.synth import drawer_capture
from structuregs.losses.structure import box_structure_images, coverage_loss, margin_loss  # noqa: E402
from structuregs.model.parts import PartModel  # noqa: E402
from structuregs.train.config import QUICK  # noqa: E402
from structuregs.train.data import prepare_state  # noqa: E402
from structuregs.train.objective import (  # noqa: E402
    canonical_structure_points,
    render_rgb,
    render_rgb_states,
    structure_terms,  # noqa: E402
)

DEVICES = [
    "cpu",
    pytest.param(
        "cuda",
        marks=[
            pytest.mark.gpu,
            pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA"),
        ],
    ),
]


def _setup(device):
    cap, boxes = drawer_capture(n_views=4, size=24, n_gauss=300)
    data = [prepare_state(cap, s, None, device) for s in (0, 1)]
    model = PartModel.from_boxes(
        boxes, 60, 1, generator=torch.Generator().manual_seed(0), device=device
    )
    th = 0.3  # a motion that is not the identity, so the two states differ
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    model.set_motion(1, R, np.array([0.05, -0.02, 0.01]))
    return data, model


@pytest.mark.parametrize("device", DEVICES)
@torch.no_grad()
def test_batched_structure_terms_equal_per_state_per_part_renders(device):
    """On CUDA both sides go through gsplat: its batched launch against one call per part."""
    data, model = _setup(device)
    pts = canonical_structure_points(256, torch.Generator().manual_seed(1)).to(device)
    views = [torch.tensor([0, 2], device=device), torch.tensor([1, 3], device=device)]
    got = structure_terms(
        model,
        [0, 1],
        [d.viewmats[v] for d, v in zip(data, views)],
        [d.struct_Ks[v] for d, v in zip(data, views)],
        [(d.struct_width, d.struct_height) for d in data],
        [d.struct_masks[v] for d, v in zip(data, views)],
        QUICK,
        pts,
    )
    s, R0, t0 = model.box_transform()
    R1, t1 = model.motion()
    want = {"coverage": 0.0, "margin": 0.0}
    for st, (d, v) in enumerate(zip(data, views)):
        parts, union = box_structure_images(
            pts,
            s,
            R0,
            t0,
            d.viewmats[v],
            d.struct_Ks[v],
            d.struct_width,
            d.struct_height,
            R1=R1 if st else None,
            t1=t1 if st else None,
            batch_parts=False,
        )
        want["coverage"] += float(coverage_loss(union, d.struct_masks[v]))
        want["margin"] += float(margin_loss(parts, d.struct_masks[v]))
    assert want["coverage"] > 1e-4 and want["margin"] > 1e-4  # boxes and masks disagree somewhere
    tol = 1e-6 if device == "cpu" else 1e-5
    for k in want:
        assert abs(float(got[k]) - want[k]) < tol * max(1.0, want[k]), (k, float(got[k]), want[k])


@pytest.mark.parametrize("device", DEVICES)
def test_both_states_in_one_rgb_call_equal_separate_renders(device):
    data, model = _setup(device)
    bg = torch.zeros(3, device=device)
    vms = [data[0].viewmats[:2], data[1].viewmats[1:3]]
    Ks = [data[0].Ks[:2], data[1].Ks[1:3]]
    sizes = [(d.width, d.height) for d in data]
    colors, metas = render_rgb_states(model, [0, 1], vms, Ks, sizes, 1, bg)
    assert len(metas) == 1 and metas[0]["means2d"].shape[:2] == (2, 2)
    for st in (0, 1):
        one, _, _ = render_rgb(model, st, vms[st], Ks[st], *sizes[st], 1, bg)
        assert one.amax() > 0.05
        torch.testing.assert_close(colors[st], one, rtol=1e-5, atol=1e-5)
    assert (colors[0] - colors[1]).abs().amax() > 0.05  # the moved part shows
