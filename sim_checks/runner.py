"""``run_checks``: resolve the asset, run every group on every model file, collect one report."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from sim_checks.config import CheckConfig
from sim_checks.report import FAIL, SKIP, CheckReport, CheckResult
from sim_checks.rules import _current_model, _progress, timed_rules
from structuregs.asset_folder import EXPORTED_MODEL_NAMES as MODEL_NAMES
from structuregs.asset_folder import find_model_files
from structuregs.errors import AssetError, StructureGSError
from structuregs.safety import regular_file

# rules whose failure means the simulators must not be handed the file (NaN/inf and numbers
# that do not parse crash or silently corrupt MuJoCo and PyBullet)
GATE_RULES = ("static.finite_numbers", "static.number_syntax")


def resolve_asset(path: Path | str) -> tuple[list[Path], Path | None]:
    """Model files to check and the expected_limits.json beside them (if any).

    A folder must hold model.urdf and/or model.xml (both are checked); failing that, a folder
    with exactly one .urdf (e.g. PartNet's mobility.urdf) is accepted.
    """
    p = Path(path)
    if not p.exists():
        raise AssetError(f"asset not found: {p}")
    if not p.is_dir():
        regular_file(p, "model file", AssetError)  # a named pipe would block the readers
        spec = p.parent / "expected_limits.json"
        return [p], spec if spec.is_file() else None
    models = find_model_files(p, MODEL_NAMES)
    spec = p / "expected_limits.json"
    return models, spec if spec.is_file() else None


def run_checks(
    path: Path | str,
    cfg: CheckConfig | None = None,
    progress: Callable[[str, str], None] | None = None,
) -> CheckReport:
    """Check an asset folder or a single URDF/MJCF. Never raises for a bad asset: a file that
    cannot be read sets ``report.load_error`` (exit 2); every rule that fails is a result.

    progress: called as ``progress(model_file_name, rule_name)`` when each rule starts.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = cfg or CheckConfig()
    _progress[0] = progress
    try:
        return _run_checks(path, cfg)
    finally:
        _progress[0] = None


def _run_checks(path: Path | str, cfg: CheckConfig) -> CheckReport:
    t0 = time.perf_counter()
    report = CheckReport(asset=str(path), config=cfg.to_dict())
    try:
        models, auto_spec = resolve_asset(path)
        spec = _spec(cfg, auto_spec)
    except StructureGSError as e:
        report.load_error = str(e)
        report.seconds = time.perf_counter() - t0
        return report
    report.models = [str(m) for m in models]
    shared: dict = {}
    for model in models:
        _current_model[0] = model.name
        try:
            results = check_model(model, cfg, spec, shared)
        except StructureGSError as e:
            report.load_error = str(e)
            results = [CheckResult("static.xml_parses", FAIL, str(e), subject=model.name)]
        for r in results:
            r.model = model.name
        report.results += results
    scene = Path(path) / "scene.xml"
    if Path(path).is_dir() and scene.is_file() and not cfg.skipped("mujoco.scene_floor"):
        from sim_checks.mujoco_scene import check_scene_floor

        res = timed_rules([("mujoco.scene_floor", lambda: check_scene_floor(scene, cfg))], cfg)
        for r in res:
            r.model = scene.name
        report.results += res
    both = shared.get("models", {})
    if "urdf" in both and "mjcf" in both and not cfg.skipped("consistency.urdf_mjcf"):
        from sim_checks.consistency import check_consistency

        (u_info, m_u), (_, m_x) = both["urdf"], both["mjcf"]
        res = timed_rules(
            [("consistency.urdf_mjcf", lambda: check_consistency(u_info, m_u, m_x, cfg))], cfg
        )
        for r in res:
            r.model = f"{Path(u_info.path).name}+{Path(both['mjcf'][0].path).name}"
        report.results += res
    report.seconds = time.perf_counter() - t0
    return report


def _spec(cfg: CheckConfig, auto: Path | None):
    from sim_checks.expect import load_spec, validate_spec

    if isinstance(cfg.expect, dict):
        return validate_spec(cfg.expect)
    if cfg.expect:
        return load_spec(cfg.expect)
    return load_spec(auto) if auto else None


def check_model(
    path: Path, cfg: CheckConfig, spec: dict | None, shared: dict | None = None
) -> list[CheckResult]:
    """Every group on one model file. Raises AssetError only when the file cannot be read."""
    from sim_checks.model_info import read_model
    from sim_checks.static import run_static

    shared = {} if shared is None else shared
    info = read_model(path, cfg.package_paths)  # AssetError -> exit 2
    notes = f" ({'; '.join(info.xml_notes)}, as MuJoCo and PyBullet do)" if info.xml_notes else ""
    results = [
        CheckResult(
            "static.xml_parses",
            "pass",
            f"{path.name} parses as {info.format.upper()}{notes}",
            details={"repairs": info.xml_notes},
        )
    ]
    results += run_static(info, cfg)
    gate = [r for r in results if r.name in GATE_RULES and r.status == FAIL]
    if gate:
        # never hand NaN/inf or unparsed numbers to a simulator: MuJoCo can crash on them
        why = f"not run: {gate[0].name} failed ({gate[0].message[:120]})"
        first_rule = {
            "mujoco": "mujoco.compile",
            "yourdfpy": "yourdfpy.validate",
            "pybullet": "pybullet.load",
        }
        results += [
            CheckResult(rule, SKIP, why)
            for group, rule in first_rule.items()
            if group not in cfg.skip
        ]
        shared.setdefault("models", {})[info.format] = (info, None)
        return results + _expect_results(info, spec, cfg)

    m = None
    if "mujoco" not in cfg.skip:
        from sim_checks.mujoco_checks import run_mujoco

        mj_res, m = run_mujoco(info, cfg)
        results += mj_res
    shared.setdefault("models", {})[info.format] = (info, m)

    from sim_checks.urdf_checks import fk_samples, run_yourdfpy

    samples = fk_samples(info, cfg.fk_samples, cfg.seed) if info.format == "urdf" else []
    urdf = None
    if "yourdfpy" not in cfg.skip:
        yr, urdf = run_yourdfpy(info, cfg)
        results += yr
    pb_data: dict = {}
    if "pybullet" not in cfg.skip:
        from sim_checks.pybullet_checks import run_pybullet

        pr, pb_data = run_pybullet(info, cfg, samples)
        results += pr

    if info.format == "urdf" and not cfg.skipped("yourdfpy.fk_agreement"):
        results += timed_rules(
            [("yourdfpy.fk_agreement", lambda: _fk(info, m, urdf, pb_data, samples, cfg))], cfg
        )

    return results + _expect_results(info, spec, cfg)


def _expect_results(info, spec: dict | None, cfg: CheckConfig) -> list[CheckResult]:
    if cfg.skipped("expect.limits"):
        return []
    if spec is not None:
        from sim_checks.expect import check_expect

        return timed_rules([("expect.limits", lambda: check_expect(info, spec))], cfg)
    return [
        CheckResult(
            "expect.limits", SKIP, "no --expect spec and no expected_limits.json beside the model"
        )
    ]


def _fk(info, m, urdf, pb_data, samples, cfg) -> list[CheckResult]:
    from sim_checks.pybullet_checks import fk_from_worker
    from sim_checks.urdf_checks import compare_frames, yourdfpy_frames

    links = [lk.name for lk in info.links]
    named: dict = {}
    if m is not None:
        from sim_checks.mujoco_model import fk_frames

        roots = info.roots()
        named["mujoco"] = fk_frames(m, samples, links, root=roots[0] if roots else None)
    else:
        named["mujoco"] = None
    if urdf is not None:
        try:
            named["yourdfpy"] = yourdfpy_frames(urdf, samples, links)
        except Exception:  # noqa: BLE001
            named["yourdfpy"] = None
    else:
        named["yourdfpy"] = None
    if "pybullet" not in cfg.skip:
        named["pybullet"] = fk_from_worker(pb_data)
    return compare_frames(named, samples, cfg.tolerances.fk)
