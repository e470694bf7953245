"""Training configuration: frozen dataclasses and the named presets ``paper`` and ``quick``.

``paper`` follows the StructureGS supplementary (10,000 steps; loss weights image 10, coverage
100, margin 50, contact 0.1, extent 0.01; image loss from step 400; contact and extent off at
1,500; 3DGS learning rates except means 1.6e-2 and T0/T1 1e-2; 10,000 Gaussians per part; full
resolution). ``quick`` is the CPU preset: small images, a few thousand Gaussians, ~1,200 steps,
the same schedule shape scaled to its length.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from structuregs.errors import StructureGSError
from structuregs.train.strategy import DensifyStrategy


@dataclass(frozen=True)
class LossWeights:
    image: float = 10.0
    """Weight of the photometric loss (1 - ssim) L1 + ssim D-SSIM, per state."""
    ssim: float = 0.2
    """lambda_ssim inside the photometric loss."""
    coverage: float = 100.0
    margin: float = 50.0
    contact: float = 0.1
    """SAT contact between the base box and every movable box (pairs (0, k))."""
    extent: float = 0.01
    """Extent regularizer -sum softmax(beta_k) . log s_k."""
    exposure: float = 1.0
    """Pull of each photo's colour transform back to the identity (train.exposure on)."""


@dataclass(frozen=True)
class Schedule:
    image_start: int = 400
    """First step with the photometric loss."""
    contact_stop: int = 1500
    """Contact loss is on for steps < contact_stop."""
    extent_stop: int = 1500
    """Extent regularizer is on for steps < extent_stop."""
    structure_stop: int = 0
    """Coverage/margin are on for steps < structure_stop (0 = always, as in the paper)."""
    sh_degree_interval: int = 1000
    """Raise the SH degree used for rendering by one every this many steps (3DGS)."""
    motion_search_step: int = 0
    """If > 0: steps before it fit the reference state only; at it, each movable part's T1 is
    set to the best of a fixed set of rigid motions by rendering the other state
    (structuregs.train.motion_search; not in the paper). 0 = off (the paper: T1 from identity)."""
    verify_measured_motions: bool = False
    """Also search the parts whose T1 the initialization measured on depth/SfM points, with the
    measured motion as one of the candidates: it is kept only if no other candidate renders the
    other state better (a drawer measured as a 90-deg turn onto the cabinet's side, where the
    turn "lands" on real surface). A replaced motion is then refined like a searched one."""
    motion_search_per_step: float = 1.0
    """The motion search scores at most this many candidates per part per training step of the
    run, spread evenly over its set, and refines the best by steps // 50 Adam steps (at most
    20): its cost follows the run's length. The quick preset's 1,000 steps score the whole set
    (up to about 800 motions a part); ``--steps 5`` scores 5."""


@dataclass(frozen=True)
class LearningRates:
    means: float = 1.6e-2
    """Raw canonical positions x (mu = tanh x); decays exponentially to means * means_final."""
    means_final: float = 0.01
    scales: float = 5e-3
    quats: float = 1e-3
    opacities: float = 5e-2
    sh0: float = 2.5e-3
    shN: float = 2.5e-3 / 20
    box: float = 1e-2
    """T0: log half-extents, rotation quaternion, translation."""
    motion: float = 1e-2
    """T1: rotation quaternion and translation of each movable part."""
    structure_final: float = 1.0
    """T0/T1 learning rates decay exponentially to this fraction over training (1 = constant)."""
    extent_beta: float = 1e-2
    exposure: float = 1e-3
    """The photos' colour transforms (train.exposure on)."""


