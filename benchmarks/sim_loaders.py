"""Our exports in the simulators users load them in: joint types and limits read back, how far a
passive joint drifts from rest in 2 s under gravity, and the load + simulate time.

    python benchmarks/sim_loaders.py                       # demo drawer (held / frictionless)
    python benchmarks/sim_loaders.py --partnet gensim2_microwave_7304 sapien_storage_40147
    python benchmarks/sim_loaders.py --json out/sim_loaders.json
    python benchmarks/sim_loaders.py --sims-python VENV/bin/python   # Genesis, Newton, ...

Simulators: MuJoCo (model.xml, and model.urdf through MuJoCo's URDF import), PyBullet (URDF
joint friction as a velocity motor with target 0, PyBullet's documented recipe), yourdfpy
(read back only), SAPIEN 3 (physics only) and Drake (``pip install 'structuregs[sims]'``), each
loaded as is and with the joint friction applied as ``sim_checks.other_sims`` does, and the
OpenUSD file of ``--usd`` (read back only, ``structuregs[usd]``). Optional, never
dependencies of the project, each run by the first ``--sims-python`` interpreter that has it
(default: this one): Genesis (``genesis-world``, CPU backend), Newton (``newton``: the MuJoCo solver when
``newton[sim]`` is installed, else Featherstone), ManiSkill3 (``mani-skill``, CPU PhysX, no
render device), urdf_parser_py (``urdf-parser-py``, read back only) and urdfdom's
``check_urdf`` (Debian ``liburdfdom-tools``; it parses and prints the link tree, no limits).
A simulator that is not installed is reported as such, in one line. The demo drawer is
``exporters.demo_assets.builtin_asset("drawer", axis_tilt_deg=0.26)``, written once with the
hold friction (``exporters.dynamics``) and once without it; PartNet objects are converted with
the quick CoACD preset.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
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


# Each script: argv[1] = model.urdf; prints "RESULT {json}" or "MISSING <module>".
_HEAD = r"""
import json, sys, time
t0 = time.perf_counter()
try:
    import %s
except ImportError as e:
    print("MISSING " + str(e)); sys.exit(0)
import numpy as np
urdf = sys.argv[1]
DT, SECONDS = 1 / 240, 2.0
def done(sim, joints, drift, **extra):
    print("RESULT " + json.dumps({"simulator": sim, "joints": joints, "drift": drift,
          "seconds": time.perf_counter() - t0, **extra}))
"""

GENESIS = (
    _HEAD % "genesis as gs"
    + r"""
from importlib.metadata import version
gs.init(backend=gs.cpu, logging_level="warning", seed=0)
scene = gs.Scene(show_viewer=False, sim_options=gs.options.SimOptions(dt=DT))
robot = scene.add_entity(gs.morphs.URDF(file=urdf, fixed=True))
scene.build()
lo, hi = (np.asarray(x, float) for x in robot.get_dofs_limit())
fl = np.asarray(robot.get_dofs_frictionloss(), float)
joints, names, fric = {}, [], {}
for j in robot.joints:
    kind = j.type.name.lower()
    if kind in ("revolute", "prismatic"):
        i = j.dofs_idx_local[0]
        joints[j.name] = {"type": kind, "lower": float(lo[i]), "upper": float(hi[i])}
        names.append(j.name)
        fric[j.name] = float(fl[i])
q0 = np.asarray(robot.get_dofs_position(), float).copy()
worst = np.zeros(len(q0))
for _ in range(int(SECONDS / DT)):
    scene.step()
    worst = np.maximum(worst, np.abs(np.asarray(robot.get_dofs_position(), float) - q0))
dof = {j.name: j.dofs_idx_local[0] for j in robot.joints if j.name in joints}
done("genesis " + version("genesis-world"), joints, {n: float(worst[dof[n]]) for n in names},
     friction_read=fric)
"""
)

NEWTON = (
    _HEAD % "newton"
    + r"""
