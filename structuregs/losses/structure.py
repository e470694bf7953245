"""Structure images and the part fitting losses (coverage, margin) of StructureGS.

A part's *structure image* is its box rendered as a solid white silhouette: points are sampled
uniformly in the canonical cube [-1, 1]^3, mapped to the world by the part's box transform

    state 0:  x = R0 (s * mu) + t0          (s = half-extents, columns of R0 = box axes)
    state 1:  x = R1 (R0 (s * mu) + t0) + t1

and splatted as white Gaussians; the rasterizer's accumulated alpha is the image (1 inside the
box's silhouette, 0 outside, differentiable w.r.t. s, R0, t0, R1, t1 through the point
positions and covariances).

Point size (why a silhouette is solid). With n points per box the projected point density on a
face-on view of a box face of canonical area 4 is n / 4 per canonical unit^2. A splat of
canonical standard deviation sigma_c adds "optical depth" o * 2 pi sigma_c^2 per point, so the
interior reaches tau = o * n * pi * sigma_c^2 / 2 and an alpha of 1 - exp(-tau). We use

    sigma_c = radius_factor * 2 / sqrt(n)          (radius_factor = 1.5 by default)

i.e. 1.5 x the mean spacing of the points projected on a face, which gives tau ~ 14 (alpha
0.99999 on average, no visible holes even with Poisson clumping), and the Gaussians are
*isotropic in the canonical cube*: in the world their covariance is R S (sigma_c^2 I) S R^T, the
same map the part model applies to its own Gaussians. This keeps the fill density independent of
the box's aspect ratio (a 1 cm thick drawer front is as solid, and its edge as sharp relative to
its thickness, as a cube) and independent of the image resolution (a splat of a box covering
p pixels across is ~ 1.5 * p / sqrt(n) pixels wide, e.g. 2.3 px for 100 px and n = 4096; the
rasterizer's 0.3 px^2 dilation keeps sub-pixel splats visible).

Edge bias. Splats near a face spill outside the box, and the rasterizer's 0.3 px^2 dilation
blurs the silhouette by about half a pixel. ``sample_canonical_points(inset=...)`` shrinks the
sampling cube to [-(1 - inset), 1 - inset]^3 to compensate; :func:`default_inset` is
DEFAULT_INSET_FACTOR * sigma_c. Measured on CPU (a 1.0 x 0.6 x 0.3 box, 3 views, the box scaled
by f; the table gives the f that minimizes 100 coverage + 50 margin against the box's exact
mask, on a grid of f with steps of 0.03, 0.02 for the 128 px row):

    image, points     inset 0    0.5 sigma_c    1.0 sigma_c
    48 px, 2048       0.94       0.97           1.00
    64 px, 4096       0.97       0.97           1.00
    96 px, 2048       1.00       1.03           1.06
    128 px, 4096      1.00       1.02           1.04

The bias is mostly a pixel effect (it fades with resolution), so no single inset cancels it;
0.5 sigma_c (the default) keeps it within about -3% .. +3% over this range. Not measured at the
paper's 800 px (expected: inset 0 and 0.5 both within ~2%).

The losses are means over pixels (the paper writes L1 norms; means make the weights 100 / 50
independent of image size and number of cameras):

    coverage = mean_{c,h,w} (1 - I_all) * M
    margin   = mean_k mean_{c,h,w} I_k * (1 - M)

with the union I_all = 1 - prod_k (1 - I_k) (exact for alpha compositing: the alpha of a set of
white splats does not depend on their depth order, so rendering all parts at once gives the same
union up to the rasterizer's early stop at T < 1e-4).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch

STRUCT_OPACITY = 0.99  # per-splat opacity; the rasterizer clamps alpha at 0.999
DEFAULT_RADIUS_FACTOR = 1.5
DEFAULT_INSET_FACTOR = 0.5  # inset = DEFAULT_INSET_FACTOR * sigma_c (see module docstring)


def sample_canonical_points(
    n: int,
    generator: torch.Generator | None = None,
    inset: float = 0.0,
    device: str | torch.device | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """n points uniform in [-(1 - inset), 1 - inset]^3 -> [n, 3]. Seeded by ``generator``."""
    if n <= 0:
        raise ValueError(f"n must be positive, got {n}")
    if not 0.0 <= inset < 1.0:
        raise ValueError(f"inset must be in [0, 1), got {inset}")
    if generator is not None and device is None:
        device = generator.device
    u = torch.rand((n, 3), generator=generator, device=device, dtype=dtype)
    return (2.0 * u - 1.0) * (1.0 - inset)


def canonical_sigma(n: int, radius_factor: float = DEFAULT_RADIUS_FACTOR) -> float:
    """Canonical std of the structure splats for n points per box (see module docstring)."""
    return radius_factor * 2.0 / math.sqrt(n)


def default_inset(n: int, radius_factor: float = DEFAULT_RADIUS_FACTOR) -> float:
    """Inset of the sampling cube that cancels the splats' edge spill for n points per box."""
    return min(0.5, DEFAULT_INSET_FACTOR * canonical_sigma(n, radius_factor))


