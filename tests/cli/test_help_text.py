"""Every command's --help shows its help text as written: the help renderer (rich markup) must
not turn ``:name:`` into an emoji (``DICT:ID:SIZE`` showed an ID emoji), eat ``[words]`` as a
style tag or drop characters. (``:id:``, ``:x:`` and many more short words are emoji codes.)"""

from __future__ import annotations

import re

import pytest
import typer
from typer.testing import CliRunner

from structuregs.cli import app

_BOX = re.compile(r"[\u2500-\u257f]")  # the panels' box-drawing characters


def _commands(cmd, path: tuple[str, ...] = ()):
    yield path, cmd
    if hasattr(cmd, "commands"):  # a group (typer vendors its own click)
        for name, sub in sorted(cmd.commands.items()):
            yield from _commands(sub, (*path, name))


def _flat(text: str) -> str:
    return " ".join(_BOX.sub(" ", text).split())


def _written(cmd) -> list[str]:
    """The help strings of ``cmd`` as the source gives them (each paragraph of its docstring,
    each option's help)."""
    import inspect

    out = []
    if cmd.help:
        out += [p for p in inspect.cleandoc(cmd.help).split("\n\n") if p.strip()]
    out += [p.help for p in cmd.params if getattr(p, "help", None) and not p.hidden]
    return [_flat(s) for s in out]


ALL = list(_commands(typer.main.get_command(app)))


@pytest.mark.parametrize("path", [p for p, _ in ALL], ids=lambda p: " ".join(p) or "structuregs")
def test_help_shows_the_text_as_written(path):
    cmd = dict(ALL)[path]
    res = CliRunner().invoke(
        app, [*path, "--help"], env={"COLUMNS": "2000", "TERMINAL_WIDTH": "2000"}
    )
    assert res.exit_code == 0, res.output
    shown = _flat(res.output)
    # no character the source does not have (an emoji, a symbol rich made up)
    source = "".join(_written(cmd))
    extra = {c for c in shown if ord(c) > 127 and c not in source} - {"…"}
    assert not extra, f"{' '.join(path)} --help shows {sorted(extra)} the help text does not have"
    lost = [text for text in _written(cmd) if text not in shown]
    assert not lost, f"{' '.join(path)} --help lost text of {lost}"