import warp as wp
wp.config.quiet = True
b = newton.ModelBuilder()
b.add_urdf(urdf, floating=False)
model = b.finalize(device="cpu")
kinds = {int(newton.JointType.PRISMATIC): "prismatic", int(newton.JointType.REVOLUTE): "revolute"}
types, qd0 = model.joint_type.numpy(), model.joint_qd_start.numpy()
q_start = model.joint_q_start.numpy()
lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
fr = model.joint_friction.numpy()
joints, slots, fric = {}, {}, {}
for k, label in enumerate(model.joint_label):
    if int(types[k]) in kinds:
        name, d = label.split("/")[-1], int(qd0[k])
        joints[name] = {"type": kinds[int(types[k])], "lower": float(lo[d]), "upper": float(hi[d])}
        slots[name], fric[name] = int(q_start[k]), float(fr[d])
try:
    solver, label = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=True), "MuJoCo (CPU)"
except ImportError:
    solver, label = newton.solvers.SolverFeatherstone(model), "Featherstone"
s0, s1, ctl = model.state(), model.state(), model.control()
q0 = s0.joint_q.numpy().copy()
worst = np.zeros(len(q0))
for _ in range(int(SECONDS / DT)):
    s0.clear_forces()
    solver.step(s0, s1, ctl, None, DT)
    s0, s1 = s1, s0
    worst = np.maximum(worst, np.abs(s0.joint_q.numpy() - q0))
done(f"newton {newton.__version__} ({label})", joints,
     {n: float(worst[i]) for n, i in slots.items()}, friction_read=fric)
"""
)

MANISKILL = (
    _HEAD % "mani_skill"
    + r"""
import sapien, torch
from importlib.metadata import version
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.envs.utils.system.backend import parse_sim_and_render_backend
from mani_skill.utils.building import URDFLoader
sub = sapien.Scene([sapien.physx.PhysxCpuSystem()])
sub.set_timestep(DT)
scene = ManiSkillScene(sub_scenes=[sub], backend=parse_sim_and_render_backend("physx_cpu", "none"),
                       device=torch.device("cpu"))
loader = URDFLoader()
loader.set_scene(scene)
loader.fix_root_link = True
loader.name = "asset"
builder = loader.parse(urdf)["articulation_builders"][0]
for link in builder.link_builders:
    link.visual_records = []  # they need a render device
builder.initial_pose = sapien.Pose()
robot = builder.build()
limits = robot.get_qlimits().reshape(-1, 2).numpy()
names = [j.name for j in robot.get_active_joints()]
joints = {}
for i, j in enumerate(robot.get_active_joints()):
    kind = j.type[0].replace("revolute_unwrapped", "revolute")
    joints[j.name] = {"type": kind, "lower": float(limits[i, 0]), "upper": float(limits[i, 1])}
q0 = robot.get_qpos().reshape(-1).numpy().copy()
worst = np.zeros(len(q0))
for _ in range(int(SECONDS / DT)):
    scene.step()
    worst = np.maximum(worst, np.abs(robot.get_qpos().reshape(-1).numpy() - q0))
done("mani_skill " + version("mani_skill"), joints, dict(zip(names, worst.tolist())))
"""
)

URDF_PARSER_PY = (
    _HEAD % "urdf_parser_py"
    + r"""
import io, contextlib
from importlib.metadata import version
from urdf_parser_py.urdf import URDF
err = io.StringIO()
with contextlib.redirect_stderr(err):
    robot = URDF.from_xml_file(urdf)
joints = {j.name: {"type": j.type, "lower": float(j.limit.lower), "upper": float(j.limit.upper)}
          for j in robot.joints if j.type in ("revolute", "prismatic")}
fric = {j.name: float(j.dynamics.friction or 0) for j in robot.joints if j.dynamics}
done("urdf_parser_py " + version("urdf_parser_py"), joints, {}, friction_read=fric,
     warnings=err.getvalue().strip().splitlines())
