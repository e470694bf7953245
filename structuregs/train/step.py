"""The StructureGS training step: Adam over part Gaussians, T0 and T1 with the paper's loss schedule.

Each step renders both states (``views_per_step`` random views of each), adds the photometric
loss (from ``schedule.image_start``), coverage + margin of the structure images, the SAT contact
loss between the base box and every movable box and the extent regularizer (until
``contact_stop`` / ``extent_stop``), takes one Adam step and runs densification.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch
from torch.profiler import record_function

from structuregs.model.parts import GAUSSIAN_KEYS, PartModel
from structuregs.train.checkpoints import save_checkpoint
from structuregs.train.config import TrainConfig
from structuregs.train.data import StateData
from structuregs.train.objective import (
    canonical_structure_points,
    render_rgb,
    render_rgb_states,
    structure_losses,
    structure_terms,
)

SLIDE_MIN_MOTION = 0.05
"""Box-centre displacement, as a fraction of the part's box diagonal, below which a motion is
no slide for ``Trainer.hold_slides`` (the part barely moves: the joints' confidence reads
such a part as "barely moves" at the same fraction, ``confidence.min_motion_fraction``)."""


@dataclass(frozen=True)
class _StepPlan:
    """What the schedule turns on at one step."""

    image: bool
    structure: bool
    contact: bool
    extent: bool
    sh_degree: int
    search_now: bool  # the render-based motion search runs before this step
    warmup: bool  # before the motion search: the reference state only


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
        self.release_parts: list[int] = []
        """Parts given a T1 (measured on stereo points) that is held until the motion-search step
        and refined by the gradient from then on (``TrainConfig.keep_stereo_motions``)."""
        self.released: list[int] = []
        """The parts so released at the search step (train_info.json, ``released_motions``)."""
        self.slide_axes: dict[int, list[float]] = {}
        """{movable part: unit axis}: parts held a pure slide, T1 = (I, travel x axis), the
        travel refined by the gradient (``TrainConfig.slide_max_deg``, :meth:`hold_slides`)."""
        self.slides: list[dict] = []
        """How each slide was made one (train_info.json, ``slides``)."""
        self._slide_tensors: tuple | None = None  # slide_axes on the device (key, rows, axes)
        self.losses: list[dict] = []
        self.seconds_before = 0.0
        """Training seconds of the steps before this process (a resumed run's earlier part)."""
        self._clock = time.perf_counter()
        self.exposure = None
        if cfg.exposure != "off":
            from structuregs.train.exposure import PhotoExposure

            self.exposure = PhotoExposure(
                [len(d) for d in self.data], cfg.exposure, device, cfg.exposure_anchor
            )
        self.optimizers = self._make_optimizers()
        from structuregs.losses.photometric import image_loss
        from structuregs.train.fused import Fused, fuse_enabled

        fuse = fuse_enabled(cfg.fuse, device)
        # compiled, SSIM's blur as shifted slices fuses into one kernel per pass (cuDNN's
        # grouped convolutions took 4 of the image loss's 9 ms at 800 px on an H200)
        self.fused_image_loss = Fused(partial(image_loss, blur="shifts" if fuse else "conv"), fuse)
        self.fused_structure_losses = Fused(structure_losses, fuse)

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
            "exposure": lr.exposure,
        }

    def _make_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        lrs = self._base_lrs()
        opts: dict[str, torch.optim.Optimizer] = {}
        for k, p in list(self.model.gaussians.items()) + list(self.model.structure.items()):
            if p.requires_grad:  # fused: one kernel per parameter on CUDA, where launches add up
                opts[k] = torch.optim.Adam([p], lr=lrs[k], eps=1e-15, fused=p.device.type == "cuda")
        if self.exposure is not None:
            opts["exposure"] = torch.optim.Adam(self.exposure.params, lr=lrs["exposure"])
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

    def _plan(self, step: int) -> _StepPlan:
        cfg, w, sch, model = self.cfg, self.cfg.weights, self.cfg.schedule, self.model
        search = sch.motion_search_step > 0 and bool(self._parts_to_search() or self.release_parts)
        return _StepPlan(
            image=step >= sch.image_start and w.image > 0,
            structure=(sch.structure_stop <= 0 or step < sch.structure_stop)
            and (w.coverage > 0 or w.margin > 0),
            contact=step < sch.contact_stop and w.contact > 0 and model.num_parts > 1,
            extent=step < sch.extent_stop and w.extent > 0,
            sh_degree=min(cfg.sh_degree, step // max(1, sch.sh_degree_interval)),
            search_now=search and step == sch.motion_search_step,
            warmup=search and step < sch.motion_search_step,
        )

    def _image_term(
        self, states: list[int], views: dict[int, torch.Tensor], sh_degree: int
    ) -> tuple[torch.Tensor, list[dict]]:
        """The photometric loss summed over the states, and the rasterizer's metas."""
        from structuregs.losses.photometric import image_loss

        image = torch.zeros((), device=self.device)
        with record_function("sgs/render_rgb"):
            renders, infos = render_rgb_states(
                self.model,
                states,
                [self.data[s].viewmats[views[s]] for s in states],
                [self.data[s].Ks[views[s]] for s in states],
                [(self.data[s].width, self.data[s].height) for s in states],
                sh_degree,
                self.background,
                self.cfg.backend,
            )
        for meta in infos:
            self.strategy.step_pre_backward(meta)
        with record_function("sgs/image_loss"):
            shapes = {tuple(r.shape) for r in renders}
            if self.exposure is None and len(renders) > 1 and len(shapes) == 1:
                # every state's images in one loss: the mean over the states' images times their
                # count is the sum of the per-state means (equal sizes), with half the kernels
                gt = torch.cat([self.data[s].images[views[s]] for s in states])
                pred = torch.cat([c[..., :3] for c in renders])
                loss = self.fused_image_loss(pred, gt, self.cfg.weights.ssim)
                return len(states) * loss, infos
            for s, colors in zip(states, renders):
                if self.exposure is not None:  # the photo's exposure and white balance
                    d = self.data[s]
                    colors = self.exposure.apply(
                        colors[..., :3], s, views[s], d.masks[views[s]], self.background
                    )
                image = image + image_loss(
                    colors[..., :3], self.data[s].images[views[s]], self.cfg.weights.ssim
                )
        return image, infos

    def _structure_terms(
        self, states: list[int], views: dict[int, torch.Tensor], points: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Coverage and margin of the structure images (on the first ``structure_views``)."""
        cfg = self.cfg
        sidx = {
            s: (views[s][: cfg.structure_views] if cfg.structure_views else views[s])
            for s in states
        }
        with record_function("sgs/structure"):
            struct_Ks, struct_masks = [], []
            for s in states:
                d = self.data[s]
                assert (
                    d.struct_Ks is not None and d.struct_masks is not None
                )  # prepare_state sets them
                struct_Ks.append(d.struct_Ks[sidx[s]])
                struct_masks.append(d.struct_masks[sidx[s]])
            return structure_terms(
                self.model,
                states,
                [self.data[s].viewmats[sidx[s]] for s in states],
                struct_Ks,
                [(self.data[s].struct_width, self.data[s].struct_height) for s in states],
                struct_masks,
                cfg,
                points,
                self.fused_structure_losses,
            )

    def _contact_term(self, states: list[int]) -> torch.Tensor:
        from structuregs.losses.sat import contact_loss

        contact = torch.zeros((), device=self.device)
        for state in states:
            contact = contact + contact_loss(*self.model.boxes(state))
        return contact

    def _extent_term(self) -> torch.Tensor:
        from structuregs.losses.extent import extent_loss

        s, _, _ = self.model.box_transform()
        return extent_loss(s, self.model.structure["extent_beta"])

    def _apply_gradients(self, total: torch.Tensor) -> None:
        """Backward, hold the measured motions where configured, one Adam step, unit quaternions."""
        model = self.model
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        if total.requires_grad:
            with record_function("sgs/backward"):
                total.backward()
        if (
            self.cfg.keep_measured_motions
        ):  # T1 measured on depth points: not refined (see TrainConfig)
            held = [k - 1 for k in range(1, model.num_parts) if k not in self.search_parts]
            for key in ("motion_quat", "motion_trans"):
                g = model.structure[key].grad
                if held and g is not None:
                    g[held] = 0
        self._hold_slide_motions(after_step=False)  # a slide stays one (TrainConfig.slide_max_deg)
        with record_function("sgs/optimizer"):
            for opt in self.optimizers.values():
                opt.step()
        self._hold_slide_motions(after_step=True)
        with torch.no_grad():  # keep quaternions unit length so Adam steps stay comparable
            for k in ("box_quat", "motion_quat"):
                q = model.structure[k]
                q /= q.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def _densify(self, step: int, infos: list[dict]) -> None:
        with record_function("sgs/densify"):
            self.strategy.step_post_backward(
                self.model.gaussians,
                self.gaussian_optimizers(),
                self.strategy_state,
                step,
                infos,
                self.model.world_scale_max,
                self.generator,
            )

    def _term_names(self) -> list[str]:
        """The loss columns of every logged row (a term that is off at a step logs 0)."""
        names = ["image", "coverage", "margin", "contact", "extent"]
        return names + (["exposure"] if self.exposure is not None else [])

    def _log_row(self, step: int, total: torch.Tensor, terms: dict[str, torch.Tensor]) -> dict:
        cfg = self.cfg
        row: dict[str, float] = {"step": step, "num_gaussians": self.model.num_gaussians}
        if step % max(1, cfg.log_every) == 0 or step == cfg.steps - 1:
            # the loss values are read (a wait for the GPU) on logged steps only, so the host can
            # queue the next steps' work while the device runs
            values = torch.stack([total.detach(), *(v.detach() for v in terms.values())]).tolist()
            row.update(dict.fromkeys(["total", *self._term_names()], 0.0))
            row.update(zip(("total", *terms), values))
            # read after the values: the wait for the device makes it the steps' true time
            row["seconds"] = round(self.seconds_before + time.perf_counter() - self._clock, 3)
            self.losses.append(row)
        return row

    def train_step(self) -> dict:
        """One step: the terms the schedule has on, their weighted sum, Adam, densification."""
        cfg, w, step = self.cfg, self.cfg.weights, self.step
        self._set_lrs(step)
        plan = self._plan(step)
        if plan.search_now:
            self._motion_search(plan.sh_degree)
        terms: dict[str, torch.Tensor] = {}  # the terms on at this step (the others log 0)
        infos: list[dict] = []
        with self.model.shared_transforms():  # T0 and T1 computed once for every term
            points = self._upload(canonical_structure_points(cfg.structure_points, self.generator))
            # the reference state only during the warm-up before the motion search
            states = [s for s in range(len(self.data)) if not (plan.warmup and s == 1)]
            views = {s: self._upload(self._sample_views(len(self.data[s]))) for s in states}
            if plan.image:
                terms["image"], infos = self._image_term(states, views, plan.sh_degree)
            if plan.structure:
                st = self._structure_terms(states, views, points)
                terms["coverage"], terms["margin"] = st["coverage"], st["margin"]
            if plan.contact:
                terms["contact"] = self._contact_term(states)
            if plan.extent:
                terms["extent"] = self._extent_term()
            if self.exposure is not None and plan.image:  # learned with the image loss
                terms["exposure"] = self.exposure.penalty()
            weights = {
                "image": w.image,
                "coverage": w.coverage,
                "margin": w.margin,
                "contact": w.contact,
                "extent": w.extent,
                "exposure": w.exposure,
            }
            total = sum(
                (weights[k] * v for k, v in terms.items()), torch.zeros((), device=self.device)
            )
        self._apply_gradients(total)
        if infos:
            self._densify(step, infos)
        row = self._log_row(step, total, terms)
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
        parts = self._parts_to_search()
        self.search_report = (
            search_motions(
                self.model,
                self.data[1],
                render,
                parts=parts,
                max_candidates=max(1, int(self.cfg.schedule.motion_search_per_step * steps)),
                refine_steps=min(20, steps // 50),
            )
            if parts
            else []
        )
        # motions measured on stereo points: not searched, refined by the gradient from now on
        self.released += [k for k in self.release_parts if k not in self.search_parts]
        self.search_parts += [k for k in self.release_parts if k not in self.search_parts]
        self.release_parts = []
        for rep in self.search_report:  # a measured motion that lost to a candidate is now free
            if rep["part"] not in self.search_parts and rep["candidate"] >= 0:
                rep["replaced_measured_motion"] = True
                self.search_parts.append(rep["part"])
        for rep in self.search_report:  # a searched part is a slide only if its pick is one
            self.slide_axes.pop(rep["part"], None)
        self.hold_slides(self.refined_parts())
        for k in ("motion_quat", "motion_trans"):  # fresh Adam moments for the new motion
            opt = self.optimizers[k]
            opt.state.clear()

    def refined_parts(self) -> list[int]:
        """The movable parts whose T1 the gradient refines (the others are held as given)."""
        if not self.cfg.keep_measured_motions:
            return list(range(1, self.model.num_parts))
        return [k for k in range(1, self.model.num_parts) if k in self.search_parts]

    @torch.no_grad()
    def hold_slides(self, parts: Sequence[int]) -> list[int]:
        """Make each of ``parts`` whose T1 reads as a slide a pure one, held so: a rotation
        below ``TrainConfig.slide_max_deg`` and the box centre moved by at least
        ``SLIDE_MIN_MOTION`` of the box diagonal (a part left at rest has no slide direction and
        stays free). Its T1 becomes (I, the box centre's displacement), the displacement turned
        onto the part's box axis nearest to it when within ``TrainConfig.slide_snap_deg``, and
        from then on ``_apply_gradients`` refines its travel along that axis only. Returns the
        parts marked (``slide_axes``; ``slides`` records each)."""
        limit = self.cfg.slide_max_deg
        if limit is None:
            return []
        from structuregs.geometry import rotation_angle

        model = self.model
        R1, t1 = (x.detach().double().cpu() for x in model.motion())
        centers, axes, half = (x.detach().double().cpu() for x in model.boxes(0))
        marked = []
        for k in parts:
            if k in self.slide_axes or not 1 <= k < model.num_parts:
                continue
            turn = math.degrees(rotation_angle(R1[k].numpy()))
            d = R1[k] @ centers[k] + t1[k] - centers[k]
            travel = float(d.norm())
            if turn >= limit or travel < SLIDE_MIN_MOTION * 2.0 * float(half[k].norm()):
                continue
            axis = d / travel
            cosines = axes[k].T @ axis  # the box axes, against the displacement
            i = int(cosines.abs().argmax())
            off = math.degrees(math.acos(min(1.0, float(cosines[i].abs()))))
            snapped = off <= self.cfg.slide_snap_deg
            if snapped:
                axis = axes[k][:, i] * float(torch.sign(cosines[i]))
            model.set_motion(k, np.eye(3), (axis * float(axis @ d)).numpy())
            self.slide_axes[k] = axis.tolist()
            self.slides.append(
                {
                    "part": k,
                    "step": self.step,
                    "turn_removed_deg": round(turn, 4),
                    "axis_turned_deg": round(off, 4) if snapped else 0.0,
                    "box_axis": i if snapped else None,
                    "travel": round(float(axis @ d), 6),
                }
            )
            marked.append(k)
        return marked

    def _hold_slide_motions(self, after_step: bool) -> None:
        """Before the Adam step: no rotation gradient for the slides, and only the part of the
        translation's gradient along each slide's axis. After it: each slide's translation
        back onto its axis (Adam scales the coordinates one by one)."""
        if not self.slide_axes:
            return
        st = self.model.structure
        t = st["motion_trans"]
        key = tuple((k, *a) for k, a in self.slide_axes.items())
        if self._slide_tensors is None or self._slide_tensors[0] != key:
            # on the device once, not a blocking copy from pageable memory every step
            rows = torch.tensor([k - 1 for k in self.slide_axes], device=t.device)
            axes = torch.tensor(list(self.slide_axes.values()), dtype=t.dtype, device=t.device)
            self._slide_tensors = (key, rows, axes)
        _, rows, a = self._slide_tensors
        if after_step:
            with torch.no_grad():
                t[rows] = a * (t[rows] * a).sum(-1, keepdim=True)
            return
        gq, gt = st["motion_quat"].grad, t.grad
        if gq is not None:
            gq[rows] = 0
        if gt is not None:
            gt[rows] = a * (gt[rows] * a).sum(-1, keepdim=True)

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
            "release_parts": list(self.release_parts),
            "released": list(self.released),
            "slide_axes": {k: list(v) for k, v in self.slide_axes.items()},
            "slides": list(self.slides),
            **({"exposure": self.exposure.state_dict()} if self.exposure is not None else {}),
        }

    def save_checkpoint(self, path: Path) -> None:
        """``path`` (tensors, loop state) and ``path.with_suffix('.json')`` (the resolved config
        and the step, so a resume uses the saved config and can check both files match)."""
        save_checkpoint(path, self.checkpoint(), self.step, self.cfg)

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
        tr.seconds_before = float(tr.losses[-1].get("seconds", 0.0)) if tr.losses else 0.0
        tr.reference_state = int(ckpt.get("reference_state", 0))
        tr.search_report = list(ckpt.get("search_report", []))
        tr.search_parts = list(ckpt.get("search_parts", range(1, model.num_parts)))
        tr.release_parts = list(ckpt.get("release_parts", []))
        tr.released = list(ckpt.get("released", []))
        tr.slide_axes = {int(k): list(v) for k, v in ckpt.get("slide_axes", {}).items()}
        tr.slides = list(ckpt.get("slides", []))
        if tr.exposure is not None and "exposure" in ckpt:
            tr.exposure.load_state_dict(ckpt["exposure"])
        return tr
