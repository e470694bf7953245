"""The StructureGS trainer: Adam over part Gaussians, T0 and T1 with the paper's loss schedule.

Each step renders both states (``views_per_step`` random views of each), adds the photometric
loss (from ``schedule.image_start``), coverage + margin of the structure images, the SAT contact
loss between the base box and every movable box and the extent regularizer (until
``contact_stop`` / ``extent_stop``), takes one Adam step and runs densification.

Folders: ``fit_capture(..., out=FIT_DIR)`` keeps its working state in ``FIT_DIR.partial/``
(``checkpoint.pt`` every ``checkpoint_every`` steps and on Ctrl-C, ``losses.csv``); at the end
the final folder is written atomically (config.json, parts.json, gaussians/, losses.csv,
checkpoint.pt) and the ``.partial`` folder is removed. ``resume=True`` continues from
``FIT_DIR.partial/checkpoint.pt`` (or from ``FIT_DIR/checkpoint.pt`` of a finished run, to
train for more steps).
"""

from __future__ import annotations

import csv
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch
from torch.profiler import record_function

from structuregs.capture.types import Capture
from structuregs.errors import FitError
from structuregs.io_utils import atomic_output_dir, write_json
from structuregs.model.parts import GAUSSIAN_KEYS, PartModel
from structuregs.model.types import FitResult, OrientedBox, RigidMotion
from structuregs.run_layout import (
    CHECKPOINT_FILE,
    INIT_FILE,
    LOSSES_FILE,
    PARTIAL_SUFFIX,
    TRAIN_CONFIG_FILE,
    TRAIN_INFO_FILE,
)
from structuregs.train.config import TrainConfig
from structuregs.train.data import StateData, prepare_state, scene_scale, validate_capture
from structuregs.train.objective import (
    canonical_structure_points,
    render_rgb,
    render_rgb_states,
    structure_terms,
)

CHECKPOINT = CHECKPOINT_FILE
LOSSES = LOSSES_FILE
INIT = INIT_FILE
LOSS_COLUMNS = (
    "step",
    "total",
    "image",
    "coverage",
    "margin",
    "contact",
    "extent",
    "num_gaussians",
)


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


def partial_dir(out: Path | str) -> Path:
    out = Path(out).resolve()
    return out.parent / f"{out.name}{PARTIAL_SUFFIX}"