"""
)

OPTIONAL = {
    "genesis": GENESIS,
    "newton": NEWTON,
    "mani_skill": MANISKILL,
    "urdf_parser_py": URDF_PARSER_PY,
}


class NotInstalled(Exception):
    """The simulator is not installed for the interpreter that was to run it."""


def script_run(script: str, urdf: Path, pythons: list[str], timeout: float) -> dict:
    """Run one of the scripts above with the first of ``pythons`` that has its simulator; its
    RESULT, or NotInstalled."""
    missing = []
    for python in pythons:
        proc = subprocess.run(
            [python, "-c", script, str(urdf)], capture_output=True, text=True, timeout=timeout
        )
        for line in proc.stdout.splitlines():
            if line.startswith("RESULT "):
                return json.loads(line[len("RESULT ") :])
            if line.startswith("MISSING "):
                missing.append(f"{python}: {line[len('MISSING ') :]}")
                break
        else:
            raise RuntimeError(f"failed: {(proc.stderr or proc.stdout).strip()[-300:]}")
    raise NotInstalled("not installed (" + "; ".join(missing) + ")")


def check_urdf_run(urdf: Path) -> dict:
    """urdfdom's ``check_urdf``: parses the file and prints the link tree (no joint limits)."""
    exe = shutil.which("check_urdf")
    if exe is None:
        raise NotInstalled("check_urdf not found (Debian: apt-get install liburdfdom-tools)")
    t0 = time.perf_counter()
    proc = subprocess.run([exe, str(urdf)], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0 or "Successfully Parsed" not in proc.stdout:
        raise RuntimeError(f"check_urdf: {(proc.stderr or proc.stdout).strip()[-300:]}")
    links = sum(1 for ln in proc.stdout.splitlines() if ln.strip().startswith("child(")) + 1
    return {"simulator": f"check_urdf ({exe})", "joints": None, "drift": {},
            "parsed": f"parsed, {links} links in the tree", "seconds": time.perf_counter() - t0}  # fmt: skip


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


def run_all(
    asset_dir: Path, sims_python: list[str] | None = None, timeout: float = 900
) -> list[dict]:
    from sim_checks.other_sims import load_drake, load_sapien
    from structuregs.errors import MissingDependencyError

    want = json.loads((asset_dir / "expected_limits.json").read_text())["joints"]
    urdf = asset_dir / "model.urdf"
    pythons = sims_python or [sys.executable]
    runs = [
        ("mujoco", lambda: mujoco_run(asset_dir / "model.xml")),
        ("mujoco-urdf", lambda: mujoco_run(urdf)),
        ("pybullet", lambda: pybullet_run(urdf)),
        ("yourdfpy", lambda: yourdfpy_run(urdf)),
        ("sapien (as loaded)", lambda: load_sapien(urdf, joint_friction=False)),
        ("sapien", lambda: load_sapien(urdf)),
        ("drake (as loaded)", lambda: load_drake(urdf, joint_friction=False)),
        ("drake", lambda: load_drake(urdf)),
        ("usd", lambda: usd_run(asset_dir)),
    ]
    runs += [
        (name, lambda script=script: script_run(script, urdf, pythons, timeout))
        for name, script in OPTIONAL.items()
    ]
    runs.append(("check_urdf", lambda: check_urdf_run(urdf)))
    out = []
    for name, fn in runs:
        try:
            res = fn()
        except (NotInstalled, MissingDependencyError) as e:
            out.append({"simulator": name, "skipped": str(e)})
            continue
        except Exception as e:  # noqa: BLE001 - a simulator that cannot load it is a result
            out.append({"simulator": name, "error": f"{type(e).__name__}: {str(e)[:200]}"})
            continue
        if "joint_friction" in res:
            res["simulator"] += f" ({res['joint_friction']})"
        if res["joints"] is None:  # check_urdf: parsed, nothing to compare
            out.append(res)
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
    ap.add_argument(
        "--sims-python",
        nargs="+",
        default=[sys.executable],
        help="interpreters that run Genesis, Newton, ManiSkill3 and urdf_parser_py (the first "
        "that has each)",
    )
    ap.add_argument("--timeout", type=float, default=900, help="s per optional simulator")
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
            results[label] = run_all(res.out_dir, args.sims_python, args.timeout)
            for r in results[label]:
                if "skipped" in r:
                    print(f"| {label} | {r['simulator']} | skipped: {r['skipped']} | | | |")
                    continue
                if "error" in r:
                    print(f"| {label} | {r['simulator']} | not loaded: {r['error']} | | | |")
                    continue
                if r["joints"] is None:
                    print(f"| {label} | {r['simulator']} | {r['parsed']} | - | - | "
                          f"{r['seconds']:.2f} s |")  # fmt: skip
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
