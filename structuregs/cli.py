"""The ``structuregs`` command line. Each stage owns its subcommand in its package's ``cli``
module; this file only registers them and turns project errors into clean exits.

Subcommand modules import only typer at module level so that ``--help`` stays fast; heavy
libraries (torch, mujoco, open3d, coacd) are imported inside the commands.
"""

from __future__ import annotations

import sys

import typer

from structuregs.errors import StructureGSError

app = typer.Typer(
    name="structuregs",
    help="Photos of an articulated object in two states -> simulation-ready URDF/MJCF.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _register() -> None:
    from exporters import cli as exporters_cli
    from sim_checks import cli as checks_cli
    from structuregs.articulate import cli as articulate_cli
    from structuregs.capture import cli as capture_cli
    from structuregs.mesh import cli as mesh_cli
    from structuregs.pipeline import cli as pipeline_cli
    from structuregs.sfm import cli as sfm_cli
    from structuregs.train import cli as train_cli
    from structuregs.viewer import cli as viewer_cli

    app.command("render")(capture_cli.render)
    app.command("sfm")(sfm_cli.sfm_cmd)
    app.command("init")(train_cli.init_cmd)
    app.command("fit")(train_cli.fit)
    app.command("articulate")(articulate_cli.articulate_cmd)
    app.command("mesh")(mesh_cli.mesh_cmd)
    app.command("convert")(exporters_cli.convert)
    app.command("check")(checks_cli.check)
    app.command("splats")(viewer_cli.splats_cmd)
    for name, fn in pipeline_cli.COMMANDS.items():
        app.command(name)(fn)
    app.add_typer(__import__("structuregs.batch.cli", fromlist=["app"]).app, name="batch")
    app.add_typer(pipeline_cli.config_app, name="config")


_register()


def main() -> None:
    try:
        from structuregs.threads import set_torch_threads_on_import

        set_torch_threads_on_import()  # one thread unless STRUCTUREGS_THREADS says otherwise
        app()
    except StructureGSError as e:
        typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
        sys.exit(2)
    except OSError as e:  # a full disk, no permission: one line, not a traceback
        from structuregs.safety import os_error_line

        line = os_error_line(e)
        if line is None:
            raise
        typer.secho(f"error: {line}", fg=typer.colors.RED, err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
