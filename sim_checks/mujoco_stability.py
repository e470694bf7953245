"""MuJoCo stability check: a seeded random-actuation run that stays stable, then a passive tail
whose energy must not grow (MuJoCo hides divergence by NaN autoreset, so ``data.warning`` is
read) (``mujoco.stability``)."""

from __future__ import annotations

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.mujoco_model import element_name, movable_joints, rest_qpos
from sim_checks.mujoco_push import push_force
from sim_checks.report import FAIL, PASS, CheckResult

PASSIVE_SECONDS = 1.0  # unactuated tail of the stability run, where energy must not grow
NOISE_HOLD_SECONDS = 0.1  # the random forces change this often (piecewise constant)
NOISE_GAIN = 3.0  # random forces up to 3x the push force: enough to bang joints into their limits
CTRL_RAMP_SECONDS = 0.5  # controls ramp linearly from one random target to the next this long


def _actuation_plan(m, d):
    """(ctrl_lo, ctrl_hi, force_scale): random controls within each actuator's own range, and
    random joint forces, from inertia alone, only on hinges/slides that no actuator drives and
    that do not move a whole tree (an unactuated root stays passive)."""
    import mujoco

    lo = np.full(m.nu, -1.0)
    hi = np.full(m.nu, 1.0)
    driven: set[int] = set()
    for a in range(m.nu):
        if m.actuator_ctrllimited[a]:
            lo[a], hi[a] = m.actuator_ctrlrange[a]
        trn = int(m.actuator_trntype[a])
        if trn in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            j = int(m.actuator_trnid[a, 0])
            driven.add(j)
            servo = m.actuator_biastype[a] == int(mujoco.mjtBias.mjBIAS_AFFINE) and (
                m.actuator_biasprm[a, 1] < 0
            )
            if servo and not m.actuator_ctrllimited[a] and m.jnt_limited[j]:
                lo[a], hi[a] = m.jnt_range[j]  # a position servo's target: the joint's range
    scale = np.zeros(m.nv)
    for j in movable_joints(m):
        body = int(m.jnt_bodyid[j])
        if j in driven or m.body_parentid[body] == 0:
            continue
        travel = (m.jnt_range[j, 1] - m.jnt_range[j, 0]) if m.jnt_limited[j] else 1.0
        scale[m.jnt_dofadr[j]] = NOISE_GAIN * push_force(m, d, j, travel)[0]
    return lo, hi, scale


def _servo_actuators(m) -> list[int]:
    """Actuators with a position-like bias (a servo's spring): off in the passive phase, since
    MuJoCo's energy does not count the energy stored in them."""
    import mujoco

    return [
        a
        for a in range(m.nu)
        if m.actuator_biastype[a] == int(mujoco.mjtBias.mjBIAS_AFFINE)
        and m.actuator_biasprm[a, 1] < 0
    ]


