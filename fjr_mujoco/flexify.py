"""Turn a rigid arm (MJCF or URDF) into a flexible-joint MJCF model (Spong's reduced model).

For every chosen hinge joint ``<j>`` the output gets, following the project's flexible-joint convention:

- a rotor body ``<j>_rotor_body``, a child of the link body's parent, with the link body's pose, carrying a
  co-axial hinge ``<j>_rotor`` (``armature`` = reflected rotor inertia, ``damping`` = motor viscous damping) and a
  negligible mass (1e-6 kg) and inertia (1e-9 kg m^2);
- a fixed tendon ``<j>_spring`` = q_j - q_rotor with ``stiffness`` = K and ``springlength`` 0, i.e. the joint
  spring tau = K (q_j - q_rotor) on both joints;
- a motor ``<j>_motor`` on ``<j>_rotor`` (gear 1, no control limits); actuators that drove ``<j>`` are removed;
- sensors ``<j>_pos``, ``<j>_vel``, ``<j>_rotor_pos``, ``<j>_rotor_vel``.

The link joint's ``armature`` is set to 0: in a rigid model it stands for the rotor inertia, which now lives on the
rotor joint (the link-side mass matrix of the reduced model holds no rotor inertia). Keyframes are extended with
rotor positions/velocities equal to the link ones (zero spring deflection) and their controls reset to zero. The
model is renamed after the output file's stem.

Note: MuJoCo's XML writer (``MjSpec.to_xml``) keeps 6 significant digits, so numbers in the written file agree with
the source to about 1e-6 relative.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["flexify"]

ParamLike = float | Mapping[str, float]

ROTOR_MASS = 1e-6  # kg, negligible rotor body mass (the rotor's inertia is the rotor joint's armature)
ROTOR_INERTIA = 1e-9  # kg m^2, negligible rotor body inertia
ROTOR_VISUAL_RADIUS = 0.03  # m, visual-only disc marking the rotor
ROTOR_VISUAL_HALF_LENGTH = 0.01  # m

_JOINT_TYPE_NAMES = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}


def flexify(
    in_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    stiffness: ParamLike,
    rotor_inertia: ParamLike,
    motor_damping: ParamLike = 0.0,
    joints: Iterable[str] | None = None,
    timestep: float | None = None,
    header: str | None = None,
) -> Path:
    """Write a flexible-joint MJCF model built from a rigid MJCF or URDF arm.

    Args:
        in_path: rigid model file, MJCF (``<mujoco>``) or URDF (``<robot>``, loaded by MuJoCo's compiler).
        out_path: where the flexible-joint MJCF is written (parent folder must exist).
        stiffness: joint spring stiffness K [N m/rad], > 0; one float for all joints or a dict joint name -> K.
        rotor_inertia: reflected rotor inertia J (gear ratio squared times motor inertia) [kg m^2], > 0; float or
            dict.
        motor_damping: motor viscous damping B [N m s/rad], >= 0; float or dict.
        joints: names of the hinge joints to make flexible; ``None`` means every hinge joint.
        timestep: if given, the output's ``<option timestep>`` [s], > 0 (springs are integrated explicitly: choose
            it so that timestep * omega_max is well below 1 for the fastest spring mode omega_max [rad/s]).
        header: optional text written as an XML comment at the top of the output (provenance, sources).

    Returns:
        ``out_path`` as a ``Path``.

    Raises:
        ValueError: the input file is missing or is not MJCF/URDF, MuJoCo cannot compile it, a joint name is
            unknown, duplicated or not a hinge, a body holds more than one joint, an output name is already taken,
            or a parameter is missing, unknown or out of range. The message names the file, joint or parameter.
    """
    in_path = Path(in_path)
    out_path = Path(out_path)
    spec = _load_spec(in_path)
    try:
        rigid = spec.compile()
    except Exception as exc:  # mujoco raises ValueError; keep the file name in the message
        raise ValueError(f"flexify: MuJoCo could not compile '{in_path}': {exc}") from exc

    names = _select_joints(rigid, in_path, joints)
    k = _per_joint(stiffness, "stiffness", names, "N m/rad", strictly_positive=True)
    inertia = _per_joint(rotor_inertia, "rotor_inertia", names, "kg m^2", strictly_positive=True)
    damping = _per_joint(motor_damping, "motor_damping", names, "N m s/rad", strictly_positive=False)
    _check_free_names(spec, names, in_path)
    if timestep is not None:
        if isinstance(timestep, bool) or not isinstance(timestep, (int, float)) or not (
            math.isfinite(timestep) and timestep > 0
        ):
            raise ValueError(f"flexify: timestep must be a finite number > 0 [s], got {timestep!r}")
        spec.option.timestep = float(timestep)

    rigid_qpos = {n: _joint_qpos_slice(rigid, n) for n in _all_joint_names(rigid)}
    rigid_qvel = {n: _joint_qvel_slice(rigid, n) for n in _all_joint_names(rigid)}
    old_keys = [(np.array(key.qpos, dtype=float), np.array(key.qvel, dtype=float)) for key in spec.keys]

    for name in names:
        _add_rotor(spec, rigid, name, k[name], inertia[name], damping[name])

    spec.modelname = out_path.stem
    _rebase_asset_dirs(spec, in_path, out_path)
    try:
        flex = spec.compile()
    except Exception as exc:
        raise ValueError(f"flexify: the flexible-joint model built from '{in_path}' does not compile: {exc}") from exc

    _extend_keys(spec, flex, names, rigid_qpos, rigid_qvel, old_keys, rigid)
    try:
        spec.compile()
        xml = spec.to_xml()
    except Exception as exc:
        raise ValueError(f"flexify: could not write the model built from '{in_path}': {exc}") from exc
    if header is not None:
        if "--" in header:
            raise ValueError("flexify: header must not contain '--' (it is written inside an XML comment)")
        xml = f"<!--\n{header.rstrip()}\n-->\n" + xml
    out_path.write_text(xml)
    return out_path


# ----------------------------------------------------------------------------------------------------- loading


def _load_spec(path: Path) -> mujoco.MjSpec:
    if not path.is_file():
        raise ValueError(f"flexify: input file '{path}' does not exist (expected an MJCF or URDF file)")
    try:
        root = ET.parse(path).getroot().tag
    except ET.ParseError as exc:
        raise ValueError(
            f"flexify: '{path}' is not an XML file ({exc}); expected MJCF (<mujoco>) or URDF (<robot>)"
        ) from exc
    if root not in ("mujoco", "robot"):
        raise ValueError(
            f"flexify: '{path}' has root element <{root}>; expected MJCF (<mujoco>) or URDF (<robot>)"
        )
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:
        raise ValueError(f"flexify: MuJoCo could not load '{path}': {exc}") from exc


def _all_joint_names(model: mujoco.MjModel) -> list[str]:
    return [model.joint(i).name for i in range(model.njnt)]


def _select_joints(model: mujoco.MjModel, path: Path, joints: Iterable[str] | None) -> list[str]:
    hinges = [
        model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    if joints is None:
        if any(not n for n in hinges):
            raise ValueError(f"flexify: '{path}' has an unnamed hinge joint; name every hinge joint")
        if not hinges:
            raise ValueError(f"flexify: '{path}' has no hinge joint to make flexible")
        names = hinges
    else:
        if isinstance(joints, str):
            raise ValueError(f"flexify: joints must be a list of joint names, got the string '{joints}'")
        names = list(joints)
        if not names:
            raise ValueError("flexify: joints is empty; pass None for every hinge joint or a list of names")
        seen: set[str] = set()
        for n in names:
            if n in seen:
                raise ValueError(f"flexify: joint '{n}' is listed twice in joints")
            seen.add(n)
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) if isinstance(n, str) else -1
            if jid < 0:
                raise ValueError(
                    f"flexify: '{path}' has no joint named {n!r}; hinge joints are: {', '.join(hinges) or 'none'}"
                )
            jtype = model.jnt_type[jid]
            if jtype != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(
                    f"flexify: joint '{n}' in '{path}' is a {_JOINT_TYPE_NAMES[mujoco.mjtJoint(int(jtype))]} joint; "
                    "only hinge joints can be made flexible"
                )
    for n in names:
        body = model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
        if model.body_jntnum[body] != 1:
            raise ValueError(
                f"flexify: joint '{n}' shares body '{model.body(body).name}' with "
                f"{model.body_jntnum[body] - 1} other joint(s); a flexible hinge must be its body's only joint"
            )
    return names


def _per_joint(
    value: ParamLike, label: str, names: list[str], unit: str, *, strictly_positive: bool
) -> dict[str, float]:
    bound = "> 0" if strictly_positive else ">= 0"
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise ValueError(
                f"flexify: {label} names joint(s) {unknown} that are not being made flexible; "
                f"expected keys among {names}"
            )
        missing = [n for n in names if n not in value]
        if missing:
            raise ValueError(f"flexify: {label} has no value for joint(s) {missing}")
        raw = {n: value[n] for n in names}
    else:
        raw = {n: value for n in names}
    out: dict[str, float] = {}
    for n, v in raw.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ValueError(f"flexify: {label} for joint '{n}' must be a number [{unit}], got {v!r}")
        v = float(v)
        if not math.isfinite(v) or (v <= 0.0 if strictly_positive else v < 0.0):
            raise ValueError(f"flexify: {label} for joint '{n}' must be finite and {bound} [{unit}], got {v!r}")
        out[n] = v
    return out


def _check_free_names(spec: mujoco.MjSpec, names: list[str], path: Path) -> None:
    taken = {
        "body": {b.name for b in spec.bodies},
        "joint": {j.name for j in spec.joints},
        "tendon": {t.name for t in spec.tendons},
        "actuator": {a.name for a in spec.actuators},
        "sensor": {s.name for s in spec.sensors},
    }
    for n in names:
        wanted = {
            "body": [f"{n}_rotor_body"],
            "joint": [f"{n}_rotor"],
            "tendon": [f"{n}_spring"],
            "actuator": [f"{n}_motor"],
            "sensor": [f"{n}_pos", f"{n}_vel", f"{n}_rotor_pos", f"{n}_rotor_vel"],
        }
        for kind, new in wanted.items():
            for w in new:
                if w in taken[kind]:
                    raise ValueError(
                        f"flexify: '{path}' already has a {kind} named '{w}', which flexify must create for "
                        f"joint '{n}'; is the model already flexible?"
                    )


# ---------------------------------------------------------------------------------------------------- building


def _add_rotor(
    spec: mujoco.MjSpec, rigid: mujoco.MjModel, name: str, k: float, inertia: float, damping: float
) -> None:
    jid = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_JOINT, name)
    body = rigid.jnt_bodyid[jid]
    parent = rigid.body_parentid[body]
    parent_spec = spec.worldbody if parent == 0 else spec.body(rigid.body(parent).name)
    if parent_spec is None:
        raise ValueError(f"flexify: cannot find the parent body of joint '{name}' in the spec")

    link_joint = spec.joint(name)
    link_joint.armature = 0.0  # the rotor inertia moves to the rotor joint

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
    motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE

    for suffix, jname, stype in (
        ("pos", name, mujoco.mjtSensor.mjSENS_JOINTPOS),
        ("vel", name, mujoco.mjtSensor.mjSENS_JOINTVEL),
        ("rotor_pos", f"{name}_rotor", mujoco.mjtSensor.mjSENS_JOINTPOS),
        ("rotor_vel", f"{name}_rotor", mujoco.mjtSensor.mjSENS_JOINTVEL),
    ):
        spec.add_sensor(name=f"{name}_{suffix}", type=stype, objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=jname)


def _joint_qpos_slice(model: mujoco.MjModel, name: str) -> slice:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    start = model.jnt_qposadr[jid]
    end = model.jnt_qposadr[jid + 1] if jid + 1 < model.njnt else model.nq
    return slice(start, end)


def _joint_qvel_slice(model: mujoco.MjModel, name: str) -> slice:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    start = model.jnt_dofadr[jid]
    end = model.jnt_dofadr[jid + 1] if jid + 1 < model.njnt else model.nv
    return slice(start, end)


def _extend_keys(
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
                qpos[_joint_qpos_slice(flex, jname)] = qpos_old[rigid_qpos[src]]
                qvel[_joint_qvel_slice(flex, jname)] = qvel_old[rigid_qvel[src]]
        key.qpos = qpos
        key.qvel = qvel
        key.ctrl = np.zeros(flex.nu)


def _rebase_asset_dirs(spec: mujoco.MjSpec, in_path: Path, out_path: Path) -> None:
    """Keep mesh/texture file references valid when the output lives in another folder."""
    in_dir = in_path.resolve().parent
    out_dir = out_path.resolve().parent
    if in_dir == out_dir:
        return
    for attr in ("meshdir", "texturedir"):
        current = getattr(spec, attr, "") or ""
        if os.path.isabs(current):
            continue
        if attr == "meshdir" and not (len(spec.meshes) or len(spec.hfields)):
            continue
        if attr == "texturedir" and not len(spec.textures):
            continue
        setattr(spec, attr, os.path.relpath(in_dir / current, out_dir) + os.sep)
