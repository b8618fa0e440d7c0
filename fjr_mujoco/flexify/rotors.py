"""The rotor of a flexible joint: its body, hinge, spring tendon, motor and sensors, and keyframes extended to the
rotors."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from fjr_mujoco.errors import ModelError

ROTOR_MASS = 1e-6  # kg, negligible rotor body mass (the rotor's inertia is the rotor joint's armature)


ROTOR_INERTIA = 1e-9  # kg m^2, negligible rotor body inertia


ROTOR_VISUAL_RADIUS = 0.03  # m, visual-only disc marking the rotor


ROTOR_VISUAL_HALF_LENGTH = 0.01  # m


def add_rotor(
    spec: mujoco.MjSpec, rigid: mujoco.MjModel, name: str, k: float, inertia: float, damping: float,
    torque_limit: float = math.inf,
) -> None:
    jid = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_JOINT, name)
    body = rigid.jnt_bodyid[jid]
    parent = rigid.body_parentid[body]
    parent_spec = spec.worldbody if parent == 0 else spec.body(rigid.body(parent).name)
    if parent_spec is None:
        raise ModelError(f"flexify: cannot find the parent body of joint '{name}' in the spec")

    link_joint = spec.joint(name)
    link_joint.armature = 0.0  # the rotor inertia moves to the rotor joint
    if rigid.jnt_actfrclimited[jid]:  # the rating moves to the motor (no actuator acts on the link joint)
        link_joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE

    # Same frame as the link body at qpos0 (compiled pose relative to the compiled parent), so the rotor hinge with
    # the link hinge's local pos/axis is co-axial with it.
    rotor_body = parent_spec.add_body(
        name=f"{name}_rotor_body", pos=rigid.body_pos[body].copy(), quat=rigid.body_quat[body].copy()
    )
    rotor_body.explicitinertial = True
    rotor_body.mass = ROTOR_MASS
    rotor_body.ipos = [0.0, 0.0, 0.0]
    rotor_body.iquat = [1.0, 0.0, 0.0, 0.0]
    rotor_body.inertia = [ROTOR_INERTIA] * 3

    pos = rigid.jnt_pos[jid].copy()
    axis = rigid.jnt_axis[jid].copy()
    rotor = rotor_body.add_joint(
        name=f"{name}_rotor", type=mujoco.mjtJoint.mjJNT_HINGE, pos=pos, axis=axis
    )
    rotor.armature = inertia
    rotor.damping = [damping, 0.0, 0.0] if np.ndim(rotor.damping) else damping
    rotor.frictionloss = 0.0
    rotor.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    rotor.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    rotor.ref = float(rigid.qpos0[rigid.jnt_qposadr[jid]])  # zero spring deflection at qpos0

    geom = rotor_body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER)
    geom.fromto = np.concatenate([pos - ROTOR_VISUAL_HALF_LENGTH * axis, pos + ROTOR_VISUAL_HALF_LENGTH * axis])
    geom.size = [ROTOR_VISUAL_RADIUS, 0.0, 0.0]
    geom.contype = 0
    geom.conaffinity = 0
    geom.group = 2
    geom.rgba = [0.8, 0.4, 0.1, 1.0]

    tendon = spec.add_tendon(name=f"{name}_spring")
    tendon.stiffness = [k, 0.0, 0.0] if np.ndim(tendon.stiffness) else k
    tendon.springlength = [0.0, 0.0]
    tendon.damping = [0.0, 0.0, 0.0] if np.ndim(tendon.damping) else 0.0
    tendon.wrap_joint(name, 1.0)
    tendon.wrap_joint(f"{name}_rotor", -1.0)

    for act in list(spec.actuators):
        if act.trntype in (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT) and act.target == name:
            spec.delete(act)
    motor = spec.add_actuator(name=f"{name}_motor", target=f"{name}_rotor", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    motor.set_to_motor()
    motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    if math.isfinite(torque_limit):  # the rating, enforced by MuJoCo on the applied torque (actuator_force)
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.forcerange = [-torque_limit, torque_limit]
    else:
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE

    for suffix, jname, stype in (
        ("pos", name, mujoco.mjtSensor.mjSENS_JOINTPOS),
        ("vel", name, mujoco.mjtSensor.mjSENS_JOINTVEL),
        ("rotor_pos", f"{name}_rotor", mujoco.mjtSensor.mjSENS_JOINTPOS),
        ("rotor_vel", f"{name}_rotor", mujoco.mjtSensor.mjSENS_JOINTVEL),
    ):
        spec.add_sensor(name=f"{name}_{suffix}", type=stype, objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=jname)


def joint_qpos_slice(model: mujoco.MjModel, name: str) -> slice:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    start = model.jnt_qposadr[jid]
    end = model.jnt_qposadr[jid + 1] if jid + 1 < model.njnt else model.nq
    return slice(start, end)


def joint_qvel_slice(model: mujoco.MjModel, name: str) -> slice:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    start = model.jnt_dofadr[jid]
    end = model.jnt_dofadr[jid + 1] if jid + 1 < model.njnt else model.nv
    return slice(start, end)


def extend_keys(
    spec: mujoco.MjSpec,
    flex: mujoco.MjModel,
    names: list[str],
    rigid_qpos: dict[str, slice],
    rigid_qvel: dict[str, slice],
    old_keys: list[tuple[np.ndarray, np.ndarray]],
    rigid: mujoco.MjModel,
) -> None:
    """Re-lay keyframes for the new joint order: rotors start at their link's position and velocity."""
    source = {f"{n}_rotor": n for n in names}
    for key, (qpos_old, qvel_old) in zip(spec.keys, old_keys, strict=True):
        qpos_old = qpos_old if qpos_old.size == rigid.nq else rigid.qpos0.copy()
        qvel_old = qvel_old if qvel_old.size == rigid.nv else np.zeros(rigid.nv)
        qpos = flex.qpos0.copy()
        qvel = np.zeros(flex.nv)
        for i in range(flex.njnt):
            jname = flex.joint(i).name
            src = source.get(jname, jname)
            if src in rigid_qpos:
                qpos[joint_qpos_slice(flex, jname)] = qpos_old[rigid_qpos[src]]
                qvel[joint_qvel_slice(flex, jname)] = qvel_old[rigid_qvel[src]]
        key.qpos = qpos
        key.qvel = qvel
        key.ctrl = np.zeros(flex.nu)