@dataclass(frozen=True)
class TrainConfig:
    preset: str = "paper"
    steps: int = 10_000
    seed: int = 0
    device: str = "auto"
    """"auto" (CUDA if available, else CPU), "cpu" or "cuda"."""
    image_size: int | None = None
    """Longest image side used for training (images are area-downscaled); None = full size."""
    crop_margin: float | None = None
    """Crop every view to a square window around its object mask, this fraction of the mask
    box added on each side, before resizing (None = use the whole image)."""
    views_per_step: int = 1
    """Cameras rendered per state per step (a batch for the rasterizer)."""
    gaussians_per_part: int = 10_000
    sh_degree: int = 3
    init_opacity: float = 0.1
    init_colors: bool = True
    """Start each Gaussian's base color at the median color of the reference-state pixels its
    center projects to inside the object masks (3DGS takes SfM point colors; our Gaussians are
    random in their boxes). False: gray."""
    init_scale_factor: float = 0.6
    """Initial canonical std-dev of the Gaussians, in units of their mean spacing in the cube
    (2 / gaussians_per_part^(1/3)); 3DGS's k-NN rule gives about 0.6."""
    structure_points: int = 4096
    """Points sampled in the canonical cube of each box for the structure images."""
    structure_downscale: int = 1
    """Structure images (coverage/margin) are rendered this many times smaller than the
    training images (their cost grows with the pixel count, not with structure_points)."""
    structure_views: int | None = None
    """Views per state used for the structure images (None = views_per_step)."""
    reference_state: int | None = None
    """Capture state trained as the model's state 0 (T0 boxes there, T1 from it to the other).
    None = the state the initialization took the movable boxes from (usually 1, where the
    opened part is visible); results are always written for the capture's state 0."""
    keep_measured_motions: bool = True
    """Keep T1 fixed for the parts whose motion the initialization measured on depth points
    (structuregs.model.motion_init) instead of refining it by gradient. Refining them drifted in
    both presets: at ``quick``'s 80 px (~1.7 cm per pixel on a 1 m cabinet) it moved measured
    hinges by 1-3 cm and axes by up to 11 deg (PartNet 40147, 45780), and over ``paper``'s
    10,000 steps at 800 px it took the 40147 door from 0.9 to 7.8 deg of axis error and its
    hinge 107 mm away (held: 0.9 deg, 5.6 mm). The joints stage refines them afterwards against
    the capture's depth maps and silhouettes."""
    keep_stereo_motions: bool = False
    """Hold the motions the initialization measured on plane-sweep stereo points (a colour-only
    capture) for the whole fit, as measured depth ones are. Off (default): they are held until
    the motion-search step (the schedule's warm-up on the reference state runs for them too),
    not searched, then refined by the gradient like searched motions. Stereo points choose the
    right turn where the render search does not (PartNet 45780 at 160 px, quick: the second
    door measured at 47.8 deg, true 47, where the search takes the door flipped over, 138 deg;
    released, 49.9 deg about a hinge 1 mm from the true one), but they are coarser than the
    fit: builtin two_door's doors end 0.76 deg off held (mean axis), 0.39 deg released (0.43
    found by the search); refined from step 0, without the warm-up, 13.2 deg. With no search
    step (``motion_search_step = 0``) they stay held. On in ``paper``: over its 10,000 steps at
    800 px (T1's learning rate stays at 1e-2) the released motions drifted on an H100, the
    built-in two door's doors from 1.03 and 1.05 deg (hinges 7 and 4 mm off, as measured) to
    6.4 and 8.2 deg (109 and 144 mm), PartNet 40147's door from 0.27 deg (14 mm) to 4.3 deg
    (73 mm)."""
    slide_max_deg: float | None = 5.0
    """A slide stays a slide: a movable part whose T1 the gradient takes over (at the
    motion-search step: searched, released or replaced motions; at step 0: given motions not
    held) with a rotation below this angle, and moving, becomes a pure translation, and from
    then on the gradient refines only its travel along a fixed axis (``slide_snap_deg``;
    train_info.json ``slides``). The default is the joints' prismatic threshold
    (``joints.threshold_deg``). None = off: the gradient refines all of T1. Free, the search's
    own refinement and then the gradient turned PartNet 20453's searched slide by 2.2 deg and
    tilted its axis 3 deg (held: 0.46 deg; colour-only, quick); docs/training.md."""
    slide_snap_deg: float = 10.0
    """The axis of such a slide: the part's box axis nearest to the box centre's displacement
    when within this angle of it (the search's slides run along the box axes), else that
    displacement's own direction. 0 = always the displacement's."""
    num_parts: int | None = None
    """Total number of parts including the base (None: from the clusters the init finds)."""
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Background color composited behind the masked ground truth and the render."""
    checkpoint_every: int = 1000
    log_every: int = 10
    """Losses are written to losses.csv every this many steps."""
    backend: str = "auto"
    """Rasterizer backend passed to structuregs.render.rasterization."""
    fuse: str = "auto"
    """Compile the fixed-size parts of the step (image loss, structure losses) into fused
    kernels with torch.compile: "auto" (on CUDA), "on" or "off" (structuregs.train.fused)."""
    exposure: str = "off"
    """A colour transform per photo, learned with the fit and applied to the render before
    the image loss (phone photos change exposure and white balance from one to the next):
    "off", "gain" (gain and bias per channel) or "affine" (3x3 matrix and bias); see
    structuregs.train.exposure."""
    exposure_anchor: bool = True
    """Hold the reference state's first photo at the identity transform."""
    weights: LossWeights = field(default_factory=LossWeights)
    schedule: Schedule = field(default_factory=Schedule)
    lr: LearningRates = field(default_factory=LearningRates)
    densify: DensifyStrategy = field(default_factory=DensifyStrategy)

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> TrainConfig:
        kinds = {
            "weights": LossWeights,
            "schedule": Schedule,
            "lr": LearningRates,
            "densify": DensifyStrategy,
        }
        known = {f.name for f in fields(TrainConfig)}
        unknown = set(d) - known
        if unknown:
            raise StructureGSError(
                f"unknown training config keys {sorted(unknown)}; valid: {sorted(known)}"
            )
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k in kinds:
                kw[k] = kinds[k](**v)
            elif k == "background":
                kw[k] = tuple(float(x) for x in v)
            else:
                kw[k] = v
        return TrainConfig(**kw)


