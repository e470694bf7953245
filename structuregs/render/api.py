"""``rasterization``: one entry point, gsplat 1.5.3's argument names, shapes and activations.

Two backends sit behind it (docs/renderer.md):

- ``"gsplat"``: ``gsplat.rasterization`` (CUDA only; its extension JIT-compiles on first use);
- ``"torch"``: the pure-PyTorch rasterizer of this package (CPU or GPU), same rules.

``backend="auto"`` uses the environment variable ``STRUCTUREGS_BACKEND`` when set ("auto",
"torch" or "gsplat"), else gsplat when the tensors are on CUDA and gsplat's extension loads, else
torch. gsplat never receives CPU tensors: naming it for CPU tensors is an error.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import torch
from torch import Tensor

from structuregs.errors import MissingDependencyError, StructureGSError

from .torch_backend import DEFAULT_MAX_PAIRS
from .torch_pipeline import rasterization_torch

BACKENDS = ("auto", "torch", "gsplat")
RENDER_MODES = ("RGB", "D", "ED", "RGB+D", "RGB+ED")
BACKEND_ENV = "STRUCTUREGS_BACKEND"


class RenderError(StructureGSError, ValueError):
    """Bad arguments to the rasterizer (shapes, devices, modes, backend choice)."""


@functools.lru_cache(maxsize=1)
def gsplat_available() -> bool:
    """True when CUDA is up and gsplat's CUDA extension loads (may JIT-compile it, minutes)."""
    if not torch.cuda.is_available():
        return False
    try:
        from gsplat.cuda._backend import _C
    except Exception:  # noqa: BLE001 - any failure means "not usable"
        return False
    return _C is not None


def resolve_backend(backend: str, device: torch.device, dtype: torch.dtype = torch.float32) -> str:
    """The backend that ``rasterization`` would use for tensors on ``device`` of ``dtype``.

    "auto" takes gsplat only for float32 CUDA tensors (gsplat's kernels are float32 only).
    """
    if backend not in BACKENDS:
        raise RenderError(f"backend must be one of {BACKENDS}, got {backend!r}")
    source = "backend argument"
    if backend == "auto":
        env = os.environ.get(BACKEND_ENV, "").strip().lower()
        if env:
            if env not in BACKENDS:
                raise RenderError(
                    f"{BACKEND_ENV}={env!r} is not one of {BACKENDS}; unset it or pick one"
                )
            backend, source = env, f"{BACKEND_ENV}"
    if backend == "auto":
        use_gsplat = device.type == "cuda" and dtype == torch.float32 and gsplat_available()
        return "gsplat" if use_gsplat else "torch"
    if backend == "gsplat":
        if device.type != "cuda":
            raise RenderError(
                f"backend 'gsplat' (from {source}) needs CUDA tensors, got tensors on {device}; "
                "move them to the GPU or use backend='torch'"
            )
        if not gsplat_available():
            raise MissingDependencyError(
                "backend 'gsplat' needs gsplat 1.5.3 with a working CUDA extension "
                "(pip install gsplat==1.5.3 packaging; needs nvcc + ninja for its first JIT build); "
                "or use backend='torch'"
            )
    return backend


def _check(name: str, t: Tensor | None, shape: tuple) -> None:
    """Shape check with None as a wildcard dimension."""
    if t is None:
        raise RenderError(f"{name} is required")
    ok = t.dim() == len(shape) and all(s is None or s == d for s, d in zip(shape, t.shape))
    if not ok:
        want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
        raise RenderError(f"{name} must have shape {want}, got {list(t.shape)}")


