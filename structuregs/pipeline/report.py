"""What a run prints as it goes (one line as each stage starts and ends) and the summary it
writes to ``OUT/pipeline.json``: the capture, the resolved settings, stage timings, the
asset's files, the check's verdict and each joint's confidence.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

from structuregs.pipeline.stages import collision_config, mesh_config
from structuregs.run_layout import RunLayout
from structuregs.settings.tree import PipelineConfig


def stage_timer(timings: dict, name: str):
    class _T:
        def __enter__(self):
            self.t = time.perf_counter()
            print(f"[structuregs] stage {name} ...", flush=True)

        def __exit__(self, *exc):
            timings[name] = time.perf_counter() - self.t
            if exc[0] is None:
                print(f"[structuregs] stage {name} done in {timings[name]:.1f} s", flush=True)

    return _T()


def run_summary(
    capture_path: Path | str,
    cfg: PipelineConfig,
    config_file: Path,
    timings: dict,
    run: RunLayout,
    report_path: Path | None,
    check_status: str | None,
    joints,
) -> dict:
    """The contents of ``pipeline.json`` for a finished run."""
    return {
        "capture": str(Path(capture_path).resolve()),
        "config": cfg.to_dict(),
        "config_file": str(config_file),
        "resolved": {
            "mesh": mesh_config(cfg).to_dict(),
            "collision": asdict(collision_config(cfg)),
        },
        "timings": timings,
        # None until the stages that write them have run (``run --to``)
        "urdf": str(run.asset.urdf.resolve()) if run.asset.urdf.is_file() else None,
        "mjcf": str(run.asset.mjcf.resolve()) if run.asset.mjcf.is_file() else None,
        "report": str(report_path.resolve()) if report_path is not None else None,
        "check": check_status,
        "joints": [
            {
                "name": j.name,
                "type": j.type,
                "child": j.child,
                "confidence": j.confidence.to_dict() if j.confidence is not None else None,
                "refinement": j.refinement.to_dict() if j.refinement is not None else None,
            }
            for j in joints
        ],
    }
