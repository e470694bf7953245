"""Load a URDF in other simulators as their users do, read back the joints, and measure how far
each joint drifts from rest under gravity: SAPIEN 3 (physics only: PhysX on the CPU, no render
device) and Drake (MultibodyPlant). Optional: ``pip install structuregs[sims]``; each function
raises ``MissingDependencyError`` when its simulator is not installed.

    from sim_checks.other_sims import load_sapien, load_drake
    load_sapien("out/drawer/model.urdf")
    # {"simulator": "sapien 3.0.3", "joints": {"drawer_slide": {"type": "prismatic",
    #   "lower": 0.0, "upper": 0.28}}, "drift": {"drawer_slide": 1.9e-06}, "seconds": ...}

The root link is welded to the world (the exports' convention). ``drift`` is the largest
``|q - q_rest|`` (m or rad) over ``seconds`` of simulation from rest with gravity on.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from structuregs.errors import MissingDependencyError

DRIFT_SECONDS = 2.0


def _need(module: str, extra: str = "sims"):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingDependencyError(
            f"{module} is not installed: pip install 'structuregs[{extra}]' ({e})"
        ) from e


def _version(dist: str, module) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return str(getattr(module, "__version__", "?"))


def load_sapien(urdf: str | Path, seconds: float = DRIFT_SECONDS, dt: float = 1 / 240) -> dict:
    """SAPIEN 3, physics only: parse the URDF, drop the visual shapes (they need a render
    device), build the articulation with a fixed root, step ``seconds``."""
    t0 = time.perf_counter()
    sapien = _need("sapien")
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(dt)
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    builders, actors, _ = loader.parse(str(urdf))
    if len(builders) != 1 or actors:
        raise ValueError(
            f"{urdf}: SAPIEN found {len(builders)} articulations, {len(actors)} actors"
        )
    for link in builders[0].link_builders:
        link.visual_records = []
    robot = builders[0].build()
    joints = {}
    for j in robot.get_active_joints():
        lo, hi = (float(x) for x in np.asarray(j.get_limits()).reshape(-1)[:2])
        kind = str(j.type).split(".")[-1].lower()
        joints[j.name] = {
            "type": {"revolute_unwrapped": "revolute"}.get(kind, kind),
            "lower": lo,
            "upper": hi,
        }
    names = [j.name for j in robot.get_active_joints()]
    q0 = np.asarray(robot.get_qpos(), float).copy()
    worst = np.zeros(len(q0))
    for _ in range(int(round(seconds / dt))):
        scene.step()
        worst = np.maximum(worst, np.abs(np.asarray(robot.get_qpos(), float) - q0))
    return {
        "simulator": f"sapien {_version('sapien', sapien)}",
        "joints": joints,
        "drift": dict(zip(names, worst.tolist())),
        "seconds": time.perf_counter() - t0,
    }


def load_drake(urdf: str | Path, seconds: float = DRIFT_SECONDS, dt: float = 1e-3) -> dict:
    """Drake: ``Parser.AddModels`` into a discrete MultibodyPlant, the first body welded to
    the world, ``Simulator.AdvanceTo(seconds)``. Drake warns that it ignores joint friction."""
    t0 = time.perf_counter()
    pydrake = _need("pydrake")
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=dt)
    (model,) = Parser(plant).AddModels(str(urdf))
    root = plant.get_body(plant.GetBodyIndices(model)[0])
    plant.WeldFrames(plant.world_frame(), root.body_frame())
    plant.Finalize()
    joints, slots = {}, {}
    for i in plant.GetJointIndices(model):
        j = plant.get_joint(i)
        if j.num_positions() != 1:
            continue
        kind = j.type_name()
        joints[j.name()] = {
            "type": kind,
            "lower": float(j.position_lower_limits()[0]),
            "upper": float(j.position_upper_limits()[0]),
        }
        slots[j.name()] = j.position_start()
    sim = Simulator(builder.Build())
    ctx = plant.GetMyContextFromRoot(sim.get_mutable_context())
    q0 = plant.GetPositions(ctx).copy()
    worst = np.zeros(len(q0))
    steps = 20
    for k in range(1, steps + 1):
        sim.AdvanceTo(seconds * k / steps)
        worst = np.maximum(worst, np.abs(plant.GetPositions(ctx) - q0))
    return {
        "simulator": f"drake {_version('drake', pydrake)}",
        "joints": joints,
        "drift": {n: float(worst[s]) for n, s in slots.items()},
        "seconds": time.perf_counter() - t0,
    }
