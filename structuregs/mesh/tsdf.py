"""Per-part meshes by TSDF fusion of depth and color rendered from each part's Gaussians.

For one part (docs/post_processing.md):

1. Render that part's Gaussians alone ("RGB+ED") at every training camera of state 0 and,
   optionally, at every state-1 camera mapped into the part's state-0 frame (viewmat V1 @ T1),
   which fills what state 0 hides (the inside of an opened drawer, the back of a door).
2. Fuse into an open3d ``UniformTSDFVolume`` laid in the part's oriented box (padded): pixels
   with alpha >= ``alpha_threshold`` give their expected depth; the others are background and get
   a depth beyond the box, which carves the free space in front of it.
3. Close the field: voxels that no view ever updated (occluded in every view or never seen, e.g.
   the underside of an object shot from above) are solid inside the part's box and empty outside
   it; a one-voxel empty border makes the zero level set closed, so marching cubes (scikit-image,
   Lewiner) gives a watertight surface.
4. Cleanup: keep the connected components whose area is at least ``min_component_fraction`` of
   the largest one (floaters go), optional Taubin smoothing, quadric decimation to
   ``face_budget`` (open3d), vertex colors from the fused color volume. A decimated mesh that lost
   watertightness is repaired or, failing that, replaced by a lighter decimation.

Everything is in the world frame at state 0, meters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from structuregs.capture.types import Camera
from structuregs.errors import MissingDependencyError, StructureGSError
from structuregs.mesh.cameras import scaled_camera, state1_camera_in_state0
from structuregs.model.types import FitResult, FittedPart, OrientedBox, PartGaussians


class MeshExtractionError(StructureGSError):
    """A part's mesh cannot be extracted (no Gaussians, nothing rendered, empty surface)."""


