"""`structuregs splats`: the fit's Gaussians as standard 3DGS .ply files, read back with
plyfile (the reader the common splat tools use) and checked against the model: positions are
the world means at each state, the covariances rebuilt from scale and rotation are the model's,
opacity and SH coefficients are the model's."""

from __future__ import annotations

import numpy as np
from plyfile import PlyData
from typer.testing import CliRunner

from helpers.viewer_run import lid_motion, make_viewer_run
from structuregs.cli import app
from structuregs.model.io import load_fit

GS_PROPS = (
    ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    + [f"f_rest_{i}" for i in range(9)]
    + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
)


def _read(path):
    """(means, covariances, opacities, SH [N, K, 3]) of a 3DGS PLY, decoded as 3DGS viewers do:
    exp of the log scales, normalized wxyz quaternions, sigmoid of the opacity logits."""
    v = PlyData.read(str(path))["vertex"]
    col = lambda k: np.asarray(v[k], np.float64)  # noqa: E731
    means = np.stack([col("x"), col("y"), col("z")], -1)
    s = np.exp(np.stack([col(f"scale_{i}") for i in range(3)], -1))
    q = np.stack([col(f"rot_{i}") for i in range(4)], -1)
    w, x, y, z = (q / np.linalg.norm(q, axis=-1, keepdims=True)).T
    R = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
    L = R * s[:, None, :]
    n_rest = sum(p.name.startswith("f_rest_") for p in v.properties) // 3
    sh = np.zeros((len(means), 1 + n_rest, 3))
    sh[:, 0] = np.stack([col(f"f_dc_{c}") for c in range(3)], -1)
    if n_rest:  # channel-major, as graphdeco's reference code writes them
        rest = np.stack([col(f"f_rest_{j}") for j in range(3 * n_rest)], -1)
        sh[:, 1:] = rest.reshape(-1, 3, n_rest).transpose(0, 2, 1)
    return means, L @ L.transpose(0, 2, 1), 1 / (1 + np.exp(-col("opacity"))), sh, v


def test_splats_per_part_and_object_at_both_states(tmp_path):
    run = make_viewer_run(tmp_path / "run", gaussians_per_part=300)
    out = tmp_path / "splats"
    res = CliRunner().invoke(app, ["splats", str(run), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.glob("*.ply")) == [
        "base_state0.ply", "base_state1.ply", "lid_state0.ply", "lid_state1.ply",
        "object_state0.ply", "object_state1.ply",
    ]  # fmt: skip
    fit = load_fit(run / "fit")
    lid = next(p for p in fit.parts if p.name == "lid")
    base = next(p for p in fit.parts if p.name == "base")
    M = lid_motion()
    g = lid.gaussians
    assert g is not None and base.gaussians is not None
    for state, (means, covars) in enumerate(
        [(g.means, g.covars), (M.apply(g.means), M.R @ g.covars @ M.R.T)]
    ):
        m, c, o, sh, v = _read(out / f"lid_state{state}.ply")
        assert [p.name for p in v.properties] == GS_PROPS
        assert all(p.val_dtype == "f4" for p in v.properties)
        assert np.allclose(m, means, atol=1e-6)
        scale = np.abs(covars).max()
        assert np.allclose(c, covars, atol=1e-5 * scale)
        assert np.allclose(o, g.opacities, atol=1e-5)
        assert np.allclose(sh, g.sh, atol=1e-6)  # degree 1: f_rest_0..8
    # the lid opened by 1 rad: its state-1 Gaussians are no longer where state 0 had them
    m0, m1 = _read(out / "lid_state0.ply")[0], _read(out / "lid_state1.ply")[0]
    assert np.linalg.norm(m1 - m0, axis=1).max() > 0.3
    # the whole object: both parts, the base at rest, SH padded to the highest degree
    mo, co, _, sho, _ = _read(out / "object_state1.ply")
    nb = len(base.gaussians)
    assert len(mo) == nb + len(g)
    assert np.allclose(mo[:nb], base.gaussians.means, atol=1e-6)
    assert np.allclose(mo[nb:], M.apply(g.means), atol=1e-6)
    assert np.allclose(sho[:nb, 1:], 0) and sho.shape[1] == 4

    # an output folder the tool did not write is never replaced
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    res = CliRunner().invoke(app, ["splats", str(run), "--out", str(tmp_path / "mine")])
    assert res.exit_code != 0 and "not written by structuregs" in str(res.exception)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


def test_splats_of_a_folder_without_a_fit(tmp_path):
    res = CliRunner().invoke(app, ["splats", str(tmp_path), "--out", str(tmp_path / "o")])
    assert res.exit_code != 0 and "parts.json" in str(res.exception)
    assert not (tmp_path / "o").exists()