def initial_boxes(
    capture: Capture, cfg: TrainConfig, save_to: Path | None = None, init=None
) -> tuple[list[OrientedBox], int, dict[int, RigidMotion]]:
    """Part boxes (base first) from ``structuregs.model.init`` (visual hull, motion cue, DBSCAN,
    OBB), the capture state they describe (the init's ``moving_state``; 0 for "both") and the
    motions measured on the point clouds ({part: T1}, only where accepted).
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
    if save_to is not None:
        from structuregs.model.init_io import save_init

        save_init(save_to, boxes, state, diagnostics=res.diagnostics, motions=motions)
    return boxes, state, motions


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


class Trainer:
    """Owns the model, its optimizers, the densification state and the loop state."""

    def __init__(
        self,
        model: PartModel,
        data: Sequence[StateData],
        cfg: TrainConfig,
        scene_scale: float,
        device: torch.device,
    ) -> None:
        self.model, self.data, self.cfg, self.device = model, list(data), cfg, device
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.strategy = cfg.densify
        self.strategy_state = self.strategy.initialize_state(scene_scale=scene_scale)
        self.background = torch.tensor(cfg.background, dtype=torch.float32, device=device)
        self.step = 0
        self.reference_state = 0
        self.search_report: list[dict] = []
        self.search_parts: list[int] = list(range(1, model.num_parts))
        """Movable parts whose T1 the render-based motion search sets (the others were given one)."""
        self.losses: list[dict] = []
        self.optimizers = self._make_optimizers()

    # ------------------------------------------------------------------ optimizers
    def _base_lrs(self) -> dict[str, float]:
        lr = self.cfg.lr
        return {
            "means": lr.means,
            "scales": lr.scales,
            "quats": lr.quats,
            "opacities": lr.opacities,
            "sh0": lr.sh0,
            "shN": lr.shN,
            "box_log_scale": lr.box,
            "box_quat": lr.box,
            "box_trans": lr.box,
            "motion_quat": lr.motion,
            "motion_trans": lr.motion,
            "extent_beta": lr.extent_beta,
        }

    def _make_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        lrs = self._base_lrs()
        opts = {}
        for k, p in list(self.model.gaussians.items()) + list(self.model.structure.items()):
            if p.requires_grad:  # fused: one kernel per parameter on CUDA, where launches add up
                opts[k] = torch.optim.Adam([p], lr=lrs[k], eps=1e-15, fused=p.device.type == "cuda")
        return opts

    def _set_lrs(self, step: int) -> None:
        frac = step / max(1, self.cfg.steps)
        lrs = self._base_lrs()
        lrs["means"] *= self.cfg.lr.means_final**frac
        for k in ("box_log_scale", "box_quat", "box_trans", "motion_quat", "motion_trans"):
            lrs[k] *= self.cfg.lr.structure_final**frac
        for k, opt in self.optimizers.items():
            for g in opt.param_groups:
                g["lr"] = lrs[k]

    def gaussian_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {k: v for k, v in self.optimizers.items() if k in GAUSSIAN_KEYS}

    # ------------------------------------------------------------------ one step
    def _sample_views(self, n_views: int) -> torch.Tensor:
        k = min(self.cfg.views_per_step, n_views)
        return torch.randperm(n_views, generator=self.generator)[:k]

    def _upload(self, t: torch.Tensor) -> torch.Tensor:
        """A small CPU tensor to the training device. On CUDA through pinned memory and without
        blocking: a copy from pageable memory would wait for all queued GPU work every step."""
        if self.device.type != "cuda":
            return t.to(self.device)
        return t.pin_memory().to(self.device, non_blocking=True)

    def train_step(self) -> dict:
        cfg, w, sch, step = self.cfg, self.cfg.weights, self.cfg.schedule, self.step
        model = self.model
        self._set_lrs(step)
        use_image = step >= sch.image_start and w.image > 0
        use_structure = (sch.structure_stop <= 0 or step < sch.structure_stop) and (
            w.coverage > 0 or w.margin > 0
        )
        use_contact = step < sch.contact_stop and w.contact > 0 and model.num_parts > 1
        use_extent = step < sch.extent_stop and w.extent > 0
        sh_degree = min(cfg.sh_degree, step // max(1, sch.sh_degree_interval))
        search = sch.motion_search_step > 0 and bool(self._parts_to_search())
        warmup = search and step < sch.motion_search_step
        if search and step == sch.motion_search_step:
            self._motion_search(sh_degree)
        terms = {
            k: torch.zeros((), device=self.device)
            for k in ("image", "coverage", "margin", "contact", "extent")
        }
        infos: list[dict] = []
        points = self._upload(canonical_structure_points(cfg.structure_points, self.generator))
        # the reference state only during the warm-up before the motion search
        states = [s for s in range(len(self.data)) if not (warmup and s == 1)]
        views = {s: self._upload(self._sample_views(len(self.data[s]))) for s in states}
        if use_image:
            from structuregs.losses.photometric import image_loss

            with record_function("sgs/render_rgb"):
                renders, infos = render_rgb_states(
                    model,
                    states,
                    [self.data[s].viewmats[views[s]] for s in states],
                    [self.data[s].Ks[views[s]] for s in states],
                    [(self.data[s].width, self.data[s].height) for s in states],
                    sh_degree,
                    self.background,
                    cfg.backend,
                )
            for meta in infos:
                self.strategy.step_pre_backward(meta)
            with record_function("sgs/image_loss"):
                for s, colors in zip(states, renders):
                    terms["image"] = terms["image"] + image_loss(
                        colors[..., :3], self.data[s].images[views[s]], w.ssim
                    )
        if use_structure:
            sidx = {
                s: (views[s][: cfg.structure_views] if cfg.structure_views else views[s])
                for s in states
            }
            with record_function("sgs/structure"):
                st = structure_terms(
                    model,
                    states,
                    [self.data[s].viewmats[sidx[s]] for s in states],
                    [self.data[s].struct_Ks[sidx[s]] for s in states],
                    [(self.data[s].struct_width, self.data[s].struct_height) for s in states],
                    [self.data[s].struct_masks[sidx[s]] for s in states],
                    cfg,
                    points,
                )
            terms["coverage"], terms["margin"] = st["coverage"], st["margin"]
        if use_contact:
            from structuregs.losses.sat import contact_loss

            for state in states:
                terms["contact"] = terms["contact"] + contact_loss(*model.boxes(state))
        if use_extent:
            from structuregs.losses.extent import extent_loss

            s, _, _ = model.box_transform()
            terms["extent"] = extent_loss(s, model.structure["extent_beta"])
        total = (
            w.image * terms["image"]
            + w.coverage * terms["coverage"]
            + w.margin * terms["margin"]
            + w.contact * terms["contact"]
            + w.extent * terms["extent"]
        )
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        if total.requires_grad:
            with record_function("sgs/backward"):
                total.backward()
        if cfg.keep_measured_motions:  # T1 measured on depth points: not refined (see TrainConfig)
            held = [k - 1 for k in range(1, model.num_parts) if k not in self.search_parts]
            for key in ("motion_quat", "motion_trans"):
                g = model.structure[key].grad
                if held and g is not None:
                    g[held] = 0
        with record_function("sgs/optimizer"):
            for opt in self.optimizers.values():
                opt.step()
        with torch.no_grad():  # keep quaternions unit length so Adam steps stay comparable
            for k in ("box_quat", "motion_quat"):
                q = model.structure[k]
                q /= q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        if infos:
            with record_function("sgs/densify"):
                self.strategy.step_post_backward(
                    model.gaussians,
                    self.gaussian_optimizers(),
                    self.strategy_state,
                    step,
                    infos,
                    model.world_scale_max,
                    self.generator,
                )
        row = {"step": step, "num_gaussians": model.num_gaussians}
        if step % max(1, cfg.log_every) == 0 or step == cfg.steps - 1:
            # the loss values are read (a wait for the GPU) on logged steps only, so the host can
            # queue the next steps' work while the device runs
            values = torch.stack([total.detach(), *(v.detach() for v in terms.values())]).tolist()
            row.update(zip(("total", *terms), values))
            self.losses.append(row)
        self.step += 1
        return row

    def _parts_to_search(self) -> list[int]:
        """The parts the motion search sets: those without a measured motion, and with
        ``verify_measured_motions`` the measured ones too."""
        if self.cfg.schedule.verify_measured_motions:
            return list(range(1, self.model.num_parts))
        return list(self.search_parts)

    def _motion_search(self, sh_degree: int) -> None:
        from structuregs.train.motion_search import search_motions

        def render(model, state, vm, Ks, W, H):
            colors, alphas, _ = render_rgb(
                model, state, vm, Ks, W, H, sh_degree, self.background, self.cfg.backend
            )
            return colors, alphas

        steps = self.cfg.steps
        self.search_report = search_motions(
            self.model,
            self.data[1],
            render,
            parts=self._parts_to_search(),
            max_candidates=max(1, int(self.cfg.schedule.motion_search_per_step * steps)),
            refine_steps=min(20, steps // 50),
        )
        for rep in self.search_report:  # a measured motion that lost to a candidate is now free
            if rep["part"] not in self.search_parts and rep["candidate"] >= 0:
                rep["replaced_measured_motion"] = True
                self.search_parts.append(rep["part"])
        for k in ("motion_quat", "motion_trans"):  # fresh Adam moments for the new motion
            opt = self.optimizers[k]
            opt.state.clear()

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict:
        """The loop state: tensors and plain Python types only (``torch.load(weights_only=True)``
        reads it); the config goes to ``checkpoint.json`` beside it (see ``save_checkpoint``)."""
        st = {
            k: (v.detach().cpu() if isinstance(v, torch.Tensor) else v)
            for k, v in self.strategy_state.items()
        }
        return {
            "step": self.step,
            "model": self.model.state_dict(),
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "strategy_state": st,
            "generator": self.generator.get_state(),
            "losses": list(self.losses),
            "reference_state": self.reference_state,
            "search_report": self.search_report,
            "search_parts": list(self.search_parts),
        }

    def save_checkpoint(self, path: Path) -> None:
        """``path`` (tensors, loop state) and ``path.with_suffix('.json')`` (the resolved config
        and the step, so a resume uses the saved config and can check both files match)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save(self.checkpoint(), tmp)
        meta_tmp = path.with_suffix(".json.tmp")
        write_json(meta_tmp, {"step": self.step, "config": self.cfg.to_dict()})
        meta_tmp.replace(path.with_suffix(".json"))
        tmp.replace(path)

    @classmethod
    def from_checkpoint(
        cls, ckpt: dict, data: Sequence[StateData], cfg: TrainConfig, device: torch.device
    ) -> Trainer:
        model = PartModel.from_state_dict(ckpt["model"], device=device)
        tr = cls(model, data, cfg, ckpt["strategy_state"].get("scene_scale", 1.0), device)
        for k, o in tr.optimizers.items():
            o.load_state_dict(ckpt["optimizers"][k])
        tr.strategy_state = {
            k: (v.to(device) if isinstance(v, torch.Tensor) else v)
            for k, v in ckpt["strategy_state"].items()
        }
        tr.generator.set_state(ckpt["generator"])
        tr.step = int(ckpt["step"])
        tr.losses = list(ckpt.get("losses", []))
        tr.reference_state = int(ckpt.get("reference_state", 0))
        tr.search_report = list(ckpt.get("search_report", []))
        tr.search_parts = list(ckpt.get("search_parts", range(1, model.num_parts)))
        return tr