@dataclass(frozen=True)
class MeshConfig:
    """Options of TSDF mesh extraction.

    voxel_fraction: voxel edge = this x the longest edge of the part's box (1/128 -> about 128
        voxels across the part), bounded below by ``min_voxel_size`` (m) and above so the cubic
        volume has at most ``max_resolution`` voxels per side.
    sdf_trunc_voxels: TSDF truncation distance in voxels.
    alpha_threshold: pixels whose rendered alpha is below this are background (free space).
    box_pad: the volume extends the part's box by this fraction of its longest edge on each
        side (room for Gaussians' footprints beyond the box) plus the truncation distance.
    box_clip_voxels: the fused solid is intersected with the part's box grown by this many
        voxels (Gaussians live in their box; this closes the unseen underside at the box face).
    carve_close_px: background pixels carve free space, except gaps inside the silhouette
        narrower than twice this (a morphological closing), where alpha is unreliable.
    max_depth_std_voxels: pixels whose blended Gaussian depths spread more than this many
        voxels (std) are not integrated: their expected depth mixes two surfaces.
    use_state1: also fuse the state-1 cameras mapped into the part's state-0 frame.
    max_image_size: render at most this many pixels on the longest image side (K scaled).
    max_views_per_state: use at most this many cameras of each state, evenly spaced in the
        capture's order (0 = all).
    min_component_fraction: drop connected components with less area than this fraction of
        the largest component's (floaters).
    smooth_iterations: Taubin smoothing iterations (0 = none).
    face_budget: target triangle count of the visual mesh (0 = no decimation).
    camera_batch: cameras rendered per rasterizer call.
    backend / device: passed to ``structuregs.render.rasterization`` ("auto": gsplat on CUDA).
    """

    voxel_fraction: float = 1.0 / 128.0
    min_voxel_size: float = 5e-4
    max_resolution: int = 192
    sdf_trunc_voxels: float = 4.0
    alpha_threshold: float = 0.5
    box_pad: float = 0.05
    box_clip_voxels: float = 0.5
    carve_close_px: int = 2
    max_depth_std_voxels: float = 1.5
    use_state1: bool = True
    max_image_size: int = 512
    max_views_per_state: int = 0
    min_component_fraction: float = 0.05
    smooth_iterations: int = 0
    face_budget: int = 20_000
    camera_batch: int = 8
    backend: str = "auto"
    device: str = "cpu"

    def __post_init__(self) -> None:
        if not (0 < self.voxel_fraction <= 0.5):
            raise ValueError(f"voxel_fraction must be in (0, 0.5], got {self.voxel_fraction}")
        if not (0 < self.alpha_threshold < 1):
            raise ValueError(f"alpha_threshold must be in (0, 1), got {self.alpha_threshold}")
        if self.sdf_trunc_voxels < 1:
            raise ValueError(f"sdf_trunc_voxels must be >= 1, got {self.sdf_trunc_voxels}")
        if self.max_resolution < 8:
            raise ValueError(f"max_resolution must be >= 8, got {self.max_resolution}")
        if self.face_budget < 0:
            raise ValueError(f"face_budget must be >= 0, got {self.face_budget}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class RenderedView:
    """One rendered view of one part: rgb [H, W, 3] float in [0, 1], depth [H, W] z-depth (m),
    alpha [H, W] in [0, 1], the camera (in the part's state-0 frame) and optionally the per-pixel
    standard deviation of the blended Gaussian depths (m)."""

    camera: Camera
    rgb: np.ndarray  # [H, W, 3]
    depth: np.ndarray  # [H, W]
    alpha: np.ndarray  # [H, W]
    depth_std: np.ndarray | None = None  # [H, W] spread of the blended depths, if known


RenderFn = Callable[[PartGaussians, Sequence[Camera], MeshConfig], list[RenderedView]]


# ----------------------------------------------------------------------------- rendering


def render_part_views(
    gaussians: PartGaussians, cameras: Sequence[Camera], cfg: MeshConfig
) -> list[RenderedView]:
    """Render one part's Gaussians alone at ``cameras`` with the project rasterizer.

    One call per batch renders 5 features per Gaussian, its view-dependent color (SH evaluated
    here exactly as the rasterizer does: + 0.5, clamped at 0), its camera depth z and z^2, in
    "RGB+ED" mode. The expected depth is the depth; E[z^2] - E[z]^2 gives the depth spread
    per pixel, which flags pixels that blend a front and a back surface (their expected depth
    lies inside the part); ``RenderedView.depth_std`` carries it.
    """
    import torch

    from structuregs.render import rasterization
    from structuregs.render.sh import spherical_harmonics

    dev = torch.device(cfg.device)
    f32 = {"dtype": torch.float32, "device": dev}
    means = torch.as_tensor(gaussians.means, **f32)  # [N, 3]
    covars = torch.as_tensor(gaussians.covars, **f32)  # [N, 3, 3]
    opac = torch.as_tensor(gaussians.opacities, **f32)  # [N]
    sh = torch.as_tensor(gaussians.sh, **f32)  # [N, K, 3]
    out: dict[int, RenderedView] = {}
    groups: dict[tuple[int, int], list[int]] = {}
    for i, c in enumerate(cameras):
        groups.setdefault((c.width, c.height), []).append(i)
    for (w, h), ids in groups.items():
        for s in range(0, len(ids), cfg.camera_batch):
            batch = ids[s : s + cfg.camera_batch]
            V = torch.as_tensor(np.stack([cameras[i].viewmat for i in batch]), **f32)  # [C, 4, 4]
            K = torch.as_tensor(np.stack([cameras[i].K for i in batch]), **f32)  # [C, 3, 3]
            with torch.no_grad():
                centers = -torch.einsum("cji,cj->ci", V[:, :3, :3], V[:, :3, 3])  # [C, 3]
                dirs = means[None] - centers[:, None]  # [C, N, 3]
                rgb = torch.clamp_min(
                    spherical_harmonics(
                        gaussians.sh_degree, dirs, sh[None].expand(len(batch), -1, -1, -1)
                    )
                    + 0.5,
                    0.0,
                )  # [C, N, 3]
                z = torch.einsum("cj,nj->cn", V[:, 2, :3], means) + V[:, 2, 3][:, None]  # [C, N]
                feats = torch.cat([rgb, z[..., None], (z * z)[..., None]], dim=-1)  # [C, N, 5]
                colors, alphas, _ = rasterization(
                    means, None, None, opac, feats, V, K, w, h, render_mode="RGB+ED", covars=covars,
                    backend=cfg.backend,
                )  # fmt: skip
            colors, alphas = colors.cpu().numpy().astype(np.float64), alphas.cpu().numpy()[..., 0]
            for k, i in enumerate(batch):
                a = np.maximum(alphas[k], 1e-10)
                ez, ez2 = colors[k, ..., 3] / a, colors[k, ..., 4] / a
                std = np.sqrt(np.maximum(ez2 - ez * ez, 0.0))
                out[i] = RenderedView(
                    cameras[i],
                    np.clip(colors[k, ..., :3], 0, 1),
                    colors[k, ..., 5],
                    alphas[k],
                    depth_std=std,
                )
    return [out[i] for i in range(len(cameras))]


# ----------------------------------------------------------------------------- fusion


@dataclass
class _Grid:
    """Cubic voxel grid in the part's box frame: local = R^T (world - center)."""

    box: OrientedBox
    origin: np.ndarray  # [3] local coordinates of the grid corner
    voxel: float
    resolution: int
    trunc: float

    def to_world(self, local: np.ndarray) -> np.ndarray:  # [N, 3] -> [N, 3]
        return local @ np.asarray(self.box.rotation, float).T + np.asarray(self.box.center, float)

    def box_to_world(self) -> np.ndarray:  # [4, 4]: grid frame (origin at corner) -> world
        M = np.eye(4)
        R = np.asarray(self.box.rotation, float)
        M[:3, :3] = R
        M[:3, 3] = np.asarray(self.box.center, float) + R @ self.origin
        return M


def _make_grid(box: OrientedBox, cfg: MeshConfig) -> _Grid:
    h = np.asarray(box.half_extents, float)
    if not (np.isfinite(h).all() and (h > 0).all()):
        raise MeshExtractionError(f"part box has invalid half extents {h.tolist()}")
    longest = 2 * float(h.max())
    voxel = max(cfg.voxel_fraction * longest, cfg.min_voxel_size)
    trunc = cfg.sdf_trunc_voxels * voxel
    half = float(h.max()) + cfg.box_pad * longest + trunc + 2 * voxel
    res = math.ceil(2 * half / voxel)
    if res > cfg.max_resolution:
        res = cfg.max_resolution
        voxel = 2 * half / res
        trunc = cfg.sdf_trunc_voxels * voxel
    length = res * voxel
    return _Grid(box=box, origin=-np.full(3, length / 2), voxel=voxel, resolution=res, trunc=trunc)


def _far_depth(cam: Camera, grid: _Grid) -> float:
    """A depth beyond every voxel of the grid from this camera (background pixels carve)."""
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    local = grid.origin + corners * grid.resolution * grid.voxel
    z = (grid.to_world(local) @ cam.viewmat[:3, :3].T + cam.viewmat[:3, 3])[:, 2]
    return float(z.max() + 2 * grid.trunc + grid.voxel)


def _background(fg: np.ndarray, close_px: int) -> np.ndarray:
    """Pixels taken as background (they carve free space): outside the silhouette after a
    morphological closing of ``close_px`` px, so that low-alpha gaps between Gaussians inside a
    silhouette (narrower than 2 x close_px) do not bore tunnels into the part. Closing leaves the
    convex outline where it is: an outward margin would leave a ring of never-carved (hence
    solid) voxels around the part."""
    if close_px <= 0:
        return ~fg
    from scipy.ndimage import binary_closing

    p = close_px + 1
    closed = binary_closing(np.pad(fg, p), structure=np.ones((3, 3), bool), iterations=close_px)[
        p:-p, p:-p
    ]
    return ~(closed | fg)


def fuse_views(
    views: Sequence[RenderedView], box: OrientedBox, cfg: MeshConfig, part: str = "part"
):
    """Fuse rendered views into a closed TSDF field; return (field, colors, grid).

    field [R, R, R] float (negative inside) with a +1 border, colors [R, R, R, 3] in [0, 1].
    """
    try:
        import open3d as o3d
    except ImportError as e:  # pragma: no cover - environment
        raise MissingDependencyError(
            f"open3d is needed for TSDF meshes ({e}); pip install open3d==0.20.0 and, on Debian/"
            "Ubuntu, apt-get install -y libusb-1.0-0"
        ) from e

    grid = _make_grid(box, cfg)
    res = grid.resolution
    vol = o3d.pipelines.integration.UniformTSDFVolume(
        length=res * grid.voxel, resolution=res, sdf_trunc=grid.trunc,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8,
        origin=np.zeros((3, 1)),
    )  # fmt: skip
    to_world = grid.box_to_world()
    n_fg = n_opaque = 0
    for v in views:
        cam = v.camera
        fg = (v.alpha >= cfg.alpha_threshold) & np.isfinite(v.depth) & (v.depth > 0)
        carve = _background(fg, cfg.carve_close_px)
        n_opaque += int(fg.sum())
        if v.depth_std is not None:  # blends of a front and a back surface: no depth there
            fg &= v.depth_std <= cfg.max_depth_std_voxels * grid.voxel
        n_fg += int(fg.sum())
        depth = np.where(fg, v.depth, np.where(carve, _far_depth(cam, grid), 0.0)).astype(
            np.float32
        )
        color = (np.clip(v.rgb, 0, 1) * 255 + 0.5).astype(np.uint8)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(color)), o3d.geometry.Image(np.ascontiguousarray(depth)),
            depth_scale=1.0, depth_trunc=1e9, convert_rgb_to_intensity=False,
        )  # fmt: skip
        K = cam.K
        # open3d rounds projections to the nearest integer pixel (pixel centers at integers);
        # our K puts pixel centers at +0.5, hence the half-pixel shift of the principal point.
        intr = o3d.camera.PinholeCameraIntrinsic(
            cam.width,
            cam.height,
            float(K[0, 0]),
            float(K[1, 1]),
            float(K[0, 2]) - 0.5,
            float(K[1, 2]) - 0.5,
        )
        vol.integrate(rgbd, intr, cam.viewmat @ to_world)
    if n_fg == 0 and n_opaque > 0:
        raise MeshExtractionError(
            f"part {part!r}: {n_opaque} pixels have alpha >= {cfg.alpha_threshold}, but at every "
            f"one the blended Gaussian depths spread more than {cfg.max_depth_std_voxels:g} voxels "
            f"({cfg.max_depth_std_voxels * grid.voxel:.3g} m): the Gaussians are too spread out "
            "or translucent for a depth. Train longer, or raise MeshConfig.max_depth_std_voxels"
        )
    if n_fg == 0:
        raise MeshExtractionError(
            f"part {part!r}: no pixel of any view has alpha >= {cfg.alpha_threshold}; its Gaussians "
            "are not visible from the cameras (wrong cameras, or a part without opaque Gaussians)"
        )
    tw = np.asarray(vol.extract_volume_tsdf(), dtype=np.float32).reshape(
        res, res, res, 2
    )  # [x, y, z], z fastest
    weight = tw[..., 1]
    seen = weight > 0
    field = np.where(seen, tw[..., 0], np.float32(-1.0))  # never updated -> solid (see below)
    del tw, weight
    colors = (
        np.asarray(vol.extract_volume_color(), dtype=np.float32).reshape(res, res, res, 3) / 255.0
    )
    del vol

    # intersect with the part's box dilated by ``box_clip_voxels``: a part's Gaussians live in
    # its box, so solid beyond it is only the unseen band behind observed surfaces (e.g. the
    # underside of an object shot from above) and never-seen space; exact box SDF, broadcast
    idx = ((np.arange(res) + 0.5) * grid.voxel + grid.origin[0]).astype(np.float32)
    h = np.asarray(box.half_extents, float) + cfg.box_clip_voxels * grid.voxel
    qx = (np.abs(idx) - h[0])[:, None, None]
    qy = (np.abs(idx) - h[1])[None, :, None]
    qz = (np.abs(idx) - h[2])[None, None, :]
    outside = np.sqrt(np.maximum(qx, 0) ** 2 + np.maximum(qy, 0) ** 2 + np.maximum(qz, 0) ** 2)
    box_sdf = outside + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0)
    field = np.maximum(field, np.clip(box_sdf / grid.trunc, -1.0, 1.0).astype(np.float32))
    del outside, box_sdf
    field = np.pad(field, 1, constant_values=np.float32(1.0))
    colors = np.pad(colors, ((1, 1), (1, 1), (1, 1), (0, 0)), mode="edge")
    seen = np.pad(seen, 1, constant_values=False)
    return field, colors, seen, grid


