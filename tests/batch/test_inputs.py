"""What a batch works on: discovery under a folder, manifest files, option names, task ids, and the
resources each task asks for."""

from __future__ import annotations

import json
import queue

import pytest

from structuregs.batch.engines import LocalEngine, Resources, _init_worker, make_engine
from structuregs.batch.inputs import BatchInputError, collect_tasks, find_assets, task_id
from structuregs.batch.runner import task_resources
from structuregs.errors import StructureGSError
from tests.batch._corpus import EXPECTED


def test_find_assets_takes_folders_files_and_skips_fragments_hidden_and_out(corpus):
    (corpus / "out" / "old").mkdir(parents=True)
    (corpus / "out" / "old" / "model.urdf").write_text("<robot name='x'/>")
    (corpus / "loose" / "notes.xml").write_text("<notes>not a model</notes>")
    found = [rel for rel, _ in find_assets(corpus, skip=corpus / "out")]
    assert found == [
        "cabinets/good",
        "cabinets/wide_hinge",
        "loose/broken.xml",
        "loose/flap.urdf",
        "loose/wrap.xml",
    ]
    assert sorted(task_id(r) for r in found) == sorted(EXPECTED)


def test_a_lone_file_uses_its_own_expect_spec(corpus, tmp_path):
    tasks = {t.id: t for t in collect_tasks(corpus, "check", tmp_path / "out")}
    assert tasks["loose__flap.urdf"].options["expect"] == str(corpus / "loose" / "flap.expect.json")
    assert "expect" not in tasks["cabinets__good"].options  # expected_limits.json, as check does
    assert tasks["cabinets__good"].out == str((tmp_path / "out" / "cabinets__good").resolve())


def test_manifest_options_cli_spelling_defaults_and_overrides(tmp_path):
    for name in ("a", "b"):
        (tmp_path / "caps" / name / "start").mkdir(parents=True)
        (tmp_path / "caps" / name / "start" / "cameras.json").write_text('{"views": []}')
    manifest = tmp_path / "m.json"
    manifest.write_text(
        json.dumps(
            {
                "defaults": {"--steps": 50, "seed": 3},
                "captures": [
                    "caps/a",
                    {"path": "caps/b", "--num-parts": 3, "seed": 7, "name": "bee"},
                ],
            }
        )
    )
    tasks = collect_tasks(manifest, "run", tmp_path / "out", {"steps": 10, "preset": "quick"})
    assert [t.id for t in tasks] == ["bee", "caps__a"]
    assert tasks[0].options == {
        "name": "bee",
        "num_parts": 3,
        "preset": "quick",
        "seed": 7,
        "steps": 50,
    }
    assert tasks[1].options == {"preset": "quick", "seed": 3, "steps": 50}


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"captures": [{"path": "caps/a", "num_part": 4}]}', "unknown option 'num_part'"),
        ('{"captures": [{"path": "missing"}]}', "not found"),
        ('{"captures": ["caps/a", {"path": "caps/a"}]}', "two entries have the id 'caps__a'"),
        ('{"assets": ["caps/a"]}', "it lists assets: use batch check"),
        ('{"captures": [', "does not parse"),
    ],
)
def test_manifest_errors_name_the_entry_and_the_fix(tmp_path, text, message):
    (tmp_path / "caps" / "a" / "start").mkdir(parents=True)
    (tmp_path / "caps" / "a" / "start" / "cameras.json").write_text('{"views": []}')
    manifest = tmp_path / "m.json"
    manifest.write_text(text)
    with pytest.raises(BatchInputError, match=message) as err:
        collect_tasks(manifest, "run", tmp_path / "out")
    assert str(manifest) in str(err.value)
    if "unknown option" in message:
        assert "num_parts" in str(err.value)  # lists the valid names


def test_photo_folders_are_captures_and_take_their_options(tmp_path):
    for state in ("start", "end"):
        (tmp_path / "shoots" / "mug" / state).mkdir(parents=True)
        (tmp_path / "shoots" / "mug" / state / "IMG_0001.jpg").write_bytes(b"")
    (tmp_path / "shoots" / "notes").mkdir()
    manifest = tmp_path / "m.yaml"
    manifest.write_text("captures:\n  - path: shoots/mug\n    --marker: DICT_4X4_50:0:0.05\n")
    by_folder = collect_tasks(tmp_path / "shoots", "run", tmp_path / "out")
    assert [t.id for t in by_folder] == ["mug"]
    (task,) = collect_tasks(manifest, "run", tmp_path / "out")
    assert task.options == {"marker": "DICT_4X4_50:0:0.05"}


def test_folder_without_inputs_and_bad_source(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(BatchInputError, match="no capture folder found"):
        collect_tasks(tmp_path / "empty", "run", tmp_path / "out")
    (tmp_path / "list.txt").write_text("x")
    with pytest.raises(BatchInputError, match="a folder or a manifest file"):
        collect_tasks(tmp_path / "list.txt", "check", tmp_path / "out")


def test_resources_one_gpu_per_cuda_fit(monkeypatch):
    assert task_resources("check", {}, "ray") == Resources(cpus=1, gpus=0)
    assert task_resources("run", {"device": "cuda"}, "ray", 4) == Resources(cpus=4, gpus=1)
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3,5")
    assert task_resources("run", {}, "local") == Resources(cpus=1, gpus=1)
    assert task_resources("run", {"device": "cpu"}, "local") == Resources(cpus=1, gpus=0)
    engine = LocalEngine(resources=Resources(gpus=1))
    assert (engine.jobs, engine.gpus) == (2, ["3", "5"])  # a worker per visible GPU
    with pytest.raises(StructureGSError, match="one CUDA fit per GPU"):
        LocalEngine(jobs=3, resources=Resources(gpus=1))
    handed = queue.Queue()
    handed.put("5")
    _init_worker(handed)  # what each pool worker runs first
    import os

    assert os.environ["CUDA_VISIBLE_DEVICES"] == "5"
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "")
    with pytest.raises(StructureGSError, match="no CUDA device is visible"):
        LocalEngine(resources=Resources(gpus=1))
    with pytest.raises(StructureGSError, match="--address is for --engine ray"):
        make_engine("local", address="auto")


def test_output_folder_must_be_ours_and_outside_the_input(corpus, tmp_path):
    from structuregs.batch import run_batch

    with pytest.raises(StructureGSError, match="inside the input"):
        run_batch("check", corpus, corpus / "checks", progress=False)
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("...")
    with pytest.raises(StructureGSError, match="was not written by structuregs"):
        run_batch("check", corpus, mine, progress=False)
    assert [p.name for p in mine.iterdir()] == ["chapter1.tex"]