def load_checkpoint(path: Path) -> tuple[dict, TrainConfig]:
    """Read a checkpoint written by ``Trainer.save_checkpoint``: the tensors with
    ``torch.load(weights_only=True)``, so a checkpoint from elsewhere cannot run code, and the
    config from the JSON file beside it. FitError naming the file when either is unusable."""
    import pickle

    from structuregs.io_utils import read_json

    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, AttributeError) as e:
        first = str(e).strip().splitlines()[0][:160] if str(e).strip() else type(e).__name__
        raise FitError(
            f"refusing to load the checkpoint {path}: it is not a plain tensor checkpoint written "
            f"by structuregs ({first}). A checkpoint that needs more than tensors and plain types "
            "could run code when loaded; start a new fit without --resume"
        ) from e
    if not isinstance(ckpt, dict) or "model" not in ckpt or "step" not in ckpt:
        raise FitError(
            f"{path} is not a structuregs fit checkpoint; start a new fit without --resume"
        )
    meta_path = path.with_suffix(".json")
    if meta_path.is_file():
        meta = read_json(meta_path, what="checkpoint config")
        if not isinstance(meta, dict) or int(meta.get("step", -1)) != int(ckpt["step"]):
            raise FitError(
                f"{meta_path} does not match {path.name} (step {ckpt['step']}); "
                "the checkpoint pair is inconsistent, start a new fit without --resume"
            )
        cfg_dict = meta.get("config")
    else:  # checkpoints of earlier versions kept the config inside
        cfg_dict = ckpt.get("config")
    if not isinstance(cfg_dict, dict):
        raise FitError(
            f"{meta_path} is missing (the config of the checkpoint {path}); "
            "start a new fit without --resume"
        )
    return ckpt, TrainConfig.from_dict(cfg_dict)