def rasterization(
    means: Tensor,  # [N, 3] world (or [..., N, 3]: batch dimensions, see _rasterization_batched)
    quats: Tensor | None,  # [N, 4] wxyz (normalized inside), or None with covars
    scales: Tensor | None,  # [N, 3] activated, or None with covars
    opacities: Tensor,  # [N] activated, in (0, 1)
    colors: Tensor,  # [N, D] or [C, N, D]; [N, K, 3] or [C, N, K, 3] SH coefficients with sh_degree
    viewmats: Tensor,  # [C, 4, 4] world-to-camera (OpenCV)
    Ks: Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    *,
    near_plane: float = 0.01,
    far_plane: float = 1e10,
    eps2d: float = 0.3,
    radius_clip: float = 0.0,
    sh_degree: int | None = None,
    backgrounds: Tensor | None = None,  # [C, D]
    render_mode: str = "RGB",
    covars: Tensor | None = None,  # [N, 3, 3] world covariances; quats/scales ignored
    packed: bool = False,
    absgrad: bool = False,
    tile_size: int = 16,
    backend: str = "auto",
    rasterize_mode: str = "classic",
    max_pairs: int = DEFAULT_MAX_PAIRS,
) -> tuple[Tensor, Tensor, dict[str, Any]]:
    """Rasterize N 3D Gaussians into C images (gsplat 1.5.3 semantics, packed=False).

    Returns ``render_colors`` [C, H, W, X] (X = D, 1 for "D"/"ED", D + 1 for "RGB+D"/"RGB+ED";
    depth last), ``render_alphas`` [C, H, W, 1] and ``meta`` with at least ``means2d`` [C, N, 2]
    (in the graph: ``retain_grad()`` it for densification), ``radii`` [C, N, 2] int32 (0 =
    culled), ``depths`` [C, N], ``conics`` [C, N, 3], ``opacities`` [C, N], ``width``,
    ``height``, ``n_cameras``, ``tile_size`` and ``backend``. "D" is accumulated depth
    sum(w z); "ED" is expected depth sum(w z) / alpha (alpha clamped at 1e-10).

    ``tile_size`` and ``packed`` matter to gsplat only (the torch backend's output does not
    depend on tiles); ``packed=True`` is refused since meta's layout would change. ``max_pairs``
    bounds the torch backend's memory (candidate pixel-Gaussian pairs per band of rows).
    Arguments after ``height`` are keyword-only (gsplat's positional order differs from ours).
    """
    scene = (means, quats, scales, opacities, colors, viewmats, Ks, width, height)
    # the options every backend takes (gsplat's names)
    options = dict(
        near_plane=near_plane, far_plane=far_plane, eps2d=eps2d, radius_clip=radius_clip,
        sh_degree=sh_degree, backgrounds=backgrounds, render_mode=render_mode, covars=covars,
        tile_size=tile_size, rasterize_mode=rasterize_mode,
    )  # fmt: skip
    if means is not None and means.dim() > 2:
        return _rasterization_batched(
            *scene, **options, packed=packed, absgrad=absgrad, backend=backend, max_pairs=max_pairs
        )
    _validate(scene, sh_degree, backgrounds, render_mode, covars, packed, rasterize_mode)
    chosen = resolve_backend(backend, means.device, means.dtype)
    if chosen == "gsplat":
        from .gsplat_backend import rasterization_gsplat

        colors_out, alphas, meta = rasterization_gsplat(*scene, **options, absgrad=absgrad)
        meta["backend"] = "gsplat"
        return colors_out, alphas, meta
    if absgrad:
        raise RenderError(
            "absgrad=True is only implemented by the gsplat backend; use absgrad=False with backend='torch'"
        )
    return rasterization_torch(*scene, **options, max_pairs=max_pairs)


def _validate(
    scene: tuple, sh_degree, backgrounds, render_mode, covars, packed, rasterize_mode
) -> None:
    """The argument checks of one (unbatched) ``rasterization`` call; RenderError names the argument.

    ``scene``: its positional arguments (means ... height)."""
    means, quats, scales, opacities, colors, viewmats, Ks, width, height = scene
    if render_mode not in RENDER_MODES:
        raise RenderError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
    if rasterize_mode not in ("classic", "antialiased"):
        raise RenderError(
            f"rasterize_mode must be 'classic' or 'antialiased', got {rasterize_mode!r}"
        )
    if packed:
        raise RenderError(
            "packed=True is not supported: pass packed=False (meta is then [C, N, ...])"
        )
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise RenderError(f"width and height must be positive ints, got {width!r} x {height!r}")
    _check("means", means, (None, 3))
    n = means.shape[0]
    _check("opacities", opacities, (n,))
    _check("viewmats", viewmats, (None, 4, 4))
    n_cam = viewmats.shape[0]
    _check("Ks", Ks, (n_cam, 3, 3))
    if covars is not None:
        _check("covars", covars, (n, 3, 3))
    else:
        _check("quats", quats, (n, 4))
        _check("scales", scales, (n, 3))
    if sh_degree is None:
        if colors.dim() == 2:
            _check("colors", colors, (n, None))
        else:
            _check("colors", colors, (n_cam, n, None))
    else:
        if colors.dim() == 3:
            _check("colors (SH)", colors, (n, None, 3))
        else:
            _check("colors (SH)", colors, (n_cam, n, None, 3))
        if not 0 <= sh_degree <= 3 or (sh_degree + 1) ** 2 > colors.shape[-2]:
            raise RenderError(
                f"sh_degree={sh_degree} needs 0 <= sh_degree <= 3 and (sh_degree + 1)^2 <= "
                f"{colors.shape[-2]} coefficients"
            )
    if backgrounds is not None:
        _check("backgrounds", backgrounds, (n_cam, None))
    tensors = [
        t
        for t in (means, quats, scales, opacities, colors, viewmats, Ks, backgrounds, covars)
        if t is not None
    ]
    devices = {t.device for t in tensors}
    if len(devices) != 1:
        raise RenderError(
            f"all tensors must be on one device, got {sorted(str(d) for d in devices)}"
        )


