"""Settings of TSDF mesh extraction, their presets, and the error a part's extraction raises."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from structuregs.errors import StructureGSError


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
    measured_clip_voxels / shell_voxels: where the capture has depth maps, voxels that a view
        updated at most ``shell_voxels`` behind a surface are clipped to the box grown by
        ``measured_clip_voxels`` instead (a thin part's box may sit behind its measured surface).
    carve_close_px: background pixels carve free space, except gaps inside the silhouette
        narrower than twice this (a morphological closing), where alpha is unreliable.
    max_depth_std_voxels: pixels whose blended Gaussian depths spread more than this many
        voxels (std) are not integrated: their expected depth mixes two surfaces.
    carve_front: voxels no integrated depth reached are carved where a view sees them more than
        the truncation in front of a pixel's front depth (the soft minimum of its blended
        depths), so a cavity seen only through pixels whose depths spread too much (a drawer's
        inside) is empty instead of solid.
    use_measured_depth: where the capture has depth maps, a pixel at which the part renders
        opaque within ``measured_tol_voxels`` of the measured depth integrates the measured
        depth instead of the rendered one (``fusion._with_measured``).
    measured_tol_voxels: how far (voxels) the measured depth may lie outside the part's
        rendered depths (front to expected) and still be taken as this part's surface.
    carve_behind_measured: a pixel where the part is transparent carves beyond the grid even
        where a surface was measured (off: the space behind a measured surface is unknown).
    clip_to_measured: with measured depth, the field is also cut where the part's box reaches
        beyond the surface measured on the part (``fusion.measured_extent``): never-seen space
        there (below a cabinet shot from above) is closed at the lowest measured surface, not
        at the fitted box's face.
    extent_percentile / min_extent_points: the measured extent runs between this percentile
        and 100 minus it of the measured points, per box axis; with fewer points, no cut.
    observed_margin_voxels: a measured depth map carves the voxels more than this many voxels
        in front of its surface (along the ray) out of every part (``_carve_observed``).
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
    measured_clip_voxels: float = 5.0
    shell_voxels: float = 1.5
    carve_close_px: int = 2
    max_depth_std_voxels: float = 1.5
    carve_front: bool = True
    use_measured_depth: bool = True
    measured_tol_voxels: float = 3.0
    carve_behind_measured: bool = False
    clip_to_measured: bool = True
    extent_percentile: float = 0.1
    min_extent_points: int = 200
    observed_margin_voxels: float = 3.0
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
        if not (0 <= self.extent_percentile < 50):
            raise ValueError(f"extent_percentile must be in [0, 50), got {self.extent_percentile}")
        for name in ("measured_tol_voxels", "observed_margin_voxels", "shell_voxels"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        return asdict(self)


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