def write_losses_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(LOSS_COLUMNS)
        for r in rows:
            wr.writerow(
                [r["step"]] + [f"{r[k]:.6g}" for k in LOSS_COLUMNS[1:-1]] + [r["num_gaussians"]]
            )


def _run_loop(tr: Trainer, progress: bool, ckpt_path: Path | None) -> None:
    cfg = tr.cfg
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=tr.step, desc="fit", dynamic_ncols=True)
    try:
        while tr.step < cfg.steps:
            row = tr.train_step()
            if bar is not None:
                bar.update(1)
                if "total" in row:
                    bar.set_postfix(
                        img=f"{row['image']:.3f}",
                        cov=f"{row['coverage']:.3f}",
                        mar=f"{row['margin']:.3f}",
                        con=f"{row['contact']:.2g}",
                        n=row["num_gaussians"],
                        refresh=False,
                    )
            if "total" in row and not math.isfinite(row["total"]):  # read on logged steps only
                raise FitError(
                    f"the loss became {row['total']} by step {row['step']}; try a lower learning rate"
                )
            if (
                ckpt_path is not None
                and tr.step % max(1, cfg.checkpoint_every) == 0
                and tr.step < cfg.steps
            ):
                tr.save_checkpoint(ckpt_path)
                write_losses_csv(ckpt_path.parent / LOSSES, tr.losses)
    except KeyboardInterrupt:
        if ckpt_path is not None:
            tr.save_checkpoint(ckpt_path)
            write_losses_csv(ckpt_path.parent / LOSSES, tr.losses)
            if bar is not None:
                bar.write(
                    f"interrupted at step {tr.step}: checkpoint saved to {ckpt_path}; rerun with --resume"
                )
        raise
    finally:
        if bar is not None:
            bar.close()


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
) -> Trainer:
    """A fresh Trainer: Gaussians in ``boxes`` (at the capture's state ``ref``), the given T1 set
    (those parts skip the motion search), colors from the reference views when configured."""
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
    tr.reference_state = ref
    return tr


