"""What a fresh fit starts from: the device, the initial part boxes and motions, the training
data of both states and a new Trainer with its Gaussians placed and coloured."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch

from structuregs.capture.types import Capture
from structuregs.errors import FitError
from structuregs.model.parts import PartModel
from structuregs.model.types import OrientedBox, RigidMotion
from structuregs.train.config import TrainConfig
from structuregs.train.data import StateData, prepare_state, scene_scale
from structuregs.train.step import Trainer


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise FitError(
            "--device cuda was asked for but torch sees no CUDA device; use --device cpu"
        )
    if name not in ("cpu", "cuda"):
        raise FitError(f"unknown device {name!r}; choose auto, cpu or cuda")
    return torch.device(name)


def initial_boxes(
    capture: Capture, cfg: TrainConfig, save_to: Path | None = None, init=None
) -> tuple[list[OrientedBox], int, dict[int, RigidMotion], list[int]]:
    """Part boxes (base first) from ``structuregs.model.init`` (visual hull, motion cue, DBSCAN,
    OBB), the capture state they describe (the init's ``moving_state``; 0 for "both"), the
    motions measured on the point clouds ({part: T1}, only where accepted) and the parts among
    them measured on stereo points (see ``TrainConfig.keep_stereo_motions``).
    ``save_to``: also write them, with the init's diagnostics, as an init file there (the format
    of ``structuregs init``, reusable with ``fit --init``).
    ``init``: the ``InitConfig`` (default: its defaults); ``cfg.num_parts`` always applies.
    Raises FitError when ``cfg.num_parts`` exceeds the clusters found."""
    from structuregs.model.init import InitConfig, initialize_parts

    res = initialize_parts(capture, replace(init or InitConfig(), num_parts=cfg.num_parts))
    boxes = list(res.boxes)
    if cfg.num_parts is not None and len(boxes) < cfg.num_parts:
        raise FitError(
            f"--num-parts {cfg.num_parts} asked for, but the initialization found only {len(boxes)} parts "
            f"(base + {len(boxes) - 1} moving clusters); pass a smaller --num-parts"
        )
    state = res.diagnostics.get("moving_state", 0)
    state = state if state in (0, 1) else 0
    motions = {k: res.motions[k] for k in res.estimated_parts}
    released = sorted(motions) if res.motions_from_stereo else []
    if save_to is not None:
        from structuregs.model.init_io import save_init

        save_init(
            save_to, boxes, state, diagnostics=res.diagnostics, motions=motions, released=released
        )
    return boxes, state, motions, released


@torch.no_grad()
def init_colors_from_views(model: PartModel, data: StateData, max_views: int = 16) -> int:
    """Set sh0 of every Gaussian to the median color of the pixels its state-0 center projects
    to, over up to ``max_views`` views of ``data`` where that pixel is inside the mask. Returns
    how many Gaussians got a color (the others stay as they are)."""
    from structuregs.render.sh import rgb_to_sh

    means = model.world(0)[0].detach()
    V = len(data)
    idx = torch.linspace(0, V - 1, min(max_views, V)).round().long().unique()
    samples = torch.full((len(idx), means.shape[0], 3), float("nan"), device=means.device)
    for i, v in enumerate(idx.tolist()):
        W = data.viewmats[v]
        cam = means @ W[:3, :3].T + W[:3, 3]
        z = cam[:, 2]
        uvw = cam @ data.Ks[v].T
        u = torch.floor(uvw[:, 0] / z.clamp_min(1e-9)).long()
        w_ = torch.floor(uvw[:, 1] / z.clamp_min(1e-9)).long()
        ok = (z > 1e-6) & (u >= 0) & (u < data.width) & (w_ >= 0) & (w_ < data.height)
        uu, vv = u[ok], w_[ok]
        inside = data.masks[v, vv, uu] > 0.5
        sel = ok.nonzero().squeeze(-1)[inside]
        samples[i, sel] = data.images[v, vv[inside], uu[inside]]
    colored = ~torch.isnan(samples[..., 0]).all(0)
    med = torch.nanmedian(samples[:, colored], dim=0).values
    model.gaussians["sh0"][colored, 0] = rgb_to_sh(med.clamp(0, 1)).to(model.gaussians["sh0"].dtype)
    return int(colored.sum())


def prepare_data(
    capture: Capture, cfg: TrainConfig, ref: int, device: torch.device
) -> list[StateData]:
    """Both states' training data, the reference state first (the model's state 0)."""
    order = (0, 1) if ref == 0 else (1, 0)
    return [
        prepare_state(
            capture,
            s,
            cfg.image_size,
            device,
            cfg.background,
            cfg.crop_margin,
            cfg.structure_downscale,
        )
        for s in order
    ]


def new_trainer(
    capture: Capture,
    cfg: TrainConfig,
    boxes: Sequence[OrientedBox],
    motions: dict[int, RigidMotion] | None,
    ref: int,
    device: torch.device,
    released: Sequence[int] = (),
) -> Trainer:
    """A fresh Trainer: Gaussians in ``boxes`` (at the capture's state ``ref``), the given T1 set
    (those parts skip the motion search), colors from the reference views when configured.
    ``released``: parts of ``motions`` held only until the motion-search step (stereo points,
    ``TrainConfig.keep_stereo_motions``)."""
    data = prepare_data(capture, cfg, ref, device)
    boxes = list(boxes)
    if cfg.num_parts is not None and len(boxes) < cfg.num_parts:
        raise FitError(
            f"--num-parts {cfg.num_parts} asked for, but only {len(boxes)} initial boxes"
        )
    if cfg.num_parts is not None:
        boxes = boxes[: cfg.num_parts]
    gen = torch.Generator().manual_seed(cfg.seed)
    model = PartModel.from_boxes(
        boxes,
        cfg.gaussians_per_part,
        cfg.sh_degree,
        generator=gen,
        device=device,
        init_opacity=cfg.init_opacity,
        init_scale_factor=cfg.init_scale_factor,
    )
    motions = {k: m for k, m in (motions or {}).items() if 1 <= k < len(boxes)}
    for k, m in motions.items():
        model.set_motion(k, m.R, m.t)
    if cfg.init_colors:
        init_colors_from_views(model, data[0])
    tr = Trainer(model, data, cfg, scene_scale(capture), device)
    tr.search_parts = [k for k in range(1, len(boxes)) if k not in motions]
    if not cfg.keep_stereo_motions and cfg.schedule.motion_search_step > 0:
        tr.release_parts = sorted(k for k in released if k in motions)
    if not cfg.keep_measured_motions:  # given motions the gradient refines from step 0
        tr.hold_slides(sorted(motions))
    tr.reference_state = ref
    return tr
