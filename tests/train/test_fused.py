"""train.fuse: the compiled losses fall back to their eager forms, and the step's shared pieces
(one loss over both states, the transforms computed once) equal the per-state terms."""

from __future__ import annotations

import logging

import pytest
import torch

from structuregs.losses.photometric import image_loss
from structuregs.model.parts import PartModel
from structuregs.model.types import OrientedBox
from structuregs.train import fused
from structuregs.train.fused import Fused, fuse_enabled
from structuregs.train.objective import structure_losses


def test_fuse_setting_is_on_for_cuda_only_by_default_and_checked():
    assert fuse_enabled("auto", torch.device("cuda"))
    assert not fuse_enabled("auto", torch.device("cpu"))
    assert fuse_enabled("on", torch.device("cpu"))
    assert not fuse_enabled("off", torch.device("cuda"))
    with pytest.raises(ValueError, match="train.fuse"):
        fuse_enabled("yes", torch.device("cpu"))


def test_a_function_that_cannot_compile_runs_eagerly_with_one_warning(monkeypatch, caplog):
    calls = []

    def broken(fn, **kw):
        def run(*a):
            calls.append(1)
            raise RuntimeError("no compiler here\nmore detail")

        return run

    monkeypatch.setattr(fused.torch, "compile", broken)
    pred = torch.rand(1, 12, 12, 3, requires_grad=True)
    gt = torch.rand(1, 12, 12, 3)
    f = Fused(image_loss, True)
    with caplog.at_level(logging.WARNING, logger="structuregs.train.fused"):
        a = f(pred, gt, 0.2)
        b = f(pred, gt, 0.2)
    assert f.failed == "RuntimeError: no compiler here"
    assert len(calls) == 1  # not retried after the failure
    assert sum("could not be compiled" in r.message for r in caplog.records) == 1
    assert torch.equal(a, image_loss(pred, gt, 0.2)) and torch.equal(a, b)


def test_no_compile_under_no_grad_or_when_off(monkeypatch):
    def forbidden(fn, **kw):
        raise AssertionError("torch.compile must not be called")

    monkeypatch.setattr(fused.torch, "compile", forbidden)
    x, y = torch.rand(1, 8, 8, 3), torch.rand(1, 8, 8, 3)
    with torch.no_grad():
        assert torch.equal(Fused(image_loss, True)(x, y, 0.2), image_loss(x, y, 0.2))
    assert torch.equal(Fused(image_loss, False)(x, y, 0.2), image_loss(x, y, 0.2))


def test_one_image_loss_over_both_states_is_the_sum_of_the_per_state_losses():
    g = torch.Generator().manual_seed(3)
    pred = [torch.rand(2, 20, 24, 3, generator=g) for _ in range(2)]
    gt = [torch.rand(2, 20, 24, 3, generator=g) for _ in range(2)]
    joint = 2 * image_loss(torch.cat(pred), torch.cat(gt), 0.2)
    separate = image_loss(pred[0], gt[0], 0.2) + image_loss(pred[1], gt[1], 0.2)
    assert torch.allclose(joint, separate, rtol=1e-6, atol=1e-7)


def test_structure_losses_of_both_states_equal_the_per_state_sums():
    from structuregs.losses.structure import coverage_loss, margin_loss

    g = torch.Generator().manual_seed(4)
    S, K, C = 2, 3, 2
    parts = torch.rand(S * K, C, 10, 12, generator=g)
    masks = (torch.rand(S * C, 10, 12, generator=g) > 0.5).float()
    cov, mar = structure_losses(parts, masks, S)
    cov_ref = mar_ref = torch.zeros(())
    for s in range(S):
        p, m = parts[s * K : (s + 1) * K], masks[s * C : (s + 1) * C]
        cov_ref = cov_ref + coverage_loss(1 - torch.prod(1 - p, dim=0), m)
        mar_ref = mar_ref + margin_loss(p, m)
    assert torch.allclose(cov, cov_ref, rtol=1e-6) and torch.allclose(mar, mar_ref, rtol=1e-6)


def _model() -> PartModel:
    rot = torch.linalg.qr(torch.randn(3, 3, generator=torch.Generator().manual_seed(1)))[0]
    boxes = [
        OrientedBox(center=[0.0, 0.0, 0.5], rotation=torch.eye(3).numpy(), half_extents=[0.4] * 3),
        OrientedBox(center=[0.5, 0, 0.5], rotation=rot.numpy(), half_extents=[0.1, 0.3, 0.2]),
    ]
    m = PartModel.from_boxes(boxes, gaussians_per_part=50, sh_degree=0)
    with torch.no_grad():
        m.structure["motion_quat"][0] = torch.tensor([0.9, 0.1, 0.3, -0.2])
        m.structure["motion_trans"][0] = torch.tensor([0.05, -0.02, 0.1])
    return m


def test_shared_transforms_are_computed_once_and_give_the_same_gradients():
    m = _model()

    def loss():
        means, cov = m.world_states([0, 1])
        c, R, h = m.boxes(1)
        return means.square().sum() + cov.sum() + (c.sum() + R.sum() + h.sum())

    plain = torch.autograd.grad(loss(), list(m.structure.values())[:5])
    with m.shared_transforms():
        assert m.box_transform()[1] is m.box_transform()[1]
        assert m.motion()[0] is m.motion()[0]
        shared = torch.autograd.grad(loss(), list(m.structure.values())[:5])
    assert m.box_transform()[1] is not m.box_transform()[1]  # no memo outside the block
    for a, b in zip(plain, shared):
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-6)
