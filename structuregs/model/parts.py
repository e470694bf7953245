"""The StructureGS part model: canonical Gaussians per part, box transform T0, rigid motion T1.

For part k with box transform T0 = (s, R0, t0) and motion T1 = (R1, t1):

    mu      = tanh(x)                                 canonical position in [-1, 1]^3
    Sigma_c = Rq diag(exp(2 log_scale)) Rq^T          canonical covariance (canonical units)
    state 0: mean = R0 (s * mu) + t0,   cov = R0 S Sigma_c S R0^T     (S = diag(s))
    state 1: mean = R1 mean0 + t1,      cov = R1 cov0 R1^T

The base (part 0) has T1 = identity, always (no parameters exist for it). Everything is kept in
two dicts of tensors so that a densification strategy can edit the per-Gaussian one in place:

- ``gaussians``: per-Gaussian, concatenated over all parts (gsplat's key names):
  ``means`` [N, 3] raw x, ``scales`` [N, 3] log canonical scale, ``quats`` [N, 4] wxyz,
  ``opacities`` [N] logits, ``sh0`` [N, 1, 3], ``shN`` [N, (d+1)^2 - 1, 3], and the
  non-trainable ``part_ids`` [N] (int64), carried through split, duplicate and prune.
- ``structure``: per-part: ``box_log_scale`` [K, 3] (log half-extents), ``box_quat`` [K, 4],
  ``box_trans`` [K, 3], ``motion_quat`` [K-1, 4], ``motion_trans`` [K-1, 3] (movable parts
  1..K-1), ``extent_beta`` [K, 3] (softmax weights of the extent regularizer).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import torch

from structuregs.errors import FitError
from structuregs.geometry import matrix_to_quat, project_to_rotation
from structuregs.model.rotations import quat_to_rotmat
from structuregs.model.types import (
    FitResult,
    FittedPart,
    OrientedBox,
    PartGaussians,
    RigidMotion,
)

GAUSSIAN_KEYS = ("means", "scales", "quats", "opacities", "sh0", "shN", "part_ids")
STRUCTURE_KEYS = (
    "box_log_scale",
    "box_quat",
    "box_trans",
    "motion_quat",
    "motion_trans",
    "extent_beta",
)
# canonical positions are sampled slightly inside the cube: atanh(+-1) is infinite
_CANONICAL_LIMIT = 0.99


def _param(t: torch.Tensor, trainable: bool = True) -> torch.Tensor:
    if not trainable:
        return t.detach().clone()
    return torch.nn.Parameter(t.detach().clone().float(), requires_grad=True)


def sym3_max_eigenvalue(A: torch.Tensor) -> torch.Tensor:
    """Largest eigenvalue of symmetric 3x3 matrices [..., 3, 3], in closed form (the
    trigonometric solution of the characteristic cubic). Batched ``torch.linalg.eigvalsh`` on
    CUDA failed with CUSOLVER_STATUS_INTERNAL_ERROR at 73k matrices (H200, torch 2.11)."""
    A = A.double()
    q = (A[..., 0, 0] + A[..., 1, 1] + A[..., 2, 2]) / 3.0
    p1 = A[..., 0, 1] ** 2 + A[..., 0, 2] ** 2 + A[..., 1, 2] ** 2
    p2 = (A[..., 0, 0] - q) ** 2 + (A[..., 1, 1] - q) ** 2 + (A[..., 2, 2] - q) ** 2 + 2.0 * p1
    p = torch.sqrt(p2 / 6.0)
    eye = torch.eye(3, dtype=A.dtype, device=A.device)
    B = (A - q[..., None, None] * eye) / torch.where(p > 0, p, torch.ones_like(p))[..., None, None]
    det = (
        B[..., 0, 0] * (B[..., 1, 1] * B[..., 2, 2] - B[..., 1, 2] * B[..., 2, 1])
        - B[..., 0, 1] * (B[..., 1, 0] * B[..., 2, 2] - B[..., 1, 2] * B[..., 2, 0])
        + B[..., 0, 2] * (B[..., 1, 0] * B[..., 2, 1] - B[..., 1, 1] * B[..., 2, 0])
    )
    r = (det / 2.0).clamp(-1.0, 1.0)  # cofactors, not torch.linalg (no solver library call)
    phi = torch.acos(r) / 3.0
    return torch.where(p > 0, q + 2.0 * p * torch.cos(phi), q).float()


def gaussians_world(
    A: torch.Tensor,  # [S, K, 3, 3] canonical -> world linear map of each part, per state
    b: torch.Tensor,  # [S, K, 3] its translation
    part_ids: torch.Tensor,  # [N] int64, the part of each Gaussian
    mu: torch.Tensor,  # [N, 3] canonical means
    quats: torch.Tensor,  # [N, 4] wxyz canonical rotations
    log_scales: torch.Tensor,  # [N, 3] log canonical std-devs
    elementwise: bool | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """World means [S, N, 3] and covariances [S, N, 3, 3] at S states: A mu + b and
    (A Rq D)(A Rq D)^T, D = diag(scale). The canonical factor Rq D is shared by the states.

    The per-part maps are gathered with ``index_select``, whose backward is a scatter-add:
    the backward of ``A[part_ids]`` (advanced indexing) sorts the N gradients that fall on the
    same K rows and accumulates them serially, which took 84 % of a 600k-Gaussian GPU step.
    ``elementwise`` (default: on CUDA) writes the 3x3 products as broadcast multiply-adds: on
    CUDA, batched 3x3 ``bmm`` runs through cuBLAS tiles sized for large matrices; on one CPU
    thread ``bmm`` is twice as fast as the broadcast form (benchmarks/step_kernels.py).
    """
    if elementwise is None:
        elementwise = A.device.type == "cuda"
    Ag = torch.index_select(A, -3, part_ids)  # [S, N, 3, 3]
    bg = torch.index_select(b, -2, part_ids)  # [S, N, 3]
    M = quat_to_rotmat(quats) * log_scales.exp().unsqueeze(-2)  # Rq D  [N, 3, 3]
    if not elementwise:
        L = Ag @ M
        return (Ag @ mu.unsqueeze(-1)).squeeze(-1) + bg, L @ L.transpose(-1, -2)
    means = (Ag * mu.unsqueeze(-2)).sum(-1) + bg
    L = (Ag.unsqueeze(-1) * M.unsqueeze(-3)).sum(-2)  # A M: sum_k A_ik M_kj
    covars = (L.unsqueeze(-2) * L.unsqueeze(-3)).sum(-1)  # L L^T: sum_k L_ik L_jk
    return means, covars


class PartModel:
    """Parameters of all parts; ``world(state)`` gives what the rasterizer needs.

    Build with :meth:`from_boxes`. ``part_names[0]`` is the base.
    """

    def __init__(
        self,
        gaussians: dict[str, torch.Tensor],
        structure: dict[str, torch.Tensor],
        sh_degree: int,
        part_names: Sequence[str] | None = None,
    ) -> None:
        missing = [k for k in GAUSSIAN_KEYS if k not in gaussians]
        missing += [k for k in STRUCTURE_KEYS if k not in structure]
        if missing:
            raise ValueError(f"PartModel is missing parameters {missing}")
        self.gaussians = gaussians
        self.structure = structure
        self.sh_degree = int(sh_degree)
        K = int(structure["box_trans"].shape[0])
        self.part_names = (
            list(part_names)
            if part_names is not None
            else (["base"] + [f"part_{k}" for k in range(1, K)])
        )
        if len(self.part_names) != K:
            raise ValueError(f"{len(self.part_names)} part names for {K} parts")
        self._memo: dict[str, tuple] | None = None

    @contextmanager
    def shared_transforms(self) -> Iterator[None]:
        """Within the block, :meth:`box_transform` and :meth:`motion` are computed once and
        shared by every term that asks (the renders of both states, the structure images, the
        contact loss): one graph node each instead of one per use, so fewer kernels forward and
        backward. The block must not span a change of the structure parameters."""
        outer = self._memo
        self._memo = {} if outer is None else outer
        try:
            yield
        finally:
            self._memo = outer

    def _memoized(self, key: str, make):
        if self._memo is None:
            return make()
        if key not in self._memo:
            self._memo[key] = make()
        return self._memo[key]

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_boxes(
        cls,
        boxes: Sequence[OrientedBox],
        gaussians_per_part: int = 10_000,
        sh_degree: int = 3,
        generator: torch.Generator | None = None,
        device: str | torch.device = "cpu",
        init_opacity: float = 0.1,
        init_scale: float | None = None,
        init_scale_factor: float = 0.6,
        part_names: Sequence[str] | None = None,
        min_half_extent: float = 1e-3,
    ) -> PartModel:
        """Gaussians uniform in the canonical cube of each box; T1 = identity.

        boxes: world boxes at state 0, base first. init_scale: canonical std-dev of the
        Gaussians (default: ``init_scale_factor`` x the mean spacing of ``gaussians_per_part``
        points in the cube).
        """
        if len(boxes) < 1:
            raise FitError("no part boxes to initialize from (need at least the base box)")
        K = len(boxes)
        n = int(gaussians_per_part)
        if n < 1:
            raise ValueError(f"gaussians_per_part must be >= 1, got {n}")
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        if init_scale is None:
            init_scale = init_scale_factor * (8.0 / n) ** (1.0 / 3.0)
        mu = (torch.rand(K * n, 3, generator=g) * 2 - 1).clamp(-_CANONICAL_LIMIT, _CANONICAL_LIMIT)
        quats = torch.randn(K * n, 4, generator=g)
        quats = quats / quats.norm(dim=-1, keepdim=True)
        n_rest = (sh_degree + 1) ** 2 - 1
        gaussians = {
            "means": torch.atanh(mu),
            "scales": torch.full((K * n, 3), math.log(init_scale)),
            "quats": quats,
            "opacities": torch.full((K * n,), math.log(init_opacity / (1 - init_opacity))),
            "sh0": torch.zeros(K * n, 1, 3),
            "shN": torch.zeros(K * n, n_rest, 3),
            "part_ids": torch.arange(K).repeat_interleave(n),
        }
        log_s, quat, trans = [], [], []
        for b in boxes:
            R = project_to_rotation(b.rotation)
            log_s.append(np.log(np.maximum(np.asarray(b.half_extents, float), min_half_extent)))
            quat.append(matrix_to_quat(R))
            trans.append(np.asarray(b.center, float))
        structure = {
            "box_log_scale": torch.tensor(np.array(log_s), dtype=torch.float32),
            "box_quat": torch.tensor(np.array(quat), dtype=torch.float32),
            "box_trans": torch.tensor(np.array(trans), dtype=torch.float32),
            "motion_quat": torch.tensor([[1.0, 0.0, 0.0, 0.0]] * (K - 1)).reshape(K - 1, 4),
            "motion_trans": torch.zeros(K - 1, 3),
            "extent_beta": torch.zeros(K, 3),
        }
        return cls(
            {k: _param(v.to(device), k != "part_ids") for k, v in gaussians.items()},
            {k: _param(v.to(device)) for k, v in structure.items()},
            sh_degree=sh_degree,
            part_names=part_names,
        )

    # ------------------------------------------------------------------ basic properties
    @property
    def num_parts(self) -> int:
        return int(self.structure["box_trans"].shape[0])

    @property
    def num_gaussians(self) -> int:
        return int(self.gaussians["means"].shape[0])

    @property
    def device(self) -> torch.device:
        return self.gaussians["means"].device

    @property
    def part_ids(self) -> torch.Tensor:  # [N] int64
        return self.gaussians["part_ids"]

    def counts(self) -> list[int]:
        return torch.bincount(self.part_ids, minlength=self.num_parts).tolist()

    # ------------------------------------------------------------------ transforms
    def box_transform(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """T0 per part: half-extents s [K, 3], rotation R0 [K, 3, 3], translation t0 [K, 3]."""
        st = self.structure
        return self._memoized(
            "box",
            lambda: (st["box_log_scale"].exp(), quat_to_rotmat(st["box_quat"]), st["box_trans"]),
        )

    def motion(self) -> tuple[torch.Tensor, torch.Tensor]:
        """T1 per part: R1 [K, 3, 3], t1 [K, 3]; the base row is exactly the identity."""
        return self._memoized("motion", self._motion)

    def _motion(self) -> tuple[torch.Tensor, torch.Tensor]:
        st = self.structure
        eye = torch.eye(3, device=self.device).unsqueeze(0)
        R1 = torch.cat([eye, quat_to_rotmat(st["motion_quat"])], dim=0)
        t1 = torch.cat([torch.zeros(1, 3, device=self.device), st["motion_trans"]], dim=0)
        return R1, t1

    @torch.no_grad()
    def set_motion(self, k: int, R, t) -> None:
        """Set movable part k's T1 (world frame, state 0 -> 1: x1 = R x0 + t)."""
        if not 1 <= k < self.num_parts:
            raise ValueError(f"part {k} is not a movable part (1..{self.num_parts - 1})")
        st = self.structure
        q = matrix_to_quat(project_to_rotation(np.asarray(R, float)))
        st["motion_quat"][k - 1] = torch.as_tensor(
            q, dtype=st["motion_quat"].dtype, device=st["motion_quat"].device
        )
        st["motion_trans"][k - 1] = torch.as_tensor(
            np.asarray(t, float), dtype=st["motion_trans"].dtype, device=st["motion_trans"].device
        )

    def part_affine(self, state: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Canonical -> world affine map per part at ``state``: A [K, 3, 3], b [K, 3]."""
        if state not in (0, 1):
            raise ValueError(f"state must be 0 or 1, got {state}")
        return self._memoized(f"affine{state}", lambda: self._part_affine(state))

    def _part_affine(self, state: int) -> tuple[torch.Tensor, torch.Tensor]:
        s, R0, t0 = self.box_transform()
        A = R0 * s.unsqueeze(-2)  # R0 diag(s)
        b = t0
        if state == 1:
            R1, t1 = self.motion()
            A = R1 @ A
            b = (R1 @ t0.unsqueeze(-1)).squeeze(-1) + t1
        return A, b

    def boxes(self, state: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Oriented boxes at ``state``: centers [K, 3], rotations [K, 3, 3] (columns = axes),
        half-extents [K, 3]."""
        s, R0, t0 = self.box_transform()
        if state == 0:
            return t0, R0, s
        R1, t1 = self.motion()
        return (R1 @ t0.unsqueeze(-1)).squeeze(-1) + t1, R1 @ R0, s

    def canonical_means(self) -> torch.Tensor:  # [N, 3]
        return torch.tanh(self.gaussians["means"])

    def world(self, state: int) -> tuple[torch.Tensor, torch.Tensor]:
        """World means [N, 3] and full covariances [N, 3, 3] of all Gaussians at ``state``."""
        means, covars = self.world_states([state])
        return means[0], covars[0]

    def world_states(self, states: Sequence[int]) -> tuple[torch.Tensor, torch.Tensor]:
        """World means [S, N, 3] and covariances [S, N, 3, 3] at each of ``states``, in one pass
        over the Gaussians (the canonical factor and the gathers are computed once)."""
        affine = [self.part_affine(s) for s in states]
        A = torch.stack([a for a, _ in affine])
        b = torch.stack([t for _, t in affine])
        g = self.gaussians
        return gaussians_world(A, b, self.part_ids, self.canonical_means(), g["quats"], g["scales"])

    def opacities(self) -> torch.Tensor:  # [N]
        return torch.sigmoid(self.gaussians["opacities"])

    def sh(self) -> torch.Tensor:  # [N, (d+1)^2, 3]
        return torch.cat([self.gaussians["sh0"], self.gaussians["shN"]], dim=1)

    def extent_weights(self) -> torch.Tensor:  # [K, 3]
        return torch.softmax(self.structure["extent_beta"], dim=-1)

    @torch.no_grad()
    def world_scale_max(self) -> torch.Tensor:
        """Largest world std-dev of each Gaussian [N] (state 0), for densification."""
        _, cov = self.world(0)
        return sym3_max_eigenvalue(cov).clamp_min(0).sqrt()

    # ------------------------------------------------------------------ (de)serialization
    def state_dict(self) -> dict:
        return {
            "gaussians": {k: v.detach().cpu().clone() for k, v in self.gaussians.items()},
            "structure": {k: v.detach().cpu().clone() for k, v in self.structure.items()},
            "sh_degree": self.sh_degree,
            "part_names": list(self.part_names),
        }

    @classmethod
    def from_state_dict(cls, sd: dict, device: str | torch.device = "cpu") -> PartModel:
        return cls(
            {k: _param(v.to(device), k != "part_ids") for k, v in sd["gaussians"].items()},
            {k: _param(v.to(device)) for k, v in sd["structure"].items()},
            sh_degree=sd["sh_degree"],
            part_names=sd["part_names"],
        )

    @torch.no_grad()
    def to_fit_result(self, capture_path: str | None = None, reference_state: int = 0) -> FitResult:
        """Numpy hand-off: boxes and motions per part, Gaussians in the world frame at state 0.

        reference_state: the capture state the model was trained with as its "state 0". With 1
        (the capture's states were swapped for training: T0 describes the boxes at the capture's
        state 1 and T1 maps state 1 to state 0), the result is converted back: boxes and
        Gaussians at the capture's state 0, T1 = inverse of the trained motion.
        """
        if reference_state not in (0, 1):
            raise ValueError(f"reference_state must be 0 or 1, got {reference_state}")
        at = reference_state  # the model state that is the capture's state 0
        centers, rots, half = (x.detach().double().cpu().numpy() for x in self.boxes(at))
        R1, t1 = (x.detach().double().cpu().numpy() for x in self.motion())
        if reference_state == 1:  # invert x0 = R x1 + t  ->  x1 = R^T x0 - R^T t
            t1 = -np.einsum("kji,kj->ki", R1, t1)
            R1 = np.transpose(R1, (0, 2, 1))
        means, covars = (x.detach().double().cpu().numpy() for x in self.world(at))
        opac = self.opacities().detach().double().cpu().numpy()
        sh = self.sh().detach().double().cpu().numpy()
        pid = self.part_ids.cpu().numpy()
        parts = []
        for k in range(self.num_parts):
            sel = pid == k
            parts.append(
                FittedPart(
                    id=k,
                    name=self.part_names[k],
                    is_base=k == 0,
                    box=OrientedBox(center=centers[k], rotation=rots[k], half_extents=half[k]),
                    motion=RigidMotion(R=R1[k], t=t1[k]),
                    gaussians=PartGaussians(
                        means=means[sel], covars=covars[sel], opacities=opac[sel], sh=sh[sel]
                    ),
                )
            )
        return FitResult(parts=parts, capture_path=capture_path)
