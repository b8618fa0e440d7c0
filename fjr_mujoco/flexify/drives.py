"""Drive values per joint (stiffness K, rotor inertia J, motor damping, torque rating) from numbers, mappings or a
robots.toml table."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np

from fjr_mujoco.errors import ModelError
from fjr_mujoco.resources import shipped

ParamLike = float | Mapping[str, float]


def per_joint(
    value: ParamLike, label: str, names: list[str], unit: str, *, strictly_positive: bool, rigid: list[str] = ()
) -> dict[str, float]:
    """Per-joint values for ``names``; dict entries for joints left rigid (``rigid``) are ignored."""
    bound = "> 0" if strictly_positive else ">= 0"
    if isinstance(value, (list, tuple, np.ndarray)):
        vals = list(value)
        if len(vals) != len(names):
            raise ModelError(f"flexify: {label}: {len(vals)} values for {len(names)} flexible joints "
                             f"({', '.join(names)})")
        value = dict(zip(names, vals, strict=True))
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(names) - set(rigid))
        if unknown:
            raise ModelError(
                f"flexify: {label} names joint(s) {unknown} that are not being made flexible; "
                f"expected keys among {names}"
            )
        missing = [n for n in names if n not in value]
        if missing:
            raise ModelError(f"flexify: {label} has no value for joint(s) {missing}")
        raw = {n: value[n] for n in names}
    else:
        raw = {n: value for n in names}
    out: dict[str, float] = {}
    for n, v in raw.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ModelError(f"flexify: {label} for joint '{n}' must be a number [{unit}], got {v!r}")
        v = float(v)
        if not math.isfinite(v) or (v <= 0.0 if strictly_positive else v < 0.0):
            raise ModelError(f"flexify: {label} for joint '{n}' must be finite and {bound} [{unit}], got {v!r}")
        out[n] = v
    return out


def torque_limits(rigid: mujoco.MjModel, names: list[str], given, rigid_names: list[str],
                   notes: list[str]) -> dict[str, float]:
    """Rated motor torque [N m] per flexible joint (inf: none); see build_flexible's ``torque_limit``."""
    if isinstance(given, str):
        if given != "none":
            raise ModelError(f"flexify: torque_limit must be numbers [N m] or 'none', got '{given}'")
        return dict.fromkeys(names, math.inf)
    if given is not None:
        return per_joint(given, "torque_limit", names, "N m", strictly_positive=True, rigid=rigid_names)
    out: dict[str, float] = {}
    for n in names:
        jid = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_JOINT, n)
        lim = math.inf
        if rigid.jnt_actfrclimited[jid]:
            lo, hi = rigid.jnt_actfrcrange[jid]
            lim = float(min(-lo, hi))
        for a in range(rigid.nu):
            if (rigid.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and rigid.actuator_trnid[a, 0] == jid
                    and rigid.actuator_forcelimited[a]):
                lo, hi = rigid.actuator_forcerange[a]
                lim = min(lim, float(abs(rigid.actuator_gear[a, 0]) * min(-lo, hi)))
        out[n] = lim if lim > 0 else math.inf
    missing = [n for n in names if math.isinf(out[n])]
    if missing:
        notes.append(f"note: the input gives no torque limit (URDF <limit effort=...>, MJCF actuatorfrcrange or "
                     f"actuator forcerange) for {', '.join(missing)}: their motors are unlimited (--torque-limit "
                     "sets a rating)")
    return out


#: Sourced drive values per robot (``fjr flexify --robot NAME``), in the repository's examples folder.
ROBOTS_TOML = shipped("examples") / "robots.toml"


DRIVE_KEYS = ("stiffness", "rotor_inertia", "motor_damping", "joints", "exclude", "home", "timestep", "control_rate",
              "torque_limit", "urdf",
              "sources")


def load_drives(path: str | os.PathLike[str], robot: str | None = None) -> dict:
    """Drive values from a TOML file: its top level, or the table ``robot`` (``examples/robots.toml`` style).

    Keys: ``stiffness``, ``rotor_inertia``, ``motor_damping`` (a number, or a table joint -> value), ``joints``,
    ``exclude`` (lists of names or patterns), ``home`` (table joint -> rad), ``timestep`` [s], ``control_rate``
    [Hz] (the arm's published rate), ``torque_limit`` (a number or table joint -> N m), ``urdf`` (a path
    or ``package://`` URI of the rigid arm), ``sources`` (text written into the output's header). Unknown keys are
    refused with ConfigError naming the file and the valid keys."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    from fjr_mujoco.errors import ConfigError

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"drive file '{path}' does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"drive file '{path}' is not valid TOML: {exc}") from None
    if robot is not None:
        robots = sorted(k for k, v in data.items() if isinstance(v, dict))
        if robot not in data or not isinstance(data[robot], dict):
            raise ConfigError(f"robot '{robot}' is not in '{path}'; robots there: {', '.join(robots) or '(none)'}")
        data = data[robot]
    unknown = sorted(set(data) - set(DRIVE_KEYS))
    if unknown:
        raise ConfigError(f"drive file '{path}'{f' [{robot}]' if robot else ''}: unknown key(s) {unknown}; valid "
                          f"keys: {', '.join(DRIVE_KEYS)}")
    return dict(data)