def find_checkpoint(out: Path | str) -> Path | None:
    """The checkpoint a ``--resume`` of the fit folder ``out`` continues: the interrupted run's
    (``out.partial/checkpoint.pt``), else the finished fit's (``out/checkpoint.pt``)."""
    out_p = Path(out).resolve()
    return next(
        (c for c in (partial_dir(out_p) / CHECKPOINT, out_p / CHECKPOINT) if c.is_file()), None
    )


def resolve_resume_config(cfg: TrainConfig, saved: TrainConfig, steps: int | None) -> TrainConfig:
    """The config of a resumed run: the saved one (schedule, presets, sizes), with the device of
    this run and, when given, a new length ``steps`` (the schedule is not rescaled)."""
    return replace(saved, steps=saved.steps if steps is None else int(steps), device=cfg.device)


def _train(
    capture: Capture,
    cfg: TrainConfig,
    device: torch.device,
    work: Path | None,
    ckpt: dict | None,
    boxes,
    motions,
    progress: bool,
    init=None,
) -> tuple[Trainer, int, float]:
    """Build the trainer (fresh or from ``ckpt``) and run the loop; returns it, the reference
    state and the start time."""
    if ckpt is not None:
        ref = int(ckpt.get("reference_state", 0))
    elif boxes is None:
        boxes, init_state, init_motions = initial_boxes(
            capture, cfg, work / INIT if work is not None else None, init
        )
        ref = cfg.reference_state if cfg.reference_state is not None else init_state
        if motions is None and ref == init_state:
            motions = init_motions
    else:
        ref = cfg.reference_state if cfg.reference_state is not None else 0
    if ref not in (0, 1):
        raise FitError(f"reference_state must be 0 or 1, got {ref}")
    # the model's state 0 is the capture's state `ref` (see TrainConfig.reference_state)
    if ckpt is not None:
        data = prepare_data(capture, cfg, ref, device)
        tr = Trainer.from_checkpoint(ckpt, data, cfg, device)
    else:
        tr = new_trainer(capture, cfg, boxes, motions, ref, device)
    tr.reference_state = ref
    t0 = time.time()
    _run_loop(tr, progress, work / CHECKPOINT if work is not None else None)
    return tr, ref, t0