# The paper sets no Gaussian budget; uncapped, a fit of PartNet 40147 at 800 px grew to 1.2M
# Gaussians by step 8,600 and kept growing. Capped at 150k, 300k and 500k on an H100 (BENCHMARKS.md,
# "GPU: the Gaussian budget"), the held-out PSNR was 27.44, 27.81 and 27.91 dB, the joints the
# same to 0.1 deg, and CD-w no better with more (6.9 at 150k, 8.3 at 500k); 300k keeps the PSNR
# within 0.1 dB of 500k at a fifth more steps per second.
PAPER = TrainConfig(
    preset="paper",
    steps=10_000,
    keep_stereo_motions=True,
    densify=DensifyStrategy(
        refine_start_iter=500,
        refine_stop_iter=15_000,
        refine_every=100,
        reset_every=3000,
        max_gaussians=300_000,
    ),
)

QUICK = TrainConfig(
    preset="quick",
    steps=1000,
    image_size=80,
    crop_margin=0.1,
    views_per_step=2,
    gaussians_per_part=1000,
    init_scale_factor=0.3,
    sh_degree=0,
    structure_points=1024,
    structure_downscale=2,
    structure_views=2,
    checkpoint_every=200,
    schedule=Schedule(
        image_start=100,
        contact_stop=450,
        extent_stop=450,
        sh_degree_interval=1000,
        motion_search_step=250,
    ),
    lr=LearningRates(structure_final=0.1),
    densify=DensifyStrategy(
        refine_start_iter=300,
        refine_stop_iter=850,
        refine_every=100,
        reset_every=600,
        max_gaussians=6000,
    ),
)

# Between the two, for a CPU user who can wait about an hour: twice the training size (160 px),
# three times the steps and Gaussians, SH degree 1; measured motions still kept (the depth
# refinement of the joints sharpens them at full resolution).
FINE = replace(
    QUICK,
    preset="fine",
    steps=3000,
    image_size=160,
    gaussians_per_part=3000,
    sh_degree=1,
    structure_points=2048,
    checkpoint_every=500,
    schedule=Schedule(
        image_start=300,
        contact_stop=1350,
        extent_stop=1350,
        sh_degree_interval=1000,
        motion_search_step=750,
    ),
    densify=DensifyStrategy(
        refine_start_iter=900,
        refine_stop_iter=2550,
        refine_every=100,
        reset_every=1800,
        max_gaussians=20000,
    ),
)

PRESETS: dict[str, TrainConfig] = {"paper": PAPER, "fine": FINE, "quick": QUICK}


def preset(name: str) -> TrainConfig:
    if name not in PRESETS:
        raise StructureGSError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]


def with_steps(cfg: TrainConfig, steps: int) -> TrainConfig:
    """Change the number of steps, scaling the schedule and densification steps with it."""
    if steps < 1:
        raise StructureGSError(f"--steps must be >= 1, got {steps}")
    f = steps / cfg.steps
    sc = lambda x: int(round(x * f))  # noqa: E731
    s, d = cfg.schedule, cfg.densify
    schedule = replace(
        s,
        image_start=sc(s.image_start),
        contact_stop=sc(s.contact_stop),
        extent_stop=sc(s.extent_stop),
        structure_stop=sc(s.structure_stop),
        sh_degree_interval=max(1, sc(s.sh_degree_interval)),
        motion_search_step=sc(s.motion_search_step),
    )
    densify = replace(
        d,
        refine_start_iter=sc(d.refine_start_iter),
        refine_stop_iter=sc(d.refine_stop_iter),
        refine_every=max(1, sc(d.refine_every)),
        reset_every=sc(d.reset_every) if d.reset_every > 0 else 0,
    )
    return replace(
        cfg,
        steps=steps,
        schedule=schedule,
        densify=densify,
        checkpoint_every=max(1, min(cfg.checkpoint_every, steps)),
    )


__all__ = [
    "LossWeights",
    "Schedule",
    "LearningRates",
    "TrainConfig",
    "DensifyStrategy",
    "PAPER",
    "QUICK",
    "PRESETS",
    "preset",
    "with_steps",
]
