"""Per-photo exposure in the fit: a colour transform per photo, learned with the Gaussians."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from helpers.stage_inputs import tiny_train_config
from helpers.synth import drawer_capture
from structuregs.capture.types import Capture, StateCapture, View
from structuregs.errors import FitError
from structuregs.train.exposure import PhotoExposure


def _exposed(cap: Capture, gains: np.ndarray) -> Capture:
    """The capture with photo i of state s scaled by gains[s, i] (per channel)."""
    states = []
    for s, st in enumerate(cap.states):
        views = []
        for i, v in enumerate(st.views):
            rgb = np.clip(v.rgb.astype(float) * gains[s, i], 0, 255).round().astype(np.uint8)
            views.append(View(v.name, rgb, v.mask, v.camera))
        states.append(StateCapture(st.name, views))
    return Capture(states=(states[0], states[1]), gt=cap.gt, meta=cap.meta)


def _gains(n: int, seed: int = 3) -> np.ndarray:
    """[2, n, 3] exposure (x0.6-1.1) times white balance (+-5 %), the anchor photo at 1."""
    rng = np.random.default_rng(seed)
    g = rng.uniform(0.6, 1.1, (2, n, 1)) * rng.uniform(0.95, 1.05, (2, n, 3))
    g[0, 0] = 1.0
    return g


def test_the_photos_gains_are_recovered_against_a_fixed_render():
    """The transform alone, fitted to photos that differ from a fixed render by their gains."""
    rng = np.random.default_rng(0)
    gains = torch.tensor(_gains(6)).float()
    bg = torch.zeros(3)
    ex = PhotoExposure([6, 6], "gain", "cpu")
    opt = torch.optim.Adam(ex.params, lr=2e-2)
    idx = torch.arange(6)
    masks = torch.tensor(rng.random((2, 6, 8, 8)) < 0.6).float()
    render = torch.tensor(rng.uniform(0.1, 0.8, (2, 6, 8, 8, 3))).float() * masks[..., None]
    target = render * gains[:, :, None, None, :]
    for _ in range(120):
        loss = 1e-3 * ex.penalty()
        for s in range(2):
            loss = loss + (ex.apply(render[s], s, idx, masks[s], bg) - target[s]).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    got = torch.stack([ex.gains(s) for s in range(2)])
    assert (got - gains).abs().max() < 0.03, (got - gains).abs().max()
    assert torch.equal(got[0, 0], torch.ones(3))  # the anchor stays at the identity


def test_the_transform_starts_at_the_identity_and_keeps_the_background():
    ex = PhotoExposure([2, 3], "affine", "cpu")
    colors = torch.rand(2, 4, 5, 3)
    bg = torch.tensor([0.2, 0.3, 0.4])
    masks = torch.zeros(2, 4, 5)
    idx = torch.tensor([0, 2])
    assert torch.allclose(ex.apply(colors, 1, idx, masks, bg), colors, atol=1e-6)
    with torch.no_grad():
        ex.params[1][:] = 0.5
    out = ex.apply(bg.expand(2, 4, 5, 3), 1, idx, masks, bg)
    assert torch.allclose(out, bg.expand_as(out))  # no light, no mask: the background as it was
    assert ex.penalty() > 0
    with pytest.raises(FitError, match="train.exposure = 'auto'"):
        PhotoExposure([1], "auto", "cpu")


def _cfg(steps: int, **kw):
    cfg = tiny_train_config(
        steps=steps,
        views_per_step=3,
        gaussians_per_part=60,
        structure_points=128,
        checkpoint_every=1000,
        exposure="gain",
    )
    return replace(cfg, lr=replace(cfg.lr, exposure=1e-2), **kw)


def test_a_fit_learns_and_writes_the_gains(tmp_path):
    """Through the trainer: the transforms get gradients, sit in the checkpoint and are
    reported per photo in train_info.json."""
    import json

    from structuregs.train.trainer import fit_capture

    cap, boxes = drawer_capture(n_views=4, size=20, n_gauss=400)
    cap = _exposed(cap, _gains(4))
    fit_capture(cap, _cfg(4), tmp_path / "fit", boxes=boxes)
    info = json.loads((tmp_path / "fit" / "train_info.json").read_text())
    rep = info["exposure"]
    assert rep["mode"] == "gain" and sorted(rep["gains"]) == ["end", "start"]
    ref = [s for s in rep["gains"]][0]
    got = np.array([g for st in rep["gains"].values() for g in st.values()])
    assert got.shape == (8, 3) and np.abs(got - 1).max() > 0  # learned, not left at 1
    assert len(rep["gains"][ref]) == 4