def fit_capture(
    capture: Capture,
    cfg: TrainConfig,
    out: Path | str | None = None,
    *,
    boxes: Sequence[OrientedBox] | None = None,
    motions: dict[int, RigidMotion] | None = None,
    resume: bool = False,
    resume_steps: int | None = None,
    overwrite: bool = False,
    inputs: Sequence[Path | str] = (),
    progress: bool = False,
    init=None,
) -> FitResult:
    """Fit StructureGS parts to a two-state capture and return the FitResult (world, state 0).

    boxes: initial part boxes at state 0 (base first); default from ``structuregs.model.init``.
    motions: {movable part index k >= 1: initial T1} (e.g. measured on depth points by the
    init); those parts skip the render-based motion search. Default: the init's, when it ran.
    init: the ``InitConfig`` of that initialization (default: its defaults).
    out: fit folder to write (atomically); its ``.partial`` sibling holds checkpoints. It may
    replace only a fit folder structuregs wrote (``overwrite``), never the capture or a folder
    holding it (``structuregs.io_utils``); ``inputs``: other files the fit reads (an init file).
    resume: continue from the checkpoint in ``out.partial`` (or ``out``); FitError when there is
    none. The run keeps the saved config; ``resume_steps`` changes its length (default: the
    saved number of steps).
    """
    from structuregs.io_utils import (
        check_replaceable,
        check_separate,
        ensure_output_dir,
        remove_output_dir,
    )

    validate_capture(capture)
    if cfg.num_parts is not None and cfg.num_parts < 2:
        raise FitError(
            f"--num-parts {cfg.num_parts}: a fit needs the base and at least one moving part "
            "(--num-parts 2 or more), otherwise there is no joint to recover"
        )
    device = resolve_device(cfg.device)
    out_p = Path(out).resolve() if out is not None else None
    work = partial_dir(out_p) if out_p is not None else None
    ckpt = None
    if resume and out_p is None:
        raise FitError("resume=True needs the fit folder (out) that holds the checkpoint")
    if out_p is not None:
        reads = [capture.root, *inputs]
        check_separate(out_p, reads, what="fit folder", error=FitError)
        check_separate(work, reads, what="fit work folder", error=FitError)
        if resume:
            found = find_checkpoint(out_p)
            if found is None:
                raise FitError(
                    f"--resume: there is no checkpoint to resume in {work} or {out_p}; "
                    "run without --resume to start a new fit"
                )
            check_replaceable(out_p, overwrite=True, error=FitError)
            ckpt, saved = load_checkpoint(found)
            # a resumed run keeps its config; only its length (and the device) may change
            cfg = resolve_resume_config(cfg, saved, resume_steps)
        else:
            check_replaceable(
                out_p, overwrite, hint="pass --overwrite (or --resume)", error=FitError
            )
            if work.exists():
                if find_checkpoint(out_p) == work / CHECKPOINT and not overwrite:
                    raise FitError(
                        f"an interrupted fit is saved in {work}; pass --resume to continue it, "
                        "--overwrite to start over, or choose another --out"
                    )
                remove_output_dir(work)
        ensure_output_dir(work, kind="fit work folder")
    try:
        tr, ref, t0 = _train(capture, cfg, device, work, ckpt, boxes, motions, progress, init)
    except BaseException:
        # a work folder without a checkpoint holds nothing worth resuming
        if work is not None and not (work / CHECKPOINT).is_file():
            remove_output_dir(work)
        raise
    fit = tr.model.to_fit_result(
        capture_path=str(Path(capture.root).resolve()) if capture.root else None,
        reference_state=ref,
    )
    if out_p is not None:
        from structuregs.model.io import save_fit

        with atomic_output_dir(
            out_p, overwrite=True, kind="fit", inputs=[capture.root, *inputs]
        ) as tmp:
            save_fit(tmp, fit)
            write_json(tmp / TRAIN_CONFIG_FILE, cfg.to_dict())
            write_losses_csv(tmp / LOSSES, tr.losses)
            tr.save_checkpoint(tmp / CHECKPOINT)
            # the init of this fit: in the work folder (kept across --resume), or in the finished
            # fit folder that a --resume continues
            init_src = next((p for p in (work / INIT, out_p / INIT) if p.is_file()), None)
            if init_src is not None:
                shutil.copy2(init_src, tmp / INIT)
            write_json(
                tmp / TRAIN_INFO_FILE,
                {
                    "steps": tr.step,
                    "wall_seconds": round(time.time() - t0, 2),
                    "device": str(device),
                    "num_gaussians": tr.model.counts(),
                    "torch_threads": torch.get_num_threads(),
                    "reference_state": ref,
                    "motion_search": tr.search_report,
                },
            )
        remove_output_dir(work)
    return fit
