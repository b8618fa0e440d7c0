"""Model perturbations: named physical parameters changed on a copy of the compiled model.

Parameter names are ``<joint>.<parameter>`` with ``<joint>`` a flexible joint of the robot:

==================== =========================================================== ==============
parameter            model field                                                 unit
==================== =========================================================== ==============
stiffness            ``tendon_stiffness`` of ``<joint>_spring`` (K)              N m/rad
rotor_inertia        ``dof_armature`` of ``<joint>_rotor`` (J or B of eq. 2)     kg m^2
motor_damping        ``dof_damping`` of ``<joint>_rotor``                        N m s/rad
link_damping         ``dof_damping`` of ``<joint>`` (viscous link friction)      N m s/rad
link_friction        ``dof_frictionloss`` of ``<joint>`` (Coulomb link friction) N m
link_mass_scale      factor on ``body_mass`` and ``body_inertia`` of the link    -
                     body of ``<joint>`` (scales M(q) and gravity alike)
==================== =========================================================== ==============
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import mujoco
import numpy as np

from fjr_mujoco.errors import ConfigError
from fjr_mujoco.robot import RobotModel

PARAMETERS: dict[str, str] = {
    "stiffness": "N m/rad",
    "rotor_inertia": "kg m^2",
    "motor_damping": "N m s/rad",
    "link_damping": "N m s/rad",
    "link_friction": "N m",
    "link_mass_scale": "-",
}
_POSITIVE = {"stiffness", "rotor_inertia", "link_mass_scale"}


def split_name(robot: RobotModel, name: str) -> tuple[int, str]:
    """'<joint>.<parameter>' -> (joint index, parameter), with a helpful error."""
    joint, _, param = name.rpartition(".")
    if joint not in robot.joint_names:
        raise ConfigError(f"perturbation '{name}': unknown joint '{joint}'; joints of {robot.source}: "
                          f"{', '.join(robot.joint_names)}")
    if param not in PARAMETERS:
        raise ConfigError(f"perturbation '{name}': unknown parameter '{param}'; choose one of "
                          f"{', '.join(PARAMETERS)}")
    return robot.joint_names.index(joint), param


def apply_changes(robot: RobotModel, changes: Mapping[str, float]) -> RobotModel:
    """A copy of ``robot`` with the named parameters set to the given values (the original is untouched)."""
    m = copy.deepcopy(robot.model)
    for name, value in changes.items():
        i, param = split_name(robot, name)
        v = float(value)
        if not np.isfinite(v):
            raise ConfigError(f"perturbation '{name}': value must be finite, got {value!r}")
        if param in _POSITIVE and not v > 0:
            raise ConfigError(f"perturbation '{name}': value must be > 0, got {v}")
        if param not in _POSITIVE and v < 0:
            raise ConfigError(f"perturbation '{name}': value must be >= 0, got {v}")
        if param == "stiffness":
            m.tendon_stiffness[robot.tendon_id[i]] = v
        elif param == "rotor_inertia":
            m.dof_armature[robot.rotor_dof[i]] = v
        elif param == "motor_damping":
            m.dof_damping[robot.rotor_dof[i]] = v
        elif param == "link_damping":
            m.dof_damping[robot.link_dof[i]] = v
        elif param == "link_friction":
            m.dof_frictionloss[robot.link_dof[i]] = v
        elif param == "link_mass_scale":
            b = robot.link_body[i]
            m.body_mass[b] *= v
            m.body_inertia[b] *= v
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return robot.with_model(m)
