import math

import pytest
import torch

from structuregs.losses.extent import extent_loss


def test_extent_loss_value_and_gradients():
    s = torch.tensor([[1.0, 2.0, 4.0], [0.5, 0.5, 0.5]], dtype=torch.float64, requires_grad=True)
    beta = torch.tensor(
        [[0.0, 0.0, 0.0], [1.0, 0.0, -1.0]], dtype=torch.float64, requires_grad=True
    )
    L = extent_loss(s, beta)
    w1 = torch.softmax(beta[1].detach(), 0)
    expect = -(math.log(1) + math.log(2) + math.log(4)) / 3 - (w1 * math.log(0.5)).sum().item()
    assert L.item() == pytest.approx(expect, rel=1e-12)
    L.backward()
    # dL/ds = -w / s: negative (growing boxes lowers the loss), largest for the weighted axis
    assert (s.grad < 0).all()
    assert s.grad[0].tolist() == pytest.approx([-1 / 3, -1 / 6, -1 / 12])
    # gradient descent on beta moves weight towards the axis with the largest log-extent
    assert beta.grad[0, 2] < beta.grad[0, 0]
    # uniform boxes: beta has no effect
    assert beta.grad[1].abs().max() < 1e-12


def test_extent_loss_shapes():
    with pytest.raises(ValueError, match=r"\[K, 3\]"):
        extent_loss(torch.ones(3), torch.zeros(3))
    with pytest.raises(ValueError, match="must match"):
        extent_loss(torch.ones(2, 3), torch.zeros(1, 3))