def check_stability(m, cfg: CheckConfig) -> list[CheckResult]:
    """Gravity on, seeded random actuation for cfg.duration s, then 1 s passive.

    Actuation is the model's own: each actuator's control drawn within its range; joints no
    actuator drives get random forces scaled from their inertia; an unactuated root is left
    alone. Only bodies welded to the world count as a base that must not move: a floating or
    sliding root (a hopper, a cart) is free by design."""
    import mujoco

    name = "mujoco.stability"
    tol = cfg.tolerances
    flags = m.opt.enableflags
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    servos = _servo_actuators(m)
    saved_prm = (m.actuator_gainprm[servos].copy(), m.actuator_biasprm[servos].copy())
    d = mujoco.MjData(m)
    try:
        rng = np.random.default_rng(cfg.seed)
        d.qpos[:] = rest_qpos(m)
        mujoco.mj_forward(m, d)
        ctrl_lo, ctrl_hi, scale = _actuation_plan(m, d)
        # mocap bodies are moved by the user, not the physics: neither base nor floating
        all_roots = [
            b for b in range(1, m.nbody) if m.body_parentid[b] == 0 and m.body_mocapid[b] < 0
        ]
        fixed = [b for b in all_roots if m.body_weldid[b] == 0]
        free_roots = [b for b in all_roots if m.body_weldid[b] != 0]
        x0 = d.xpos[fixed].copy() if fixed else np.zeros((0, 3))
        dt = m.opt.timestep
        n_act = round(cfg.duration / dt)
        n_pas = round(PASSIVE_SECONDS / dt)
        hold = max(1, round(NOISE_HOLD_SECONDS / dt))
        vmax, drift = 0.0, 0.0
        ke_max, pe_min, pe_max = 0.0, np.inf, -np.inf
        e_pas0 = None
        bad_state_at = None
        noise = np.zeros(m.nv)
        # controls move smoothly between random targets within their ranges, as MuJoCo's own
        # control noise (simulate's filtered noise) does: a step across a position servo's
        # whole range makes a stiff servo on a light link (an arm without its gripper) spin at
        # hundreds of rad/s in a model that is perfectly stable
        ramp = max(1, round(CTRL_RAMP_SECONDS / dt))
        c_from = np.clip(0.0, ctrl_lo, ctrl_hi)
        c_to = rng.uniform(ctrl_lo, ctrl_hi) if m.nu else c_from
        for k in range(n_act + n_pas):
            if k < n_act:
                if k % hold == 0:
                    noise = rng.uniform(-1.0, 1.0, m.nv) * scale
                if m.nu:
                    if k and k % ramp == 0:
                        c_from, c_to = c_to, rng.uniform(ctrl_lo, ctrl_hi)
                    d.ctrl[:] = c_from + (c_to - c_from) * ((k % ramp) / ramp)
                d.qfrc_applied[:] = noise
            elif k == n_act:
                d.qfrc_applied[:] = 0
                d.ctrl[:] = np.clip(0.0, ctrl_lo, ctrl_hi)
                if servos:
                    m.actuator_gainprm[servos] = 0
                    m.actuator_biasprm[servos] = 0
                mujoco.mj_forward(m, d)
                e_pas0 = float(d.energy[0] + d.energy[1])
            mujoco.mj_step(m, d)
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                bad_state_at = k * dt
                break
            if m.nv:
                vmax = max(vmax, float(np.max(np.abs(d.qvel))))
            if fixed:
                drift = max(drift, float(np.max(np.linalg.norm(d.xpos[fixed] - x0, axis=1))))
            pe, ke = float(d.energy[0]), float(d.energy[1])
            ke_max, pe_min, pe_max = max(ke_max, ke), min(pe_min, pe), max(pe_max, pe)
        e_end = float(d.energy[0] + d.energy[1])
        warns = {
            mujoco.mjtWarning(i).name: int(d.warning[i].number)
            for i in range(len(d.warning))
            if d.warning[i].number > 0
        }
        e_scale = ke_max + (pe_max - pe_min if np.isfinite(pe_max) else 0.0) + 1e-9
        growth = (e_end - e_pas0) if e_pas0 is not None else 0.0
        det = {
            "seconds": cfg.duration,
            "seed": cfg.seed,
            "max_speed": vmax,
            "base_drift": drift,
            "energy_passive_start": e_pas0,
            "energy_end": e_end,
            "energy_scale": e_scale,
            "warnings": warns,
            "floating_roots": [element_name(m, "body", b) for b in free_roots],
            "actuators": int(m.nu),
            "forced_joints": int(np.count_nonzero(scale)),
        }
        out: list[CheckResult] = []
        if warns:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"MuJoCo raised warnings {warns} during {cfg.duration:g} s of random "
                    "actuation (NaN autoreset may have hidden a divergence)",
                    details=det,
                )
            )
        if bad_state_at is not None:
            out.append(
                CheckResult(
                    name, FAIL, f"state became non-finite at t={bad_state_at:.3f} s", details=det
                )
            )
        if vmax > tol.velocity:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint speed reached {vmax:.3g} (> {tol.velocity:g}); the model is unstable",
                    details=det,
                )
            )
        # Soft limits and contacts may hold up to `penetration` of overlap; settling out of it
        # releases at most (moving mass) * g * penetration. Growth within that is not divergence.
        moving = [b for b in range(1, m.nbody) if m.body_weldid[b] != 0]
        settle = (
            float(m.body_mass[moving].sum())
            * float(np.linalg.norm(m.opt.gravity))
            * tol.penetration
        )
        det["energy_settle_allowance"] = settle
        if growth > tol.energy_growth * e_scale + settle + 1e-6:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"energy grew by {growth:.3g} J in the passive phase (scale "
                    f"{e_scale:.3g} J, settling allowance {settle:.3g} J); the integration "
                    "gains energy",
                    details=det,
                )
            )
        if drift > tol.base_motion:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"the fixed base moved {drift * 1000:.3g} mm (> {tol.base_motion * 1000:g} mm)",
                    subject=element_name(m, "body", fixed[0]) if fixed else "",
                    details=det,
                )
            )
        how = f"{m.nu} actuators within their ranges" if m.nu else "inertia-scaled joint forces"
        base = f"{len(free_roots)} floating/sliding roots left free" if free_roots else "base still"
        return out or [
            CheckResult(
                name,
                PASS,
                f"{cfg.duration:g} s random actuation ({how}) + {PASSIVE_SECONDS:g} s passive: "
                f"no warnings, max speed {vmax:.3g}, energy change {growth:+.2g} J, {base}",
                details=det,
            )
        ]
    finally:
        m.opt.enableflags = flags
        if servos:
            m.actuator_gainprm[servos] = saved_prm[0]
            m.actuator_biasprm[servos] = saved_prm[1]
