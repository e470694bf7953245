"""`structuregs check` on community models: pass rate and time per model.

    python benchmarks/check_corpus.py [--jobs 1] [--only NAME ...] [--cache DIR] [--json OUT]

The corpus is the well-known simulation models that ship in PyPI packages: pybullet_data
(installed with pybullet; URDF and MJCF), gymnasium's MuJoCo assets and dm_control's suite.
gymnasium and dm_control are not needed as installed packages: their wheels are fetched once
with ``pip download --no-deps`` into a cache folder and only the model files are unpacked
(dm_control pins its own MuJoCo version, so installing it would replace ours).

Each model is checked by a fresh ``structuregs check`` process (what CI pays, imports included)
with its JSON report read back. A model passes when the exit code is 0; every failure is
listed with its rule, so a false alarm shows which rule raised it. Known defects of the corpus
are listed in ``EXPECTED_FAIL`` with the rule that must catch them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from benchmarks.check_cli import timed_check  # noqa: E402

WHEELS = {"gymnasium": "1.4.0", "dm_control": "1.0.53"}

PYBULLET_URDF = (
    "TwoJointRobot_w_fixedJoints.urdf",
    "TwoJointRobot_wo_fixedJoints.urdf",
    "a1/a1.urdf",
    "aliengo/aliengo.urdf",
    "bicycle/bike.urdf",
    "biped/biped2d_pybullet.urdf",
    "cartpole.urdf",
    "cube.urdf",
    "duck_vhacd.urdf",
    "franka_panda/panda.urdf",
    "gripper/wsg50_one_motor_gripper_left_finger.urdf",
    "humanoid/humanoid.urdf",
    "husky/husky.urdf",
    "kuka_iiwa/model.urdf",
    "kuka_iiwa/model_free_base.urdf",
    "laikago/laikago_toes_zup.urdf",
    "lego/lego.urdf",
    "mini_cheetah/mini_cheetah.urdf",
    "objects/mug.urdf",
    "pendulum5.urdf",
    "plane.urdf",
    "pr2_gripper.urdf",
    "quadruped/minitaur.urdf",
    "quadruped/spirit40.urdf",
    "quadruped/vision60.urdf",
    "r2d2.urdf",
    "racecar/racecar.urdf",
    "racecar/racecar_differential.urdf",
    "sphere2.urdf",
    "soccerball.urdf",
    "table/table.urdf",
    "table_square/table_square.urdf",
    "teddy_vhacd.urdf",
    "tray/traybox.urdf",
    "xarm/xarm6_robot.urdf",
    "xarm/xarm6_with_gripper.urdf",
    "spherical_joint_limit.urdf",
    "differential/diff_ring.urdf",
    "jenga/jenga.urdf",
    "domino/domino.urdf",
)
# pybullet_data's MJCF files that MuJoCo loads (the others use PyBullet's own dialect:
# global coordinates, attributes MuJoCo has dropped)
PYBULLET_MJCF = (
    "ant.xml",
    "humanoid.xml",
    "humanoid_symmetric_no_ground.xml",
    "inverted_double_pendulum.xml",
    "inverted_pendulum.xml",
    "pusher.xml",
    "reacher.xml",
    "striker.xml",
    "thrower.xml",
    "hello_mjcf.xml",
    "capsule.xml",
    "cylinder.xml",
)
GYMNASIUM = (
    "ant.xml",
    "half_cheetah.xml",
    "hopper.xml",
    "humanoid.xml",
    "humanoidstandup.xml",
    "inverted_double_pendulum.xml",
    "inverted_pendulum.xml",
    "point.xml",
    "pusher.xml",
    "pusher_v5.xml",
    "reacher.xml",
    "swimmer.xml",
    "walker2d.xml",
    "walker2d_v5.xml",
)
DM_CONTROL = (
    "acrobot.xml",
    "ball_in_cup.xml",
    "cartpole.xml",
    "cheetah.xml",
    "dog.xml",
    "finger.xml",
    "fish.xml",
    "hopper.xml",
    "humanoid.xml",
    "humanoid_CMU.xml",
    "lqr.xml",
    "manipulator.xml",
    "pendulum.xml",
    "point_mass.xml",
    "quadruped.xml",
    "reacher.xml",
    "stacker.xml",
    "swimmer.xml",
    "walker.xml",
)
# (model id) -> rules that must fail on it: real defects in the shipped files
EXPECTED_FAIL: dict[str, tuple[str, ...]] = {
    # inertia tensors that break the triangle inequality (PyBullet: "Bad inertia tensor
    # properties, setting inertia to zero"; MuJoCo refuses them)
    "pybullet_data/TwoJointRobot_w_fixedJoints.urdf": ("static.inertial", "mujoco.compile"),
    "pybullet_data/TwoJointRobot_wo_fixedJoints.urdf": ("static.inertial", "mujoco.compile"),
    "pybullet_data/mini_cheetah/mini_cheetah.urdf": ("static.inertial", "mujoco.compile"),
    "pybullet_data/xarm/xarm6_robot.urdf": ("static.inertial", "mujoco.compile"),
    "pybullet_data/xarm/xarm6_with_gripper.urdf": ("static.inertial", "mujoco.compile"),
    "pybullet_data/spherical_joint_limit.urdf": ("static.inertial", "mujoco.compile"),
    # numbers that are not numbers: an unexpanded xacro $(optenv ...), "0.07,", "-1.57.",
    # a 4-number mesh scale
    "pybullet_data/husky/husky.urdf": ("static.number_syntax",),
    "pybullet_data/bicycle/bike.urdf": ("static.number_syntax",),
    "pybullet_data/biped/biped2d_pybullet.urdf": ("static.number_syntax",),
    "pybullet_data/racecar/racecar_differential.urdf": ("static.number_syntax",),
    # fingertips overlapping 10 mm at the closed limit (q = 0 is the lower limit)
    "pybullet_data/pr2_gripper.urdf": ("mujoco.rest_penetration",),
    # a mesh file that is not shipped
    "pybullet_data/differential/diff_ring.urdf": ("static.mesh_paths",),
    # a collision box of size 0 (MuJoCo refuses it)
    "pybullet_data/laikago/laikago_toes_zup.urdf": ("mujoco.compile",),
    # revolute knees with lower == upper == 0: PyBullet locks them, MuJoCo silently frees them
    "pybullet_data/quadruped/minitaur.urdf": ("static.joint_limits", "mujoco.model_matches"),
}


def fetch_wheel_models(cache: Path) -> dict[str, Path]:
    """Unpack the model folders of the gymnasium and dm_control wheels into `cache`."""
    cache.mkdir(parents=True, exist_ok=True)
    roots = {
        "gymnasium": cache / "gymnasium" / "gymnasium" / "envs" / "mujoco" / "assets",
        "dm_control": cache / "dm_control" / "dm_control" / "suite",
    }
    for pkg, version in WHEELS.items():
        if roots[pkg].is_dir():
            continue
        wheel = next(cache.glob(f"{pkg}-{version}-*.whl"), None)
        if wheel is None:
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "pip",
                    "download",
                    "--no-deps",
                    "-q",
                    f"{pkg}=={version}",
                    "-d",
                    str(cache),
                ],
                check=True,
            )
            wheel = next(cache.glob(f"{pkg}-{version}-*.whl"))
        prefix = "gymnasium/envs/mujoco/assets/" if pkg == "gymnasium" else "dm_control/suite/"
        with zipfile.ZipFile(wheel) as z:
            for n in z.namelist():
                if n.startswith(prefix) and not n.endswith(".py"):
                    z.extract(n, cache / pkg)
    return roots


def corpus(cache: Path) -> list[tuple[str, Path]]:
    import pybullet_data

    pbd = Path(pybullet_data.getDataPath())
    roots = fetch_wheel_models(cache)
    out = [(f"pybullet_data/{n}", pbd / n) for n in PYBULLET_URDF]
    out += [(f"pybullet_data/mjcf/{n}", pbd / "mjcf" / n) for n in PYBULLET_MJCF]
    out += [(f"gymnasium/{n}", roots["gymnasium"] / n) for n in GYMNASIUM]
    out += [(f"dm_control/{n}", roots["dm_control"] / n) for n in DM_CONTROL]
    return out


def check_one(model_id: str, path: Path, extra: list[str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="check_corpus_") as tmp:
        out = Path(tmp) / "report.json"
        proc, wall = timed_check(path, "--json", str(out), *extra)
        rep = json.loads(out.read_text()) if out.is_file() else {}
    fails = [
        (r["name"], r["subject"], r["message"][:160])
        for r in rep.get("results", [])
        if r["status"] == "fail"
    ]
    warns = sorted({r["name"] for r in rep.get("results", []) if r["status"] == "warn"})
    rules: dict[str, float] = {}
    for r in rep.get("results", []):
        rules[r["name"]] = rules.get(r["name"], 0.0) + r.get("seconds", 0.0)
    return {
        "model": model_id,
        "exit": proc.returncode,
        "seconds": wall,
        "failures": fails,
        "warnings": warns,
        "load_error": rep.get("load_error"),
        "check_seconds": rep.get("seconds"),
        "rule_seconds": rules,
        "tail": "" if rep else (proc.stdout + proc.stderr)[-300:],
    }


def slowest_rules(row: dict, n: int = 3) -> str:
    top = sorted(row["rule_seconds"].items(), key=lambda kv: -kv[1])[:n]
    return ", ".join(f"{name} {sec:.1f} s" for name, sec in top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=1, help="models checked at once")
    ap.add_argument("--only", nargs="*", default=None, help="substrings of model ids to keep")
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "structuregs" / "corpus"))
    ap.add_argument("--json", default=None, help="write every row here")
    ap.add_argument("check_args", nargs="*", help="extra `structuregs check` arguments (after --)")
    args = ap.parse_args()
    models = corpus(Path(args.cache))
    if args.only:
        models = [(m, p) for m, p in models if any(s in m for s in args.only)]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = []
        for r in pool.map(lambda mp: check_one(mp[0], mp[1], args.check_args), models):
            print(
                f"  {r['seconds']:6.1f} s exit {r['exit']}  {r['model']}",
                file=sys.stderr,
                flush=True,
            )
            rows.append(r)
    n_ok = 0
    for r in rows:
        want = EXPECTED_FAIL.get(r["model"])
        if want:
            got = {f[0] for f in r["failures"]}
            ok = r["exit"] == 1 and set(want) <= got
            verdict = "caught" if ok else "MISSED"
        else:
            ok = r["exit"] == 0
            verdict = (
                "pass" if ok else {1: "FAIL", 2: "NOT LOADED"}.get(r["exit"], f"exit {r['exit']}")
            )
        n_ok += ok
        print(
            f"{verdict:<10} {r['seconds']:6.1f} s  {r['model']}"
            + (f"  warn: {','.join(r['warnings'])}" if r["warnings"] else "")
        )
        for name, subj, msg in r["failures"][:4]:
            print(f"           {name}[{subj}]: {msg}")
        if r["load_error"]:
            print(f"           load error: {r['load_error'][:200]}")
        if r["tail"]:
            print(f"           output: {r['tail']}")
    secs = [r["seconds"] for r in rows]
    load = os.getloadavg()
    good = [r for r in rows if r["model"] not in EXPECTED_FAIL]
    bad = [r for r in rows if r["model"] in EXPECTED_FAIL]
    n_pass = sum(r["exit"] == 0 for r in good)
    n_caught = sum(
        r["exit"] == 1 and set(EXPECTED_FAIL[r["model"]]) <= {f[0] for f in r["failures"]}
        for r in bad
    )
    print(
        f"\n{n_ok}/{len(rows)} as expected: {n_pass} of {len(good)} good models pass, "
        f"{n_caught} of {len(bad)} known defects caught by their rule; "
        f"median {statistics.median(secs):.1f} s, max {max(secs):.1f} s per model "
        f"({os.cpu_count()} cores, load {load[0]:.2f}, {args.jobs} at once)"
    )
    print("slowest models (wall s of a fresh process; the rules taking longest):")
    for r in sorted(rows, key=lambda r: -r["seconds"])[:5]:
        print(f"  {r['seconds']:6.1f} s  {r['model']}: {slowest_rules(r)}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
