"""3DGS densification and pruning for canonical per-part Gaussians.

An equivalent of gsplat 1.5.3's ``DefaultStrategy`` (same statistics, thresholds and order:
accumulate the screen-space gradient of ``means2d``; every ``refine_every`` steps duplicate
small high-gradient Gaussians, split large ones, prune transparent and (after the first reset)
too large ones; reset opacities every ``reset_every`` steps) with three differences:

- the opacity reset fires (gsplat 1.5.3 tests ``step % reset_every == 0 & step > 0``, which
  Python parses as ``step % reset_every == (0 & step) > 0`` and is never true);
- splitting samples the children in the *canonical* frame of the part (mu = tanh(x)), then maps
  them back through atanh, so children stay inside their box; sizes are judged in the world
  (the largest std-dev of the world covariance, against ``grow_scale3d * scene_scale``);
- every per-Gaussian entry is carried along, including the non-trainable ``part_ids``:
  children inherit their parent's part. ``max_gaussians`` optionally caps growth (CPU preset).

The strategy is a frozen dataclass of settings; its running state is a plain dict the caller
owns (and checkpoints).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from structuregs.model.rotations import quat_to_rotmat

_ATANH_LIMIT = 0.999


@torch.no_grad()
def _update_params(
    params: dict[str, torch.Tensor],
    optimizers: dict[str, torch.optim.Optimizer],
    param_fn: Callable[[str, torch.Tensor], torch.Tensor],
    optim_fn: Callable[[str, torch.Tensor], torch.Tensor],
    names: list[str] | None = None,
) -> None:
    """Replace params[name] by param_fn(name, p) and remap its Adam moments with optim_fn."""
    for name in names if names is not None else list(params):
        p = params[name]
        new = param_fn(name, p)
        if p.requires_grad:
            new = torch.nn.Parameter(new, requires_grad=True)
        params[name] = new
        if name not in optimizers:
            continue
        opt = optimizers[name]
        for group in opt.param_groups:
            st = opt.state.pop(p, {})
            for k, v in list(st.items()):
                if k != "step" and isinstance(v, torch.Tensor) and v.shape == p.shape:
                    st[k] = optim_fn(k, v)
            group["params"] = [new]
            if st:
                opt.state[new] = st


@torch.no_grad()
def duplicate(params, optimizers, state, mask: torch.Tensor) -> None:  # mask [N] bool
    sel = torch.where(mask)[0]
    _update_params(
        params,
        optimizers,
        lambda name, p: torch.cat([p, p[sel]]),
        lambda k, v: torch.cat(
            [v, torch.zeros((len(sel), *v.shape[1:]), device=v.device, dtype=v.dtype)]
        ),
    )
    for k, v in state.items():
        if isinstance(v, torch.Tensor):
            state[k] = torch.cat([v, v[sel]])


@torch.no_grad()
def split(
    params, optimizers, state, mask: torch.Tensor, generator: torch.Generator | None = None
) -> None:
    """Replace each selected Gaussian by two children sampled from it, in canonical space."""
    sel = torch.where(mask)[0]
    rest = torch.where(~mask)[0]
    scales = params["scales"][sel].exp()  # [S, 3] canonical std-devs
    R = quat_to_rotmat(params["quats"][sel])  # [S, 3, 3]
    noise = torch.randn(2, len(sel), 3, generator=generator).to(scales.device)
    offsets = torch.einsum("nij,nj,bnj->bni", R, scales, noise)  # [2, S, 3]
    mu = torch.tanh(params["means"][sel])
    x_children = torch.atanh((mu + offsets).clamp(-_ATANH_LIMIT, _ATANH_LIMIT)).reshape(-1, 3)

    def param_fn(name: str, p: torch.Tensor) -> torch.Tensor:
        if name == "means":
            child = x_children
        elif name == "scales":
            child = torch.log(scales / 1.6).repeat(2, 1)
        else:
            child = p[sel].repeat((2,) + (1,) * (p.dim() - 1))
        return torch.cat([p[rest], child])

    _update_params(
        params,
        optimizers,
        param_fn,
        lambda k, v: torch.cat(
            [v[rest], torch.zeros((2 * len(sel), *v.shape[1:]), device=v.device, dtype=v.dtype)]
        ),
    )
    for k, v in state.items():
        if isinstance(v, torch.Tensor):
            state[k] = torch.cat([v[rest], v[sel].repeat((2,) + (1,) * (v.dim() - 1))])


@torch.no_grad()
def remove(params, optimizers, state, mask: torch.Tensor) -> None:
    keep = torch.where(~mask)[0]
    _update_params(params, optimizers, lambda n, p: p[keep], lambda k, v: v[keep])
    for k, v in state.items():
        if isinstance(v, torch.Tensor):
            state[k] = v[keep]


@torch.no_grad()
def reset_opacity(params, optimizers, value: float) -> None:
    """Clamp opacities to at most ``value`` (post-sigmoid) and zero their Adam moments."""
    logit = torch.logit(torch.tensor(float(value))).item()
    _update_params(
        params,
        optimizers,
        lambda n, p: p.clamp(max=logit),
        lambda k, v: torch.zeros_like(v),
        names=["opacities"],
    )


@dataclass(frozen=True)
class DensifyStrategy:
    """Settings of 3DGS densification (gsplat 1.5.3 DefaultStrategy defaults)."""

    prune_opa: float = 0.005
    """Gaussians with opacity below this are pruned."""
    grow_grad2d: float = 0.0002
    """Mean screen-space gradient (normalized to [-1, 1] NDC) above which a Gaussian grows."""
    grow_scale3d: float = 0.01
    """Growing Gaussians with world std-dev <= this x scene_scale are duplicated, else split."""
    prune_scale3d: float = 0.1
    """After the first reset, Gaussians with world std-dev above this x scene_scale are pruned."""
    refine_start_iter: int = 500
    refine_stop_iter: int = 15_000
    refine_every: int = 100
    reset_every: int = 3000
    """Opacity reset period (0 disables); resets happen at reset_every, 2*reset_every, ... <
    refine_stop_iter."""
    pause_refine_after_reset: int = 0
    max_gaussians: int = 0
    """Upper bound on the total number of Gaussians (0 = unbounded); the highest-gradient
    candidates grow first."""
    enabled: bool = True

    def initialize_state(self, scene_scale: float = 1.0) -> dict[str, Any]:
        return {"grad2d": None, "count": None, "scene_scale": float(scene_scale)}

    def step_pre_backward(self, info: dict) -> None:
        """Keep the gradient of the projected means (call before ``loss.backward()``)."""
        if self.enabled and info["means2d"].requires_grad:
            info["means2d"].retain_grad()

    @torch.no_grad()
    def update_state(self, state: dict, info: dict, n_gaussians: int) -> None:
        """Accumulate the screen-space gradient norm of one render (gsplat's normalization)."""
        g = info["means2d"].grad
        if g is None:
            return
        grads = g.detach().clone()  # [..., C, N, 2] (leading dimensions: a batched render)
        grads[..., 0] *= info["width"] / 2.0 * info["n_cameras"]
        grads[..., 1] *= info["height"] / 2.0 * info["n_cameras"]
        if state["grad2d"] is None:
            state["grad2d"] = torch.zeros(n_gaussians, device=grads.device)
            state["count"] = torch.zeros(n_gaussians, device=grads.device)
        radii = info["radii"]
        visible = (radii > 0).all(dim=-1).to(grads.dtype)  # radii [..., C, N, 2] -> [..., C, N]
        # dense sums over the cameras (and batch dimensions of a batched render); no boolean
        # indexing, which would wait for the GPU every step
        state["grad2d"] += (grads.norm(dim=-1) * visible).reshape(-1, n_gaussians).sum(0)
        state["count"] += visible.reshape(-1, n_gaussians).sum(0)

    def step_post_backward(
        self,
        params: dict[str, torch.Tensor],
        optimizers: dict[str, torch.optim.Optimizer],
        state: dict,
        step: int,
        infos: list[dict],
        world_scale_max: Callable[[], torch.Tensor],
        generator: torch.Generator | None = None,
    ) -> dict[str, int]:
        """Update statistics from this step's renders and refine; returns counts of what changed.

        world_scale_max: callable giving the largest world std-dev of every Gaussian [N].
        """
        out = {"duplicated": 0, "split": 0, "pruned": 0, "reset": 0}
        if not self.enabled or step >= self.refine_stop_iter:
            return out
        n = int(params["means"].shape[0])
        for info in infos:
            self.update_state(state, info, n)
        period = self.reset_every if self.reset_every > 0 else 10**12
        if (
            step > self.refine_start_iter
            and step % self.refine_every == 0
            and step % period >= self.pause_refine_after_reset
            and state["grad2d"] is not None
        ):
            out["duplicated"], out["split"] = self._grow(
                params, optimizers, state, world_scale_max, generator
            )
            out["pruned"] = self._prune(params, optimizers, state, step, world_scale_max)
            state["grad2d"].zero_()
            state["count"].zero_()
        if self.reset_every > 0 and step > 0 and step % self.reset_every == 0:
            reset_opacity(params, optimizers, value=self.prune_opa * 2.0)
            out["reset"] = 1
        return out

    @torch.no_grad()
    def _grow(self, params, optimizers, state, world_scale_max, generator) -> tuple[int, int]:
        grads = state["grad2d"] / state["count"].clamp_min(1)
        high = grads > self.grow_grad2d
        small = world_scale_max() <= self.grow_scale3d * state["scene_scale"]
        is_dupli, is_split = high & small, high & ~small
        if self.max_gaussians > 0:
            n = int(params["means"].shape[0])
            room = max(self.max_gaussians - n, 0)  # a duplicate or a split each adds one
            cand = torch.where(is_dupli | is_split)[0]
            if len(cand) > room:
                keep = cand[torch.argsort(grads[cand], descending=True)[:room]]
                chosen = torch.zeros_like(high)
                chosen[keep] = True
                is_dupli, is_split = is_dupli & chosen, is_split & chosen
        n_dupli, n_split = int(is_dupli.sum()), int(is_split.sum())
        if n_dupli:
            duplicate(params, optimizers, state, is_dupli)
            is_split = torch.cat(
                [is_split, torch.zeros(n_dupli, dtype=torch.bool, device=is_split.device)]
            )
        if n_split:
            split(params, optimizers, state, is_split, generator)
        return n_dupli, n_split

    @torch.no_grad()
    def _prune(self, params, optimizers, state, step, world_scale_max) -> int:
        is_prune = torch.sigmoid(params["opacities"].flatten()) < self.prune_opa
        if self.reset_every > 0 and step > self.reset_every:
            is_prune |= world_scale_max() > self.prune_scale3d * state["scene_scale"]
        # never empty a part completely: keep its most opaque Gaussian
        pid = params["part_ids"]
        for k in torch.unique(pid).tolist():
            members = pid == k
            if bool(is_prune[members].all()):
                idx = torch.where(members)[0]
                is_prune[idx[torch.argmax(params["opacities"][idx])]] = False
        n_prune = int(is_prune.sum())
        if n_prune:
            remove(params, optimizers, state, is_prune)
        return n_prune
