"""`structuregs check`: validate an asset folder, a URDF or an MJCF; exit 0 / 1 / 2 for CI.

Exit codes: 0 every check passed (warnings allowed), 1 a check failed, 2 the asset could not be
read or an option or output path is unusable (CI reads 1 as "the asset failed", so a bad
``--json`` path must never look like a failed asset).
"""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.settings.stage import CONFIG_OPTION, SET_OPTION, setting_option

# the name --check-duration had before `run` and `check` shared it; `batch check` takes it too
OLD_DURATION_OPTION = typer.Option(
    None, "--duration", hidden=True, help="deprecated name of --check-duration"
)


def renamed_duration(duration: float | None, old_duration: float | None, hint: str = ""):
    """``--check-duration``, or the value of the deprecated ``--duration`` (with a warning)."""
    if old_duration is None:
        return duration
    typer.secho(
        f"warning: --duration is deprecated; use --check-duration{hint}",
        fg=typer.colors.YELLOW,
        err=True,
    )
    return old_duration


def check(
    asset: str = typer.Argument(
        ..., help="asset folder (model.urdf and/or model.xml), or a .urdf / .xml file"
    ),
    expect: str | None = setting_option(
        "expected-limits spec (JSON or YAML); default: expected_limits.json beside the model",
        "--expect",
    ),
    junit: str | None = typer.Option(None, "--junit", help="write a JUnit XML report here"),
    json_out: str | None = typer.Option(None, "--json", help="write the full JSON report here"),
    tolerance: list[str] | None = typer.Option(  # noqa: B008
        None,
        "--tolerance",
        help="override a tolerance, NAME=VALUE (repeatable), e.g. penetration=0.002",
    ),
    skip: list[str] | None = typer.Option(  # noqa: B008
        None,
        "--skip",
        help="leave out a group (static, mujoco, pybullet, yourdfpy, expect, consistency) or a rule name; repeatable",
    ),
    duration: float | None = setting_option(
        "seconds of seeded random actuation in the stability run "
        "(> 0, default 3); the same option as `run --check-duration` (setting check.duration)",
        "--check-duration",
    ),
    old_duration: float | None = OLD_DURATION_OPTION,
    seed: int | None = setting_option(
        "seed of the actuation noise and the random FK poses (default 0)", "--seed"
    ),
    strict: bool | None = setting_option(
        "house rules fail instead of warning: every joint limited, names present, "
        "explicit inertia, self-contained mesh paths (what our own exports guarantee; "
        "default off, on for a run's asset)",
        "--strict/--no-strict",
    ),
    package_path: list[str] | None = typer.Option(  # noqa: B008
        None,
        "--package-path",
        help="resolve package://NAME/... mesh URIs: NAME=DIR (repeatable; ROS_PACKAGE_PATH is "
        "read too)",
    ),
    quiet: bool = typer.Option(
        False, "--quiet", "-q", help="print only failures, warnings and the summary"
    ),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
) -> None:
    """Validate an articulated asset in MuJoCo, PyBullet and yourdfpy (exit 0 pass, 1 fail, 2 not loadable).

    Settings (the check section and the seed): the asset folder's run folder's config.toml
    when it is a run's asset (what the run checked with), else the defaults; then --config
    files; then the flags and --set (later wins). The settings used go into the --json report
    (its "config")."""
    import shutil
    import sys

    from sim_checks.config import (
        GROUPS,
        CheckConfig,
        CheckOptionError,
        Tolerances,
        parse_package_paths,
        parse_skips,
        parse_tolerances,
    )
    from sim_checks.report import CheckReport, render_table, write_json_report, write_junit
    from sim_checks.runner import run_checks
    from structuregs.errors import StructureGSError
    from structuregs.safety import check_report_path
    from structuregs.settings.stage import section_flags, stage_config

    def bad_option(msg: str) -> None:
        typer.echo(f"error: {msg}", err=True)
        raise typer.Exit(2)

    duration = renamed_duration(duration, old_duration, " (the name `run` uses too)")
    try:
        tol = parse_tolerances(tolerance)
        Tolerances().updated(tol)  # names and values checked, with the flag's own message
        if duration is not None:
            CheckConfig(duration=duration)  # the same: "--check-duration ..."
        flags = {"check_duration": duration, "seed": seed} | section_flags(
            "check", skip=parse_skips(skip) or None, expect=expect, strict=strict,
            package_paths=parse_package_paths(package_path) or None,
        ) | section_flags("check.tolerances", **tol)  # fmt: skip
        defaults = {"check.duration": 3.0, "check.strict": False}
        settings = stage_config([asset], None, config, sets, flags=flags, defaults=defaults)
        cfg = settings.config.check
        Tolerances().updated(vars(cfg.tolerances))  # --set and --config values too
        bad = [s for s in cfg.skip if "." not in s and s not in GROUPS]
        if bad:
            raise CheckOptionError(
                f"--skip {bad}: unknown group; valid groups: {', '.join(GROUPS)} (or a rule name)"
            )
        for opt, out in (("--json", json_out), ("--junit", junit)):
            check_report_path(out, [asset, *config, expect], opt, CheckOptionError)
            if out:
                why = _unwritable(out)
                if why:
                    raise CheckOptionError(f"{opt} {out}: {why}")
    except StructureGSError as e:  # a bad option or setting (ConfigError), not a bad asset
        bad_option(str(e))
    if settings.source is not None and not quiet:  # a run's asset: say whose settings these are
        typer.echo(settings.describe())

    progress = None
    if not quiet and sys.stderr.isatty():

        def progress(model: str, rule: str) -> None:
            typer.echo(f"\r\033[K  {model}: {rule} ...", err=True, nl=False)

    elif not quiet:  # a log, not a terminal: a line now and then on a long check
        from structuregs.safety import ThrottledLines

        say = ThrottledLines()

        def progress(model: str, rule: str) -> None:
            say(f"  {model}: {rule} ...")

    try:
        report = run_checks(asset, cfg, progress=progress)
    except StructureGSError as e:
        report = CheckReport(asset=asset, load_error=str(e))
    if progress is not None and sys.stderr.isatty():
        typer.echo("\r\033[K", err=True, nl=False)
    for opt, out, writer in (
        ("--junit", junit, write_junit),
        ("--json", json_out, write_json_report),
    ):
        if out:
            try:
                writer(report, out)
            except OSError as e:
                bad_option(f"{opt} {out}: cannot write the report ({e.strerror or e})")

    width = shutil.get_terminal_size((160, 24)).columns if sys.stdout.isatty() else None
    typer.echo(render_table(report, width=width, show_pass=not quiet))
    raise typer.Exit(report.exit_code)


def _unwritable(path: str) -> str | None:
    """Why a report cannot be written at `path` (checked before minutes of checking), or None."""
    import os
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        return "is a folder; give a file name"
    parent = next((a for a in [p.parent, *p.parent.parents] if a.exists()), None)
    if parent is None or not parent.is_dir():
        return f"{parent} is not a folder"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"folder {parent} is not writable"
    if p.exists() and not os.access(p, os.W_OK):
        return "the file is not writable"
    return None