# ----------------------------------------------------------------------------- surface


def _fill_colors(colors: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Give unknown voxels the color of the nearest known one (unseen faces stay plausible)."""
    from scipy.ndimage import distance_transform_edt

    if known.all() or not known.any():
        return colors
    _, ind = distance_transform_edt(~known, return_indices=True)
    return colors[ind[0], ind[1], ind[2]]


def _surface(field: np.ndarray, colors: np.ndarray, seen: np.ndarray, grid: _Grid, part: str):
    import trimesh

    try:
        from skimage.measure import marching_cubes
    except ImportError as e:  # pragma: no cover - environment
        raise MissingDependencyError(
            f"scikit-image is needed for marching cubes ({e}); pip install scikit-image"
        ) from e

    if field.min() >= 0 or field.max() <= 0:
        raise MeshExtractionError(
            f"part {part!r}: the fused TSDF has no surface (all empty or all solid)"
        )
    # no voxel exactly on the level: ties make coincident vertices that, once merged, pinch
    # the surface into non-manifold edges
    field = np.where(field == 0.0, 1e-6, field)
    verts, faces, _, _ = marching_cubes(
        field, level=0.0, spacing=(grid.voxel,) * 3, allow_degenerate=False
    )
    # padded index i -> voxel center (i - 1 + 0.5) * voxel + origin (grid/box frame)
    local = verts + grid.origin + (0.5 - 1.0) * grid.voxel
    world = grid.to_world(local)
    col = _fill_colors(colors, seen)
    vi = np.clip(np.rint(verts / grid.voxel).astype(int), 0, np.array(field.shape) - 1)
    vc = col[vi[:, 0], vi[:, 1], vi[:, 2]]
    # process=False: marching cubes already shares vertices; merging by position would glue
    # sheets that only touch (two cubes meeting at an edge) into non-manifold edges
    mesh = trimesh.Trimesh(
        world, faces, vertex_colors=(np.clip(vc, 0, 1) * 255).astype(np.uint8), process=False
    )
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _keep_main_components(mesh, min_fraction: float):
    import trimesh

    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh, 1, 0
    areas = np.array([p.area for p in parts])
    keep = [p for p, a in zip(parts, areas) if a >= min_fraction * areas.max()]
    return trimesh.util.concatenate(keep), len(keep), len(parts) - len(keep)


def _to_o3d(mesh):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, float)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)),
    )
    vc = np.asarray(mesh.visual.vertex_colors)[:, :3] / 255.0
    m.vertex_colors = o3d.utility.Vector3dVector(vc)
    return m


def _from_o3d(m):
    import trimesh

    vc = (np.clip(np.asarray(m.vertex_colors), 0, 1) * 255).astype(np.uint8)
    out = trimesh.Trimesh(
        np.asarray(m.vertices),
        np.asarray(m.triangles),
        vertex_colors=vc if len(vc) else None,
        process=False,  # keep open3d's vertex sharing (see _surface)
    )
    out.remove_unreferenced_vertices()
    return out


def _decimate(mesh, budget: int):
    """Quadric decimation to ``budget`` faces keeping watertightness when the input had it."""
    import trimesh

    if budget <= 0 or len(mesh.faces) <= budget:
        return mesh
    target = budget
    for _ in range(4):
        dec = _from_o3d(
            _to_o3d(mesh).simplify_quadric_decimation(target_number_of_triangles=int(target))
        )
        if not mesh.is_watertight or dec.is_watertight:
            return dec
        trimesh.repair.fill_holes(dec)
        if dec.is_watertight:
            return dec
        target *= 1.5  # gentler decimation until it stays closed
        if target >= len(mesh.faces):
            break
    return mesh


def mesh_from_views(
    views: Sequence[RenderedView],
    box: OrientedBox,
    cfg: MeshConfig = MeshConfig(),
    part: str = "part",
):
    """TSDF-fuse rendered views of one part (any depth source) into a cleaned trimesh."""
    field, colors, seen, grid = fuse_views(views, box, cfg, part)
    mesh = _surface(field, colors, seen, grid, part)
    mesh, kept, dropped = _keep_main_components(mesh, cfg.min_component_fraction)
    if cfg.smooth_iterations > 0:
        import open3d as o3d  # noqa: F401

        mesh = _from_o3d(
            _to_o3d(mesh).filter_smooth_taubin(number_of_iterations=cfg.smooth_iterations)
        )
    raw_faces = len(mesh.faces)
    mesh = _decimate(mesh, cfg.face_budget)
    if not mesh.is_watertight:
        import trimesh

        trimesh.repair.fill_holes(mesh)
    mesh.metadata["structuregs"] = {
        "part": part,
        "voxel_size": grid.voxel,
        "resolution": grid.resolution,
        "sdf_trunc": grid.trunc,
        "views": len(views),
        "components_kept": kept,
        "components_dropped": dropped,
        "faces_before_decimation": raw_faces,
        "faces": len(mesh.faces),
        "vertices": len(mesh.vertices),
        "watertight": bool(mesh.is_watertight),
        "volume": float(mesh.volume) if mesh.is_watertight else None,
        "area": float(mesh.area),
    }
    return mesh


def part_cameras(
    part: FittedPart,
    cameras_state0: Sequence[Camera],
    cameras_state1: Sequence[Camera] | None,
    cfg: MeshConfig,
) -> list[Camera]:
    """The cameras that see ``part`` in its state-0 frame (state-1 ones mapped through T1)."""

    def pick(cams: Sequence[Camera]) -> list[Camera]:
        n = cfg.max_views_per_state
        if n <= 0 or len(cams) <= n:
            return list(cams)
        return [cams[int(i)] for i in np.linspace(0, len(cams) - 1, n).round().astype(int)]

    cams = [scaled_camera(c, cfg.max_image_size) for c in pick(cameras_state0)]
    if cfg.use_state1 and cameras_state1:
        cams += [
            scaled_camera(state1_camera_in_state0(c, part.motion), cfg.max_image_size)
            for c in pick(cameras_state1)
        ]
    return cams


def extract_part_meshes(
    fit: FitResult,
    cameras_state0: Sequence[Camera],
    cameras_state1: Sequence[Camera] | None = None,
    cfg: MeshConfig = MeshConfig(),
    *,
    render_fn: RenderFn | None = None,
    parts: Sequence[str] | None = None,
    workers: int | None = None,
) -> dict:
    """One watertight (where possible), decimated, vertex-colored mesh per part.

    Returns part name -> trimesh.Trimesh in the world frame at state 0. ``render_fn`` replaces
    the rasterizer (tests, other depth sources); ``parts`` restricts to some part names;
    ``workers``: parts fused at once (default: the cores given to this run,
    ``structuregs.batch.cores.cores_given``).
    """
    if not cameras_state0:
        raise MeshExtractionError(
            "no state-0 cameras given: TSDF fusion needs the training cameras"
        )
    from structuregs.batch.cores import parallel_map

    render_fn = render_fn or render_part_views
    selected = [p for p in fit.parts if parts is None or p.name in parts]
    for part in selected:
        g = part.gaussians
        if g is None or len(g) == 0:
            raise MeshExtractionError(
                f"part {part.name!r} has no Gaussians; load the fit with its gaussians/part_{part.id}.ply"
            )

    def one(part: FittedPart):
        views = render_fn(
            part.gaussians, part_cameras(part, cameras_state0, cameras_state1, cfg), cfg
        )
        return mesh_from_views(views, part.box, cfg, part.name)

    # parts are independent: fuse them side by side, within the cores given to this run
    meshes = parallel_map(one, selected, workers)
    return {part.name: mesh for part, mesh in zip(selected, meshes)}


MESH_PRESETS: dict[str, MeshConfig] = {
    # the defaults: ~128 voxels across a part, images up to 512 px, every training view
    "paper": MeshConfig(),
    # CPU demo: ~64 voxels across a part, 128 px renders, 12 views per state, 5k faces
    "quick": MeshConfig(
        voxel_fraction=1.0 / 64.0, max_image_size=128, max_views_per_state=12, face_budget=5000
    ),
    # the `fine` CPU preset: ~96 voxels across a part, 256 px renders, 24 views per state
    "fine": MeshConfig(
        voxel_fraction=1.0 / 96.0, max_image_size=256, max_views_per_state=24, face_budget=10000
    ),
}


def mesh_preset(name: str) -> MeshConfig:
    """The named ``MeshConfig`` ("paper", "fine" or "quick"); override fields with dataclasses.replace."""
    if name not in MESH_PRESETS:
        raise ValueError(f"unknown mesh preset {name!r}; choose one of {sorted(MESH_PRESETS)}")
    return MESH_PRESETS[name]
