"""`structuregs batch run` and `structuregs batch check`: many captures or assets at once."""

from __future__ import annotations

from pathlib import Path

import typer

from sim_checks.cli import OLD_DURATION_OPTION, renamed_duration

app = typer.Typer(
    name="batch",
    help="Many captures (run) or URDF/MJCF assets (check) at once, on a local process pool or Ray.",
    no_args_is_help=True,
)

_ENGINE = typer.Option("local", "--engine", help="local (a process pool on this machine) or ray")
_ADDRESS = typer.Option(
    None,
    "--address",
    help="Ray cluster address (auto, HOST:6379 or ray://HOST:10001); default: "
    "start a Ray instance on this machine",
)
_JOBS = typer.Option(
    None,
    "--jobs",
    "-j",
    help="tasks at once (default: the cores / --cpus-per-task; one per GPU for CUDA fits)",
)
_CPUS = typer.Option(
    None,
    "--cpus-per-task",
    help="cores each task may use; its per-part stages (TSDF, CoACD) stay within them (default 1)",
)
_QUIET = typer.Option(False, "--quiet", "-q", help="no progress bar")
_SHARED = typer.Option(
    True,
    "--shared-disk/--no-shared-disk",
    help="Ray workers write into --out themselves (a disk all nodes mount at "
    "the same path); --no-shared-disk sends each output back to this "
    "machine instead",
)


def _echo_outcome(outcome) -> None:
    t = outcome.totals
    typer.echo(
        f"{t['tasks']} tasks: {len(outcome.ran)} ran, {len(outcome.reused)} already "
        f"complete; {t['pass']} passed, {t['fail']} failed, {t['not_loaded']} not "
        f"loadable, {t['error']} task errors ({outcome.seconds:.1f} s)"
    )
    for r in outcome.rows:
        if r["status"] == "error":
            typer.secho(f"  {r['id']}: {r['error']}", fg=typer.colors.RED, err=True)
    typer.echo(f"results: {outcome.results_json}, {outcome.results_csv}")
    typer.echo(f"summary: {outcome.summary_html}")


def _run(kind: str, source: Path, out: Path, **kw):
    from structuregs.batch.runner import run_batch

    try:
        return run_batch(kind, source, out, **kw)
    except KeyboardInterrupt:
        typer.secho(
            f"interrupted: the finished tasks are in {out}; run the same command again "
            "to do the rest",
            fg=typer.colors.YELLOW,
            err=True,
        )
        raise typer.Exit(130) from None


@app.command("check")
def check(
    source: Path = typer.Argument(  # noqa: B008
        ...,
        help="folder searched for URDF/MJCF assets, or a manifest file (YAML/JSON) listing them",
    ),
    out: Path = typer.Option(
        Path("out/batch-check"),
        "--out",
        "-o",  # noqa: B008
        help="output folder: one subfolder per asset, results.json/.csv, index.html",
    ),
    engine: str = _ENGINE,
    address: str | None = _ADDRESS,
    jobs: int | None = _JOBS,
    shared_disk: bool = _SHARED,
    skip: list[str] | None = typer.Option(  # noqa: B008
        None, "--skip", help="group or rule to leave out (repeatable), as in check"
    ),
    duration: float | None = typer.Option(
        None,
        "--check-duration",
        help="seconds of the MuJoCo stability run (default: the check's 3.0)",
    ),
    old_duration: float | None = OLD_DURATION_OPTION,
    seed: int | None = typer.Option(None, "--seed", help="seed of the checks' random draws"),
    tolerance: list[str] | None = typer.Option(  # noqa: B008
        None, "--tolerance", help="NAME=VALUE, as in check (repeatable)"
    ),
    quiet: bool = _QUIET,
) -> None:
    """Check every URDF/MJCF asset under a folder (or listed in a manifest), each against its own
    expected-limits spec when it has one. Exit 0 all pass, 1 a check failed, 2 an asset could
    not be loaded or a task failed."""
    from sim_checks.config import parse_skips, parse_tolerances

    duration = renamed_duration(duration, old_duration)
    defaults: dict = {}
    if skip:
        defaults["skip"] = list(parse_skips(skip))
    if duration is not None:
        defaults["duration"] = duration
    if seed is not None:
        defaults["seed"] = seed
    if tolerance:
        defaults["tolerances"] = parse_tolerances(tolerance)
    outcome = _run(
        "check",
        source,
        out,
        engine=engine,
        jobs=jobs,
        address=address,
        options=defaults,
        shared_disk=shared_disk,
        progress=not quiet,
    )
    _echo_outcome(outcome)
    raise typer.Exit(outcome.exit_code)


@app.command("run")
def run(
    source: Path = typer.Argument(  # noqa: B008
        ...,
        help="folder searched for capture folders, or a manifest file (YAML/JSON) listing "
        "captures and their options",
    ),
    out: Path = typer.Option(  # noqa: B008
        ...,
        "--out",
        "-o",
        help="output folder: one `structuregs run` folder per capture, "
        "results.json/.csv, index.html",
    ),
    engine: str = _ENGINE,
    address: str | None = _ADDRESS,
    jobs: int | None = _JOBS,
    cpus_per_task: int | None = _CPUS,
    shared_disk: bool = _SHARED,
    preset: str | None = typer.Option(
        None, help="training preset for every capture: quick (CPU) or paper (GPU); default quick"
    ),
    steps: int | None = typer.Option(None, help="override the preset's training steps"),
    num_parts: int | None = typer.Option(None, help="total parts including the base"),
    seed: int | None = typer.Option(None, help="random seed"),
    device: str | None = typer.Option(None, help="auto, cpu or cuda (cuda: one GPU per fit)"),
    check_duration: float | None = typer.Option(None, help="seconds of the MuJoCo stability check"),
    quiet: bool = _QUIET,
) -> None:
    """Reconstruct every capture under a folder (or listed in a manifest, with per-object options
    such as num_parts) into a checked asset. Exit 0 all pass, 1 a sim check failed, 2 a task
    failed."""
    given = {
        "preset": preset,
        "steps": steps,
        "num_parts": num_parts,
        "seed": seed,
        "device": device,
        "check_duration": check_duration,
    }
    outcome = _run(
        "run",
        source,
        out,
        engine=engine,
        jobs=jobs,
        address=address,
        options={k: v for k, v in given.items() if v is not None},
        cpus_per_task=cpus_per_task,
        shared_disk=shared_disk,
        progress=not quiet,
    )
    _echo_outcome(outcome)
    raise typer.Exit(outcome.exit_code)
