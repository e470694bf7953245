"""Our exports in the simulators users load them in: joint types and limits read back, how far a
passive joint drifts from rest in 2 s under gravity, and the load + simulate time.

    python benchmarks/sim_loaders.py                       # demo drawer (held / frictionless)
    python benchmarks/sim_loaders.py --partnet gensim2_microwave_7304 sapien_storage_40147
    python benchmarks/sim_loaders.py --json out/sim_loaders.json

Simulators: MuJoCo (model.xml, and model.urdf through MuJoCo's URDF import), PyBullet (URDF
joint friction as a velocity motor with target 0, PyBullet's documented recipe), yourdfpy
(read back only), SAPIEN 3 (physics only) and Drake (``pip install 'structuregs[sims]'``), and
the OpenUSD file of ``--usd`` (read back only, ``structuregs[usd]``); a simulator that is not
installed is reported as such. The demo drawer is
``exporters.demo_assets.builtin_asset("drawer", axis_tilt_deg=0.26)``, written once with the
hold friction (``exporters.dynamics``) and once without it; PartNet objects are converted with
the quick CoACD preset.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PARTNET = ROOT.parent / "shared" / "assets" / "partnet"

PYBULLET = r"""
import json, sys, time
import pybullet as p
t0 = time.perf_counter()
p.connect(p.DIRECT)
body = p.loadURDF(sys.argv[1], useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
dt = 1 / 240
p.setTimeStep(dt)
p.setGravity(0, 0, -9.81)
joints, idx, fr = {}, [], []
for i in range(p.getNumJoints(body)):
    info = p.getJointInfo(body, i)
    kind = {0: "revolute", 1: "prismatic"}.get(info[2])
    if kind:
        joints[info[1].decode()] = {"type": kind, "lower": info[8], "upper": info[9]}
        idx.append(i)
        fr.append(info[7])
p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, targetVelocities=[0] * len(idx), forces=fr)
q0 = [s[0] for s in p.getJointStates(body, idx)]
worst = [0.0] * len(idx)
for _ in range(int(2.0 / dt)):
    p.stepSimulation()
    worst = [max(w, abs(s[0] - a)) for w, s, a in zip(worst, p.getJointStates(body, idx), q0)]
names = list(joints)
print("RESULT " + json.dumps({"simulator": "pybullet " + str(p.getAPIVersion()), "joints": joints,
      "drift": dict(zip(names, worst)), "seconds": time.perf_counter() - t0}))
