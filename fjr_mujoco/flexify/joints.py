"""Which joints of a rigid arm become flexible (names or glob patterns; grippers, fingers, hands and non-hinge joints
stay rigid) and how the others are welded."""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable
from pathlib import Path

import mujoco

from fjr_mujoco.errors import ModelError

#: Hinges whose (lower-cased) name matches one of these stay rigid unless ``joints`` names them.
DEFAULT_RIGID_PATTERNS = ("*finger*", "*gripper*", "*hand*")


JOINT_TYPE_NAMES = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}


def all_joint_names(model: mujoco.MjModel) -> list[str]:
    return [model.joint(i).name for i in range(model.njnt)]


def is_pattern(text: str) -> bool:
    return any(c in text for c in "*?[")


def select_joints(
    model: mujoco.MjModel, path: Path, joints: Iterable[str] | None, exclude: tuple[str, ...]
) -> tuple[list[str], list[tuple[str, str]]]:
    """(flexible joints in model order, [(joint left rigid, why)])."""
    all_names = all_joint_names(model)
    types = {model.joint(i).name: mujoco.mjtJoint(int(model.jnt_type[i])) for i in range(model.njnt)}
    hinges = [n for n in all_names if types[n] == mujoco.mjtJoint.mjJNT_HINGE]
    if any(not n for n in all_names):
        raise ModelError(f"flexify: '{path}' has an unnamed joint; name every joint")
    if isinstance(joints, str):
        raise ModelError(f"flexify: joints must be a list of joint names or patterns, got the string '{joints}'")
    if isinstance(exclude, str):
        raise ModelError(f"flexify: exclude must be a list of joint names or patterns, got the string '{exclude}'")
    why: dict[str, str] = {}
    for n in all_names:
        if types[n] != mujoco.mjtJoint.mjJNT_HINGE:
            why[n] = f"a {JOINT_TYPE_NAMES[types[n]]} joint (only hinges can be flexible)"
    if joints is None:
        chosen = []
        for n in hinges:
            pat = next((p for p in DEFAULT_RIGID_PATTERNS if fnmatch.fnmatchcase(n.lower(), p)), None)
            if pat is None:
                chosen.append(n)
            else:
                why[n] = f"name matches '{pat}' (a gripper/finger/hand joint; name it in --joints to make it flexible)"
    else:
        items = list(joints)
        if not items:
            raise ModelError("flexify: joints is empty; pass None for every hinge joint or a list of names")
        seen: set[str] = set()
        picked: set[str] = set()
        for n in items:
            if not isinstance(n, str):
                raise ModelError(f"flexify: joints must be names or patterns (strings), got {n!r}")
            if n in seen:
                raise ModelError(f"flexify: joint '{n}' is listed twice in joints")
            seen.add(n)
            if is_pattern(n):
                hits = [h for h in all_names if fnmatch.fnmatchcase(h, n)]
                if not hits:
                    raise ModelError(f"flexify: joints pattern '{n}' matches no joint of '{path}'; joints are: "
                                     f"{', '.join(all_names)}")
                picked.update(h for h in hits if types[h] == mujoco.mjtJoint.mjJNT_HINGE)
                continue
            if n not in types:
                raise ModelError(
                    f"flexify: '{path}' has no joint named {n!r}; hinge joints are: {', '.join(hinges) or 'none'}"
                )
            if types[n] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ModelError(
                    f"flexify: joint '{n}' in '{path}' is a {JOINT_TYPE_NAMES[types[n]]} joint; "
                    "only hinge joints can be made flexible"
                )
            picked.add(n)
        chosen = [h for h in hinges if h in picked]
        for h in hinges:
            if h not in picked:
                why[h] = "not chosen by --joints"
    for p in exclude:
        if not isinstance(p, str):
            raise ModelError(f"flexify: exclude must be names or patterns (strings), got {p!r}")
        hits = [h for h in all_names if fnmatch.fnmatchcase(h, p)]
        if not hits:
            raise ModelError(f"flexify: exclude '{p}' matches no joint of '{path}'; joints are: {', '.join(all_names)}")
        for h in hits:
            if h in chosen:
                chosen.remove(h)
                why[h] = f"excluded by '{p}'"
    if not chosen:
        raise ModelError(f"flexify: no hinge joint of '{path}' is left to make flexible (hinges: "
                         f"{', '.join(hinges) or 'none'}; left rigid: {', '.join(why) or 'none'})")
    for n in chosen:
        body = model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
        if model.body_jntnum[body] != 1:
            raise ModelError(
                f"flexify: joint '{n}' shares body '{model.body(body).name}' with "
                f"{model.body_jntnum[body] - 1} other joint(s); a flexible hinge must be its body's only joint"
            )
    return chosen, [(n, why[n]) for n in all_names if n in why]


def check_free_names(spec: mujoco.MjSpec, names: list[str], path: Path) -> None:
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
                    raise ModelError(
                        f"flexify: '{path}' already has a {kind} named '{w}', which flexify must create for "
                        f"joint '{n}'; is the model already flexible?"
                    )


# ---------------------------------------------------------------------------------------------------- building


def weld(spec: mujoco.MjSpec, name: str, path: Path) -> None:
    """Remove joint ``name`` (its body stays at its qpos0 pose) and what refers to it: actuators, sensors,
    joint equality constraints. A tendon through it is refused (the tendon's length would change meaning)."""
    for t in spec.tendons:
        for w in t.path if hasattr(t, "path") else []:
            if getattr(w, "target", None) == name:
                raise ModelError(f"flexify: joint '{name}' of '{path}' is to be left rigid but tendon '{t.name}' "
                                 "wraps it; make it flexible or remove the tendon")
    for act in list(spec.actuators):
        if act.target == name:
            spec.delete(act)
    for sen in list(spec.sensors):
        if sen.objtype == mujoco.mjtObj.mjOBJ_JOINT and sen.objname == name:
            spec.delete(sen)
    for eq in list(spec.equalities):
        if eq.type == mujoco.mjtEq.mjEQ_JOINT and name in (eq.name1, eq.name2):
            spec.delete(eq)
    spec.delete(spec.joint(name))