def _box_args(scale, R0, t0):
    single = scale.dim() == 1
    if single:
        scale, R0, t0 = scale[None], R0[None], t0[None]
    if scale.shape[-1:] != (3,) or R0.shape[-2:] != (3, 3) or t0.shape[-1:] != (3,):
        raise ValueError(
            f"box transform must be scale [K, 3], R0 [K, 3, 3], t0 [K, 3] (or unbatched), got "
            f"{tuple(scale.shape)}, {tuple(R0.shape)}, {tuple(t0.shape)}"
        )
    K = scale.shape[0]
    if R0.shape[0] != K or t0.shape[0] != K:
        raise ValueError(
            f"scale/R0/t0 disagree on the number of boxes: {scale.shape[0]}, {R0.shape[0]}, {t0.shape[0]}"
        )
    return single, scale, R0, t0


def box_points_world(
    points_canon: torch.Tensor,  # [N, 3] (shared by all boxes) or [K, N, 3]
    scale: torch.Tensor,  # [3] or [K, 3] half-extents s
    R0: torch.Tensor,  # [3, 3] or [K, 3, 3]
    t0: torch.Tensor,  # [3] or [K, 3]
    R1: torch.Tensor | None = None,  # [3, 3] or [K, 3, 3]
    t1: torch.Tensor | None = None,  # [3] or [K, 3]
) -> torch.Tensor:
    """World positions R0 (s * mu) + t0, then R1 x + t1 when (R1, t1) are given (state 1).

    Returns [N, 3] for one box (unbatched scale/R0/t0), [K, N, 3] for K boxes.
    """
    single, scale, R0, t0 = _box_args(scale, R0, t0)
    K = scale.shape[0]
    if points_canon.dim() == 2:
        points_canon = points_canon.unsqueeze(0).expand(K, -1, -1)
    if points_canon.dim() != 3 or points_canon.shape[0] != K or points_canon.shape[-1] != 3:
        raise ValueError(
            f"points_canon must be [N, 3] or [{K}, N, 3], got {tuple(points_canon.shape)}"
        )
    x = (points_canon * scale[:, None, :]) @ R0.transpose(-1, -2) + t0[:, None, :]
    if (R1 is None) != (t1 is None):
        raise ValueError("give both R1 and t1 (state 1) or neither (state 0)")
    if R1 is not None:
        assert t1 is not None  # given together with R1 (checked above)
        if R1.dim() == 2:
            R1, t1 = R1.expand(K, 3, 3), t1.expand(K, 3)
        if R1.shape != (K, 3, 3) or t1.shape != (K, 3):
            raise ValueError(
                f"R1/t1 must be [{K}, 3, 3]/[{K}, 3], got {tuple(R1.shape)}/{tuple(t1.shape)}"
            )
        x = x @ R1.transpose(-1, -2) + t1[:, None, :]
    return x[0] if single else x


def box_point_covariances(
    scale: torch.Tensor,  # [K, 3]
    R0: torch.Tensor,  # [K, 3, 3]
    sigma_c: float,
    R1: torch.Tensor | None = None,  # [K, 3, 3]
) -> torch.Tensor:
    """World covariance of a canonical-isotropic splat per box: R S (sigma_c^2 I) S R^T with
    R = R0 (state 0) or R1 R0 (state 1) -> [K, 3, 3]."""
    R = R0 if R1 is None else R1 @ R0
    M = R * (scale * sigma_c).unsqueeze(-2)  # R @ diag(s sigma_c)
    return M @ M.transpose(-1, -2)


def _default_rasterizer() -> Callable:
    try:
        from structuregs.render import rasterization
    except ImportError as exc:  # pragma: no cover - depends on the render package
        raise ImportError(
            "structuregs.render.rasterization is not available; pass rasterize_fn explicitly"
        ) from exc
    return rasterization


