import math

import numpy as np
import torch

from structuregs.model.parts import PartModel
from structuregs.model.types import OrientedBox
from structuregs.train.strategy import DensifyStrategy, duplicate, split


def _model(n=20, K=2, seed=0):
    boxes = [OrientedBox(np.zeros(3) + k, np.eye(3), np.array([0.2, 0.3, 0.1])) for k in range(K)]
    return PartModel.from_boxes(
        boxes, n, sh_degree=1, generator=torch.Generator().manual_seed(seed)
    )


def _opts(params):
    return {k: torch.optim.Adam([p], lr=1e-3) for k, p in params.items() if p.requires_grad}


def _prime_adam(params, opts):
    """One Adam step so every optimizer holds exp_avg / exp_avg_sq of the right shape."""
    loss = sum((p.float() ** 2).sum() for p in params.values() if p.requires_grad)
    loss.backward()
    for o in opts.values():
        o.step()


def test_children_inherit_part_id_and_optimizer_state_follows():
    m = _model()
    g = m.gaussians
    opts = _opts(g)
    _prime_adam(g, opts)
    state = {"grad2d": torch.arange(40.0), "count": torch.ones(40)}
    pid0 = g["part_ids"].clone()
    mask = torch.zeros(40, dtype=torch.bool)
    mask[[3, 25]] = True  # one of part 0, one of part 1
    duplicate(g, opts, state, mask)
    assert g["part_ids"].tolist() == pid0.tolist() + [0, 1]
    assert state["grad2d"][-2:].tolist() == [3.0, 25.0]
    for k, o in opts.items():
        st = o.state[g[k]]
        assert st["exp_avg"].shape == g[k].shape
        assert torch.all(st["exp_avg"][-2:] == 0)
    mask = torch.zeros(42, dtype=torch.bool)
    mask[[5, 30, 41]] = True  # parts 0, 1 and the duplicated part-1 Gaussian
    parents = g["part_ids"][mask].tolist()
    parent_scales = g["scales"][mask].clone()
    split(g, opts, state, mask, torch.Generator().manual_seed(0))
    assert len(g["means"]) == 42 - 3 + 6
    assert g["part_ids"][-6:].tolist() == parents * 2
    assert torch.allclose(g["scales"][-6:], (parent_scales - math.log(1.6)).repeat(2, 1))
    assert torch.tanh(g["means"]).abs().max() < 1.0  # children stay in the canonical cube
    assert m.counts() == [21 - 1 + 2, 21 - 2 + 4]
    for k, o in opts.items():
        assert o.state[g[k]]["exp_avg_sq"].shape == g[k].shape


def test_split_samples_children_in_canonical_space_of_the_parent():
    m = _model(n=1, K=1)
    g = m.gaussians
    with torch.no_grad():
        g["means"].zero_()
        g["scales"].fill_(math.log(0.05))
    opts = _opts(g)
    split(g, opts, {}, torch.tensor([True]), torch.Generator().manual_seed(1))
    mu = torch.tanh(g["means"])
    assert mu.shape == (2, 3)
    assert mu.abs().max() < 0.25  # ~N(0, 0.05^2) in canonical units, not world units
    assert not torch.allclose(mu[0], mu[1])


def _info(n, grad_value, width=32, height=32):
    means2d = torch.zeros(1, n, 2, requires_grad=True)
    (means2d * grad_value).sum().backward()
    return {
        "means2d": means2d,
        "radii": torch.ones(1, n, 2, dtype=torch.int32),
        "width": width,
        "height": height,
        "n_cameras": 1,
    }


def test_opacity_reset_fires_at_the_configured_step():
    strat = DensifyStrategy(refine_start_iter=10_000, reset_every=30, refine_stop_iter=100)
    m = _model()
    g = m.gaussians
    with torch.no_grad():
        g["opacities"].fill_(3.0)  # sigmoid ~ 0.95
    opts = _opts(g)
    state = strat.initialize_state(1.0)
    for step in range(0, 31):
        out = strat.step_post_backward(g, opts, state, step, [_info(40, 0.0)], m.world_scale_max)
        if step < 30:
            assert out["reset"] == 0 and torch.sigmoid(g["opacities"]).min() > 0.9, step
    assert out["reset"] == 1
    assert torch.sigmoid(g["opacities"]).max() <= 2 * strat.prune_opa + 1e-6
    # gsplat 1.5.3's condition never fires: this is the behaviour we fixed
    assert not (30 % 30 == 0 & 30 > 0)


def test_pruning_removes_transparent_gaussians_but_keeps_the_rest():
    strat = DensifyStrategy(refine_start_iter=0, refine_every=10, reset_every=0, grow_grad2d=1e9)
    m = _model()
    g = m.gaussians
    with torch.no_grad():
        g["opacities"].fill_(0.0)
        g["opacities"][[1, 2, 22]] = -10.0  # opacity 4.5e-5 < prune_opa
    keep_ids = [i for i in range(40) if i not in (1, 2, 22)]
    kept_means = g["means"][keep_ids].clone()
    opts = _opts(g)
    state = strat.initialize_state(1.0)
    out = strat.step_post_backward(g, opts, state, 10, [_info(40, 0.0)], m.world_scale_max)
    assert out["pruned"] == 3
    assert len(g["means"]) == 37 and m.counts() == [18, 19]
    assert torch.equal(g["means"], kept_means)
    assert torch.sigmoid(g["opacities"]).min() > 0.4


def test_high_gradient_gaussians_grow_and_max_gaussians_caps_growth():
    strat = DensifyStrategy(
        refine_start_iter=0,
        refine_every=1,
        reset_every=0,
        grow_grad2d=1e-3,
        grow_scale3d=1.0,
        max_gaussians=45,
    )
    m = _model()
    opts = _opts(m.gaussians)
    state = strat.initialize_state(1.0)
    out = strat.step_post_backward(m.gaussians, opts, state, 1, [_info(40, 1.0)], m.world_scale_max)
    assert out["duplicated"] == 5 and out["split"] == 0  # all small (scale3d 1.0), capped at 45
    assert m.num_gaussians == 45
