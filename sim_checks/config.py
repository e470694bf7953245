"""Configuration of a check run: one frozen dataclass, tolerances as named fields with reasons."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from structuregs.errors import StructureGSError

GROUPS = ("static", "mujoco", "pybullet", "yourdfpy", "expect", "consistency")


class CheckOptionError(StructureGSError):
    """A bad option value (not a bad asset): the CLI exits 2 with a one-line message."""


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances. Lengths in meters, angles in radians unless the name says deg."""

    penetration: float = 1e-3
    """Deepest allowed overlap between two collision geoms of bodies that can move relative to
    each other (m). Shallower contact is a resting contact (a closed door on its frame): reported,
    not failed."""
    reach_abs: float = 2e-3
    """A pushed joint must end within max(reach_abs, reach_frac * range) of its limit."""
    reach_frac: float = 0.02
    overshoot_abs: float = 5e-3
    """A pushed joint may pass its limit by at most max(overshoot_abs, overshoot_frac * range):
    MuJoCo limits are soft constraints, so an impact dents them a little."""
    overshoot_frac: float = 0.03
    velocity: float = 100.0
    """Largest joint speed (rad/s or m/s) seen under random actuation that counts as stable."""
    energy_growth: float = 0.02
    """Passive phase: total energy may grow by at most this fraction of the motion's energy scale,
    plus what settling out of an allowed penetration can release (moving mass x g x penetration)."""
    base_motion: float = 1e-4
    """How far (m) the root body may drift during the stability run."""
    fk: float = 1e-6
    """Forward kinematics agreement across MuJoCo, PyBullet and yourdfpy (m and rad)."""
    match_rel: float = 1e-5
    """Relative tolerance when comparing compiled/loaded values (masses, inertias) to the file;
    MuJoCo stores float64 but PyBullet rounds some values through float32."""
    axis_unit: float = 1e-6
    """|norm(axis) - 1| allowed before an axis counts as not unit length."""
    pybullet_limit: float = 0.02
    """How far past a limit a PyBullet joint may go with motors off (its limits are soft too)."""
    pybullet_reach: float = 0.02
    """Position control must end within max(pybullet_reach * range, reach_abs) of the target."""
    rest_drift: float = 1e-3
    """How far (m) a passive slide joint left at rest may move in 2 s under gravity."""
    rest_drift_angle: float = 0.008726646259971648
    """How far (rad, 0.5 deg) a passive hinge joint left at rest may turn in 2 s under gravity."""

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def updated(self, overrides: dict[str, float]) -> Tolerances:
        import math

        bad = sorted(set(overrides) - set(self.names()))
        if bad:
            raise CheckOptionError(
                f"unknown tolerance(s) {bad}; valid names: {', '.join(self.names())}"
            )
        for k, v in overrides.items():
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise CheckOptionError(f"--tolerance {k}={v}: must be a finite number >= 0")
        return replace(self, **{k: float(v) for k, v in overrides.items()})


@dataclass(frozen=True)
class CheckConfig:
    """What to run and how.

    skip: groups (static, mujoco, pybullet, yourdfpy, expect, consistency) or full rule names.
    duration: seconds of seeded random actuation in the MuJoCo stability run.
    seed: seeds the actuation noise and the random joint values of the FK comparison.
    expect: an expected-limits spec (path to JSON/YAML, or an already loaded dict); None uses
        ``expected_limits.json`` beside the model when present.
    fk_samples: random joint configurations compared across the three libraries.
    pybullet_timeout: seconds before the PyBullet subprocess is killed and reported as hung.
    strict: opinions that hold for our own exports but not for every community model (every
        joint limited, names present, explicit inertia, self-contained mesh paths) fail
        instead of warning. ``structuregs export``/``run`` check their output strictly.
    package_paths: ``(NAME, DIR)`` pairs that resolve ``package://NAME/...`` mesh URIs (ahead
        of ROS_PACKAGE_PATH and of a folder named NAME above the model).
    """

    skip: tuple[str, ...] = ()
    duration: float = 3.0
    seed: int = 0
    expect: str | dict | None = None
    fk_samples: int = 8
    pybullet_timeout: float = 120.0
    tolerances: Tolerances = field(default_factory=Tolerances)
    strict: bool = False
    package_paths: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        import math

        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration)):
            raise CheckOptionError(
                f"--check-duration {self.duration}: give a finite number of seconds"
            )
        if self.duration <= 0:
            raise CheckOptionError(
                f"--check-duration {self.duration:g}: the stability run needs a positive number of seconds"
            )
        if not (math.isfinite(self.pybullet_timeout) and self.pybullet_timeout > 0):
            raise CheckOptionError(f"pybullet_timeout {self.pybullet_timeout}: must be > 0 s")
        if self.fk_samples < 1:
            raise CheckOptionError(f"fk_samples {self.fk_samples}: must be >= 1")

    @property
    def opinion(self) -> str:
        """Status of a finding that is a house rule rather than a defect: warn, fail if strict."""
        return "fail" if self.strict else "warn"

    def skipped(self, name: str) -> bool:
        group = name.split(".", 1)[0]
        return group in self.skip or name in self.skip

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if isinstance(self.expect, Path):
            d["expect"] = str(self.expect)
        d["skip"] = list(self.skip)
        d["package_paths"] = [list(p) for p in self.package_paths]
        return d


def parse_package_paths(items: list[str] | None) -> tuple[tuple[str, str], ...]:
    """``["my_robot=/src/my_robot"]`` -> ((name, dir), ...); raises CheckOptionError."""
    out = []
    for item in items or []:
        name, sep, folder = item.partition("=")
        if not sep or not name.strip() or not folder.strip():
            raise CheckOptionError(f"--package-path expects NAME=DIR, got {item!r}")
        if not Path(folder).expanduser().is_dir():
            raise CheckOptionError(f"--package-path {name}: {folder!r} is not a folder")
        out.append((name.strip(), str(Path(folder).expanduser().resolve())))
    return tuple(out)


def parse_skips(items: list[str] | None) -> tuple[str, ...]:
    """``--skip`` values, each one name or a comma-separated list -> the names, in order."""
    return tuple(s.strip() for item in items or [] for s in item.split(",") if s.strip())


def parse_tolerances(items: list[str] | None) -> dict[str, float]:
    """``["penetration=0.002", "fk=1e-5"]`` -> dict; raises CheckOptionError listing valid names."""
    out: dict[str, float] = {}
    for item in items or []:
        for part in item.split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part:
                raise CheckOptionError(
                    f"--tolerance expects NAME=VALUE, got {part!r}; names: {', '.join(Tolerances.names())}"
                )
            k, v = part.split("=", 1)
            try:
                out[k.strip()] = float(v)
            except ValueError:
                raise CheckOptionError(f"--tolerance {k}: {v!r} is not a number") from None
    return out