"""


def mujoco_run(path: Path) -> dict:
    import mujoco

    from sim_checks.mujoco_drift import rest_drift
    from sim_checks.mujoco_model import element_name, movable_joints

    t0 = time.perf_counter()
    m = mujoco.MjModel.from_xml_path(str(path))
    joints = {}
    for j in movable_joints(m):
        kind = "revolute" if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) else "prismatic"
        lo, hi = (float(x) for x in m.jnt_range[j])
        joints[element_name(m, "joint", j)] = {"type": kind, "lower": lo, "upper": hi}
    drift, _ = rest_drift(m)
    return {
        "simulator": f"mujoco {mujoco.__version__} ({path.name})",
        "joints": joints,
        "drift": {element_name(m, "joint", j): w for j, w in drift.items()},
        "seconds": time.perf_counter() - t0,
    }


def pybullet_run(urdf: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", PYBULLET, str(urdf)], capture_output=True, text=True, timeout=300
    )
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"PyBullet failed: {(proc.stderr or proc.stdout)[-300:]}")
    return json.loads(line[len("RESULT ") :])


def yourdfpy_run(urdf: Path) -> dict:
    import yourdfpy

    t0 = time.perf_counter()
    robot = yourdfpy.URDF.load(str(urdf), load_meshes=True, build_scene_graph=True)
    joints = {
        j.name: {"type": j.type, "lower": float(j.limit.lower), "upper": float(j.limit.upper)}
        for j in robot.robot.joints
        if j.type in ("revolute", "prismatic")
    }
    return {
        "simulator": "yourdfpy",
        "joints": joints,
        "drift": {},
        "seconds": time.perf_counter() - t0,
    }


def usd_run(asset_dir: Path) -> dict:
    from exporters.usd import joint_limits, write_usd

    t0 = time.perf_counter()
    usd = write_usd(asset_dir)
    return {"simulator": "urdf-usd-converter", "joints": joint_limits(usd), "drift": {},
            "seconds": time.perf_counter() - t0}  # fmt: skip


def run_all(asset_dir: Path) -> list[dict]:
    from sim_checks.other_sims import load_drake, load_sapien

    want = json.loads((asset_dir / "expected_limits.json").read_text())["joints"]
    runs = [
        ("mujoco", lambda: mujoco_run(asset_dir / "model.xml")),
        ("mujoco-urdf", lambda: mujoco_run(asset_dir / "model.urdf")),
        ("pybullet", lambda: pybullet_run(asset_dir / "model.urdf")),
        ("yourdfpy", lambda: yourdfpy_run(asset_dir / "model.urdf")),
        ("sapien", lambda: load_sapien(asset_dir / "model.urdf")),
        ("drake", lambda: load_drake(asset_dir / "model.urdf")),
        ("usd", lambda: usd_run(asset_dir)),
    ]
    out = []
    for name, fn in runs:
        try:
            res = fn()
        except Exception as e:  # noqa: BLE001 - a simulator that cannot load it is a result
            out.append({"simulator": name, "error": f"{type(e).__name__}: {str(e)[:200]}"})
            continue
        errs = [
            max(
                abs(res["joints"][n]["lower"] - w["lower"]),
                abs(res["joints"][n]["upper"] - w["upper"]),
            )
            for n, w in want.items()
            if n in res["joints"]
        ]
        res["types_ok"] = all(
            res["joints"].get(n, {}).get("type") == w["type"] for n, w in want.items()
        )
        res["limit_error"] = max(errs) if len(errs) == len(want) else math.inf
        out.append(res)
    return out


def _drift_text(res: dict, want: dict) -> str:
    if not res.get("drift"):
        return "-"
    parts = []
    for n, w in res["drift"].items():
        kind = want.get(n, {}).get("type")
        parts.append(
            f"{n} {math.degrees(w):.3g} deg" if kind == "revolute" else f"{n} {w * 1000:.3g} mm"
        )
    return ", ".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--partnet", nargs="*", default=[], help="PartNet objects to convert and load")
    ap.add_argument("--json", type=Path, help="write every result here")
    args = ap.parse_args()

    from exporters.demo_assets import builtin_asset
    from exporters.dynamics import HoldConfig
    from exporters.writer import write_asset

    results: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="sim_loaders_") as tmp:
        assets = {
            "drawer (hold friction)": write_asset(
                builtin_asset("drawer", 0.26), Path(tmp) / "held"
            ),
            "drawer (no friction)": write_asset(
                builtin_asset("drawer", 0.26, hold=HoldConfig(enabled=False)), Path(tmp) / "loose"
            ),
        }
        if args.partnet:
            import dataclasses

            from exporters.collision import PRESETS
            from exporters.convert import ConvertConfig, convert

            for obj in args.partnet:
                cfg = ConvertConfig(
                    collision=dataclasses.replace(PRESETS["quick"], max_convex_hull=4)
                )
                _, res, _ = convert(PARTNET / obj / "mobility.urdf", Path(tmp) / obj, cfg)
                assets[obj] = res
        print(
            "| asset | simulator | types | max limit error | drift in 2 s at rest | load + 2 s sim |"
        )
        print("| --- | --- | --- | --- | --- | --- |")
        for label, res in assets.items():
            want = json.loads((res.out_dir / "expected_limits.json").read_text())["joints"]
            results[label] = run_all(res.out_dir)
            for r in results[label]:
                if "error" in r:
                    print(f"| {label} | {r['simulator']} | not loaded: {r['error']} | | | |")
                    continue
                print(
                    f"| {label} | {r['simulator']} | {'ok' if r['types_ok'] else 'DIFFER'} | "
                    f"{r['limit_error']:.2g} | {_drift_text(r, want)} | {r['seconds']:.2f} s |"
                )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
