"""A fit folder received from someone else must not run code on ``--resume``: checkpoints load
with ``torch.load(weights_only=True)`` (tensors and plain types) and a crafted pickle is refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from helpers.stage_inputs import tiny_train_config, two_step_fit_args
from helpers.synth import drawer_capture
from structuregs.errors import FitError
from structuregs.train.trainer import fit_capture, load_checkpoint


class WritesSentinel:
    """Unpickling this object calls ``Path.write_text`` (any callable could be put here)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.write_text, (self.path, "code ran while loading the checkpoint"))


def _tiny_cfg():
    return tiny_train_config(
        steps=3, views_per_step=1, gaussians_per_part=30, structure_points=64, checkpoint_every=1
    )


@pytest.fixture(scope="module")
def tiny():
    return drawer_capture(n_views=3, size=16, n_gauss=200)


def test_crafted_checkpoint_does_not_execute_on_resume(tmp_path, tiny, cli, capture_dir):
    cap, boxes = tiny
    out = tmp_path / "fit"
    fit_capture(cap, _tiny_cfg(), out, boxes=boxes)
    ckpt = out / "checkpoint.pt"
    assert load_checkpoint(ckpt)[0]["step"] == 3  # the genuine checkpoint loads weights-only
    sentinel = tmp_path / "sentinel.txt"
    torch.save({"step": 3, "model": WritesSentinel(sentinel)}, ckpt)
    with pytest.raises(FitError, match="refusing to load the checkpoint"):
        fit_capture(cap, _tiny_cfg(), out, resume=True)
    assert not sentinel.exists()
    assert (out / "parts.json").is_file()  # the fit folder is left as it was

    # the same through the command line: a one-line error, exit 2, nothing executed
    cli_out = tmp_path / "cli_fit"
    code, _, err = cli(*two_step_fit_args(capture_dir, cli_out, image_size=16))
    assert code == 0, err
    torch.save({"step": 2, "model": WritesSentinel(sentinel)}, cli_out / "checkpoint.pt")
    code, _, err = cli(
        "fit", capture_dir, "--out", cli_out, "--resume", "--device", "cpu", "--no-progress"
    )
    assert (
        code == 2
        and "refusing to load the checkpoint" in err
        and len(err.strip().splitlines()) == 1
    )
    assert not sentinel.exists()

    # control: the payload is live, an unrestricted load runs it
    torch.load(ckpt, weights_only=False)
    assert sentinel.read_text().startswith("code ran")


def test_checkpoint_holds_only_tensors_and_the_config_is_json_beside_it(tmp_path, tiny):
    import json
    import pickletools

    cap, boxes = tiny
    out = tmp_path / "fit"
    fit_capture(cap, _tiny_cfg(), out, boxes=boxes)
    meta = json.loads((out / "checkpoint.json").read_text())
    assert meta["step"] == 3 and meta["config"]["steps"] == 3
    ckpt = torch.load(out / "checkpoint.pt", weights_only=True)
    assert "config" not in ckpt
    # the pickle inside the zip references torch's rebuild functions only, no other globals
    import zipfile

    with zipfile.ZipFile(out / "checkpoint.pt") as z:
        data = z.read(next(n for n in z.namelist() if n.endswith("data.pkl")))
    globals_ = {arg for op, arg, _ in pickletools.genops(data) if op.name == "GLOBAL"}
    assert globals_ and all(
        g.split()[0] in ("torch", "torch._utils", "collections") for g in globals_
    ), globals_
