"""Load a URDF in other simulators as their users do, read back the joints, and measure how far
each joint drifts from rest under gravity: SAPIEN 3 (physics only: PhysX on the CPU, no render
device) and Drake (MultibodyPlant). Optional: ``pip install structuregs[sims]``; each function
raises ``MissingDependencyError`` when its simulator is not installed.

    from sim_checks.other_sims import load_sapien, load_drake
    load_sapien("out/drawer/model.urdf")
    # {"simulator": "sapien 3.0.3", "joints": {"drawer_slide": {"type": "prismatic",
    #   "lower": 0.0, "upper": 0.28}}, "drift": {"drawer_slide": 2.6e-05},
    #   "joint_friction": "drive", "seconds": ...}

The root link is welded to the world (the exports' convention). ``drift`` is the largest
``|q - q_rest|`` (m or rad) over ``seconds`` of simulation from rest with gravity on.

Joint friction. Neither simulator applies URDF ``<dynamics friction>`` when it loads a file:
SAPIEN 3.0.3's URDF loader reads it and drops it (it keeps only the damping, as a drive with
no stiffness), and Drake's parsers warn that MultibodyPlant has no joint friction (for URDF,
SDFormat and MJCF ``frictionloss`` alike). What holds a light part in SAPIEN is PhysX's default
joint friction coefficient (0.05 times the joint's constraint force), not the file: a 35 kg
stapler arm falls to its limit there. So, like PyBullet's documented recipe (a velocity motor
with target 0 whose force limit is the joint friction), with ``joint_friction=True`` (default)
each joint with friction gets a zero-velocity drive whose force limit is that friction:

* SAPIEN: ``joint.set_drive_properties(0, friction / slip, friction)`` and velocity target 0
  (PhysX drives are implicit; this drive replaces the URDF damping SAPIEN had put there);
* Drake: a ``JointActuator`` with ``effort_limit = friction`` and ``PdControllerGains(p=0,
  d=friction / slip)``, its desired state fixed to zero velocity (SAP treats the gains and the
  limit implicitly); the URDF damping stays.

``slip`` (``FRICTION_SLIP``, 1e-4 m/s or rad/s) is the speed at which the drive reaches the
friction: below it the joint creeps at ``slip * load / friction``; above it the drive pushes
back with the full friction, as dry friction does. ``joint_friction=False`` loads the file as
the simulator does on its own.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from structuregs.errors import MissingDependencyError

DRIFT_SECONDS = 2.0
FRICTION_SLIP = 1e-4  # m/s or rad/s at which the friction drive reaches the joint friction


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


def urdf_joint_friction(urdf: str | Path) -> dict[str, float]:
    """``{joint: friction}`` for each joint of ``urdf`` whose ``<dynamics friction>`` is > 0."""
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise ValueError(f"{urdf}: cannot read the URDF ({e})") from e
    out: dict[str, float] = {}
    for joint in root.iter("joint"):
        dyn, name = joint.find("dynamics"), joint.get("name")
        if dyn is None or name is None:
            continue
        try:
            friction = float(dyn.get("friction", 0))
        except ValueError as e:
            raise ValueError(
                f"{urdf}: joint {name!r} has a friction that is not a number "
                f'({dyn.get("friction")!r}); write <dynamics friction="0.5"/>'
            ) from e
        if friction > 0:
            out[name] = friction
    return out


def sapien_joint_friction(robot, friction: dict[str, float], slip: float = FRICTION_SLIP) -> None:
    """Give each active joint of a SAPIEN articulation named in ``friction`` a zero-velocity
    drive whose force limit is its friction (module doc)."""
    for j in robot.get_active_joints():
        f = friction.get(j.name, 0.0)
        if f > 0:
            j.set_drive_properties(0.0, f / slip, f)
            j.set_drive_velocity_target(0.0)


def load_sapien(
    urdf: str | Path,
    seconds: float = DRIFT_SECONDS,
    dt: float = 1 / 240,
    joint_friction: bool = True,
) -> dict:
    """SAPIEN 3, physics only: parse the URDF, drop the visual shapes (they need a render
    device), build the articulation with a fixed root, apply the joint friction (module doc)
    unless ``joint_friction`` is false, step ``seconds``."""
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
    if joint_friction:
        sapien_joint_friction(robot, urdf_joint_friction(urdf))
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
        "joint_friction": "drive" if joint_friction else "as loaded",
        "seconds": time.perf_counter() - t0,
    }


def drake_joint_friction(
    plant, model, friction: dict[str, float], slip: float = FRICTION_SLIP
) -> list[str]:
    """Before ``plant.Finalize()``: a PD-controlled ``JointActuator`` (p = 0, d = friction /
    slip, effort limit = friction) on each 1-dof joint of ``model`` named in ``friction``.
    Returns the actuators' names; after ``Finalize`` fix the model's desired state input to
    zeros (``drake_hold_targets``), or the controllers stay disarmed."""
    from pydrake.multibody.tree import PdControllerGains

    names = []
    for i in plant.GetJointIndices(model):
        j = plant.get_joint(i)
        f = friction.get(j.name(), 0.0)
        if j.num_velocities() == 1 and f > 0:
            a = plant.AddJointActuator(f"{j.name()}_friction", j, effort_limit=f)
            a.set_controller_gains(PdControllerGains(p=0.0, d=f / slip))
            names.append(a.name())
    return names


def drake_hold_targets(plant, model, plant_context) -> None:
    """Arm the friction actuators of ``model``: desired velocity 0 (the gains have p = 0, so the
    desired position is unused)."""
    n = plant.num_actuators(model)
    if n:
        plant.get_desired_state_input_port(model).FixValue(plant_context, np.zeros(2 * n))


def load_drake(
    urdf: str | Path,
    seconds: float = DRIFT_SECONDS,
    dt: float = 1e-3,
    joint_friction: bool = True,
) -> dict:
    """Drake: ``Parser.AddModels`` into a discrete MultibodyPlant, the first body welded to
    the world, the joint friction as PD-controlled actuators (module doc) unless
    ``joint_friction`` is false, ``Simulator.AdvanceTo(seconds)``."""
    t0 = time.perf_counter()
    pydrake = _need("pydrake")
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=dt)
    (model,) = Parser(plant).AddModels(Path(urdf))
    root = plant.get_body(plant.GetBodyIndices(model)[0])
    plant.WeldFrames(plant.world_frame(), root.body_frame())
    if joint_friction:
        drake_joint_friction(plant, model, urdf_joint_friction(urdf))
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
    drake_hold_targets(plant, model, ctx)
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
        "joint_friction": "pd actuator" if joint_friction else "as loaded",
        "seconds": time.perf_counter() - t0,
    }