def _flatten_batch(means, quats, scales, opacities, colors, viewmats, Ks, covars, backgrounds):
    """The batch dimensions of ``means`` -> (batch shape, B, {argument: tensor with the batch
    flattened to one leading dimension of B}); RenderError naming an argument that lacks them."""
    batch = tuple(means.shape[:-2])
    nb = len(batch)
    B = math.prod(batch)

    def per_batch(name, t, rest):
        if t is None:
            return None
        if tuple(t.shape[:nb]) != batch or t.dim() != nb + rest:
            raise RenderError(
                f"{name} must have the batch dimensions {list(batch)} of means in front and {rest} more, "
                f"got {list(t.shape)}"
            )
        return t.reshape(B, *t.shape[nb:])

    flat = {
        "means": per_batch("means", means, 2),
        "quats": per_batch("quats", quats, 2),
        "scales": per_batch("scales", scales, 2),
        "opacities": per_batch("opacities", opacities, 1),
        "viewmats": per_batch("viewmats", viewmats, 3),
        "Ks": per_batch("Ks", Ks, 3),
        "covars": per_batch("covars", covars, 3),
        "backgrounds": per_batch("backgrounds", backgrounds, 2),
    }
    if colors is None or tuple(colors.shape[:nb]) != batch:
        raise RenderError(
            f"colors must have the batch dimensions {list(batch)} of means in front, "
            f"got {None if colors is None else list(colors.shape)}"
        )
    flat["colors"] = colors.reshape(B, *colors.shape[nb:])
    return batch, B, flat


def _scene_at(flat: dict[str, Tensor | None], i: int) -> dict[str, Tensor | None]:
    """Scene ``i`` of the flattened batch, by argument name."""
    return {k: (v[i] if v is not None else None) for k, v in flat.items()}


def _scene_tensors(one: dict[str, Tensor | None]) -> list[Tensor | None]:
    """``rasterization``'s leading tensor arguments (means ... Ks) of one scene, in order."""
    return [one[k] for k in ("means", "quats", "scales", "opacities", "colors", "viewmats", "Ks")]


def _batched_gsplat(scene: tuple, flat: dict[str, Tensor | None], kw: dict[str, Any]):
    """gsplat on the whole batch in one launch, after the unbatched checks on the first scene.

    ``scene``: the batched positional arguments of ``rasterization`` (means ... height)."""
    one = _scene_at(flat, 0)
    width, height = scene[-2:]
    _validate(
        (*_scene_tensors(one), width, height), kw["sh_degree"], one["backgrounds"],
        kw["render_mode"], one["covars"], kw["packed"], kw["rasterize_mode"],
    )  # fmt: skip
    from .gsplat_backend import rasterization_gsplat

    gsplat_keys = (
        "near_plane", "far_plane", "eps2d", "radius_clip", "sh_degree", "backgrounds",
        "render_mode", "covars", "absgrad", "tile_size", "rasterize_mode",
    )  # fmt: skip
    colors_out, alphas, meta = rasterization_gsplat(*scene, **{k: kw[k] for k in gsplat_keys})
    meta["backend"] = "gsplat"
    return colors_out, alphas, meta


def _rasterization_batched(
    means, quats, scales, opacities, colors, viewmats, Ks, width, height, **kw
):
    """Leading batch dimensions (gsplat 1.5's ``[..., N, 3]`` / ``[..., C, 4, 4]`` layout): B
    independent scenes, each with its own Gaussians and cameras, rendered in one call.

    gsplat takes the batch as it is (one launch for all B); the torch backend renders the B scenes
    one by one. Outputs gain the batch dimensions in front: colors [..., C, H, W, X], alphas
    [..., C, H, W, 1], meta's per-camera entries [..., C, N, ...]; ``meta["n_batches"]`` = B.
    """
    batch, B, flat = _flatten_batch(
        means, quats, scales, opacities, colors, viewmats, Ks, kw["covars"], kw["backgrounds"]
    )
    if resolve_backend(kw["backend"], means.device, means.dtype) == "gsplat":
        scene = (means, quats, scales, opacities, colors, viewmats, Ks, width, height)
        return _batched_gsplat(scene, flat, kw)
    per_scene = {k: v for k, v in kw.items() if k not in ("covars", "backgrounds")}
    outs = []
    for i in range(B):
        one = _scene_at(flat, i)
        outs.append(
            rasterization(
                *_scene_tensors(one),
                width,
                height,
                backgrounds=one["backgrounds"],
                covars=one["covars"],
                **per_scene,
            )
        )
    colors_out = torch.stack([o[0] for o in outs]).reshape(*batch, *outs[0][0].shape)
    alphas = torch.stack([o[1] for o in outs]).reshape(*batch, *outs[0][1].shape)
    meta = dict(outs[0][2])
    for k, v in outs[0][2].items():
        if isinstance(v, Tensor):
            meta[k] = torch.stack([o[2][k] for o in outs]).reshape(*batch, *v.shape)
    meta["n_batches"] = B
    return colors_out, alphas, meta