def render_structure(
    points_per_part: Sequence[torch.Tensor] | torch.Tensor,  # K x [N_k, 3] or [K, N, 3]
    viewmats: torch.Tensor,  # [C, 4, 4] world-to-camera (OpenCV), or [K, C, 4, 4]: cameras per part
    Ks: torch.Tensor,  # [C, 3, 3] or [K, C, 3, 3]
    width: int,
    height: int,
    point_radius: float | torch.Tensor | None = None,  # world std: float or [K]
    rasterize_fn: Callable | None = None,
    point_covars: Sequence[torch.Tensor] | None = None,  # K x [N_k, 3, 3] or [3, 3]
    opacity: float = STRUCT_OPACITY,
    batch_parts: bool | None = None,
    **raster_kwargs,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-part structure images [K, C, H, W] and their union [C, H, W] (alphas in [0, 1]).

    Every point is a white Gaussian with opacity ``opacity``: isotropic with world standard
    deviation ``point_radius`` (one float, or one per part [K]), or with explicit world
    covariances ``point_covars`` (per part, one [3, 3] shared by its points or [N_k, 3, 3]).
    ``rasterize_fn`` follows docs/renderer_api.md (default ``structuregs.render.rasterization``);
    extra keyword arguments (e.g. ``backend``, ``near_plane``) are passed to it. ``batch_parts``:
    render the parts as one batched call (``means [K, N, 3]``; needs equal point counts and a
    rasterizer with batch dimensions); None = when ``rasterize_fn`` is that default.
    """
    if rasterize_fn is None:
        rasterize_fn = _default_rasterizer()
    parts = (
        list(points_per_part)
        if not torch.is_tensor(points_per_part)
        else list(points_per_part.unbind(0))
    )
    K = len(parts)
    if K == 0:
        raise ValueError("render_structure needs at least one part")
    per_part_cameras = viewmats.dim() == 4 and viewmats.shape[0] == K
    if viewmats.shape[-2:] != (4, 4) or not (viewmats.dim() == 3 or per_part_cameras):
        raise ValueError(
            f"viewmats must be [C, 4, 4] or [{K}, C, 4, 4], got {tuple(viewmats.shape)}"
        )
    if Ks.shape != (*viewmats.shape[:-2], 3, 3):
        raise ValueError(
            f"Ks must be [{', '.join(map(str, viewmats.shape[:-2]))}, 3, 3], got {tuple(Ks.shape)}"
        )
    if (point_radius is None) == (point_covars is None):
        raise ValueError("give exactly one of point_radius and point_covars")
    if point_covars is not None and len(point_covars) != K:
        raise ValueError(f"point_covars has {len(point_covars)} entries for {K} parts")
    if point_radius is not None:
        radii = torch.as_tensor(point_radius, dtype=parts[0].dtype, device=parts[0].device)
        radii = radii.expand(K) if radii.dim() == 0 else radii
        if radii.shape != (K,):
            raise ValueError(f"point_radius must be a float or [{K}], got {tuple(radii.shape)}")
    covs_all, sizes = [], set()
    for k, pts in enumerate(parts):
        if pts.dim() != 2 or pts.shape[-1] != 3:
            raise ValueError(f"part {k}: points must be [N, 3], got {tuple(pts.shape)}")
        N = pts.shape[0]
        if point_covars is not None:
            cov = point_covars[k].to(pts)
            cov = cov.expand(N, 3, 3) if cov.dim() == 2 else cov
            if cov.shape != (N, 3, 3):
                raise ValueError(
                    f"part {k}: point_covars must be [3, 3] or [{N}, 3, 3], got {tuple(cov.shape)}"
                )
        else:
            eye = torch.eye(3, dtype=pts.dtype, device=pts.device)
            cov = (radii[k] ** 2 * eye).expand(N, 3, 3)
        covs_all.append(cov)
        sizes.add(N)
    if batch_parts is None:
        from structuregs.render import rasterization

        batch_parts = rasterize_fn is rasterization
    C = viewmats.shape[-3]
    vm, Kc = viewmats.to(parts[0]), Ks.to(parts[0])
    if vm.dim() == 3:
        vm, Kc = vm.expand(K, C, 4, 4), Kc.expand(K, C, 3, 3)

    def splat(pts, cov, vm, Kc):  # pts [..., N, 3], cov [..., N, 3, 3] -> alphas [..., C, H, W]
        ones = torch.ones(pts.shape[:-1], dtype=pts.dtype, device=pts.device)
        _, alphas, _ = rasterize_fn(
            means=pts,
            quats=None,
            scales=None,
            opacities=opacity * ones,
            colors=ones[..., None],
            viewmats=vm,
            Ks=Kc,
            width=int(width),
            height=int(height),
            covars=cov.contiguous(),
            packed=False,
            **raster_kwargs,
        )
        return alphas[..., 0]

    if batch_parts and len(sizes) == 1:
        # all K parts in one call (batch dimension K: one launch on gsplat)
        pts_all = points_per_part if torch.is_tensor(points_per_part) else torch.stack(parts)
        struct_parts = splat(pts_all, torch.stack(covs_all), vm, Kc)
    else:
        struct_parts = torch.stack(
            [splat(*a) for a in zip(parts, covs_all, vm, Kc)], 0
        )  # [K, C, H, W]
    struct_all = 1.0 - torch.prod(1.0 - struct_parts, dim=0)
    return struct_parts, struct_all


def box_structure_images(
    points_canon: torch.Tensor,  # [N, 3] or [K, N, 3], from sample_canonical_points
    scale: torch.Tensor,  # [K, 3] half-extents s
    R0: torch.Tensor,  # [K, 3, 3]
    t0: torch.Tensor,  # [K, 3]
    viewmats: torch.Tensor,  # [C, 4, 4]
    Ks: torch.Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    R1: torch.Tensor | None = None,  # [K, 3, 3] (state 1)
    t1: torch.Tensor | None = None,  # [K, 3]
    radius_factor: float = DEFAULT_RADIUS_FACTOR,
    rasterize_fn: Callable | None = None,
    **raster_kwargs,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Structure images of K boxes at state 0 (or state 1 with R1, t1): the trainer's entry point.

    Splats are isotropic in the canonical cube with sigma_c = radius_factor * 2 / sqrt(N) (see the
    module docstring). Returns (struct_parts [K, C, H, W], struct_all [C, H, W]).
    """
    _, scale, R0, t0 = _box_args(scale, R0, t0)
    pts = box_points_world(points_canon, scale, R0, t0, R1, t1)  # [K, N, 3]
    sigma_c = canonical_sigma(pts.shape[1], radius_factor)
    if R1 is not None and R1.dim() == 2:
        R1 = R1.expand_as(R0)
    covs = box_point_covariances(scale, R0, sigma_c, R1)  # [K, 3, 3]
    return render_structure(
        pts,
        viewmats,
        Ks,
        width,
        height,
        point_covars=list(covs.unbind(0)),
        rasterize_fn=rasterize_fn,
        **raster_kwargs,
    )


def _mask_float(mask: torch.Tensor, like: torch.Tensor, name: str) -> torch.Tensor:
    if mask.dim() == like.dim() + 1 and mask.shape[-1] == 1:
        mask = mask[..., 0]
    if mask.shape != like.shape:
        raise ValueError(
            f"{name}: mask {tuple(mask.shape)} must match the structure image {tuple(like.shape)}"
        )
    return mask.to(dtype=like.dtype, device=like.device)


def coverage_loss(
    struct_all: torch.Tensor,  # [C, H, W] union structure image
    mask: torch.Tensor,  # [C, H, W] object mask (bool or float in [0, 1]; [C, H, W, 1] accepted)
) -> torch.Tensor:
    """mean (1 - I_all) * M: object pixels no box covers. Scalar (unweighted; lambda = 100)."""
    if struct_all.dim() != 3:
        raise ValueError(f"struct_all must be [C, H, W], got {tuple(struct_all.shape)}")
    M = _mask_float(mask, struct_all, "coverage_loss")
    return ((1.0 - struct_all) * M).mean()


def margin_loss(
    struct_parts: torch.Tensor,  # [K, C, H, W] per-part structure images
    mask: torch.Tensor,  # [C, H, W]
) -> torch.Tensor:
    """mean over parts of mean I_k * (1 - M): box area outside the object. Scalar (lambda = 50)."""
    if struct_parts.dim() != 4:
        raise ValueError(f"struct_parts must be [K, C, H, W], got {tuple(struct_parts.shape)}")
    M = _mask_float(mask, struct_parts[0], "margin_loss")
    return (struct_parts * (1.0 - M)).mean()
