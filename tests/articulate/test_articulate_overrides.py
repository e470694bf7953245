"""Overrides that name no part or joint, or hold a value that is not a number, are errors (they
used to be ignored or end in a traceback)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from structuregs.articulate import axis_angle_matrix, estimate_joints
from structuregs.articulate.cli import articulate_cmd
from structuregs.articulate.joints import JointConfig, JointConfigError, JointEstimationError
from structuregs.errors import StructureGSError
from structuregs.model.io import save_fit
from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion


def _fit() -> FitResult:
    box = OrientedBox(np.zeros(3), np.eye(3), np.ones(3) * 0.1)
    R = axis_angle_matrix([0, 0, 1], math.radians(60))
    return FitResult(
        [
            FittedPart(0, "base", True, box, RigidMotion.identity()),
            FittedPart(1, "door", False, box, RigidMotion(R, np.zeros(3))),
        ]
    )


def test_unknown_override_name_is_an_error_listing_the_valid_names():
    with pytest.raises(
        JointEstimationError, match=r"\['dor'\].*valid names: \['door', 'joint_door'\]"
    ):
        estimate_joints(_fit(), JointConfig(overrides={"dor": {"upper": 1.0}}))
    with pytest.raises(JointEstimationError, match="base"):  # the base has no joint to override
        estimate_joints(_fit(), JointConfig(overrides={"base": {"upper": 1.0}}))
    (j,) = estimate_joints(_fit(), JointConfig(overrides={"joint_door": {"upper": 1.5}}))
    assert j.upper == 1.5


@pytest.mark.parametrize("value", ["1.2", None, True, float("nan"), [1.0]])
def test_non_numeric_override_value_is_an_error(value):
    with pytest.raises(JointConfigError, match="door.*upper must be a finite number"):
        JointConfig(overrides={"door": {"upper": value}})


def test_cli_reports_override_errors_and_writes_nothing(tmp_path):
    save_fit(tmp_path / "fit", _fit())
    app = typer.Typer()
    app.command()(articulate_cmd)
    for doc in ({"drawer": {"upper": 0.3}}, {"door": {"upper": "wide"}}, ["door"], {"door": 1.0}):
        (tmp_path / "ov.json").write_text(json.dumps(doc))
        r = CliRunner().invoke(
            app,
            [
                str(tmp_path / "fit"),
                "--out",
                str(tmp_path / "art"),
                "--overrides",
                str(tmp_path / "ov.json"),
            ],
        )
        assert isinstance(r.exception, StructureGSError), (doc, r.exception)
        assert not (tmp_path / "art").exists()
    # the stage folder may not be its input
    r = CliRunner().invoke(app, [str(tmp_path / "fit"), "--out", str(tmp_path / "fit")])
    assert isinstance(r.exception, StructureGSError) and "is the input" in str(r.exception)
    assert (tmp_path / "fit" / "parts.json").is_file()
