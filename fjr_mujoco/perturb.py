"""Model perturbations: named physical parameters changed on a copy of the compiled model, and disturbances.

Parameter names are ``<joint>.<parameter>`` with ``<joint>`` a flexible joint of the robot, or
``payload.<parameter>`` for a point payload on the last link.

Model parameters (:func:`apply_changes`):

==================== =========================================================== ==============
parameter            model field                                                 unit
==================== =========================================================== ==============
stiffness            ``tendon_stiffness`` of ``<joint>_spring`` (K)              N m/rad
stiffness_quadratic  ``tendon_stiffnesspoly[0]`` of the spring: k2 of the        N m/rad^2
                     polynomial spring K x + k2 x^2 + k3 x^3 (x = q1 - q2)
stiffness_cubic      ``tendon_stiffnesspoly[1]``: k3, a hardening gear (k3 > 0)  N m/rad^3
rotor_friction       ``dof_frictionloss`` of ``<joint>_rotor`` (Coulomb          N m
                     friction of the motor and gear)
torque_limit         ``actuator_forcerange`` = (-v, v) of ``<joint>_motor``,     N m
                     ``forcelimited`` on (``ctrllimited`` off): the motor's
                     rating, which MuJoCo clamps the applied torque to
rotor_inertia        ``dof_armature`` of ``<joint>_rotor`` (J or B of eq. 2)     kg m^2
motor_damping        ``dof_damping`` of ``<joint>_rotor``                        N m s/rad
link_damping         ``dof_damping`` of ``<joint>`` (viscous link friction)      N m s/rad
link_friction        ``dof_frictionloss`` of ``<joint>`` (Coulomb link friction) N m
link_mass_scale      factor on ``body_mass`` and ``body_inertia`` of the link    -
                     body of ``<joint>`` (scales M(q) and gravity alike)
link_mass            ``body_mass`` of the link body (inertia about the COM kept) kg
link_inertia_scale   factor on ``body_inertia`` (about the COM) of the link body -
com_x, com_y, com_z  offset added to ``body_ipos`` of the link body (body frame) m
actuator_delay       ``actuator_delay`` of ``<joint>_motor``: MuJoCo applies its   s
                     command this late; the model must carry a history buffer
                     that holds it (``RunSpec.drive.delay_buffer``, which a
                     sweep sizes for its spec's largest delay)
rotor_body_inertia   the rotor as a real body: ``dof_armature`` of the rotor set  kg m^2
                     to 0 and the rotor body given inertia J about its axis and
                     J/2 about the two transverse axes (a disc)
payload.mass         point mass added to the last link body                      kg
payload.x, .y, .z    its position in the last link's body frame (default: the    m
                     link's centre of mass after the com_* offsets)
==================== =========================================================== ==============

The payload changes ``body_mass``, ``body_ipos``, ``body_inertia`` and (if the principal axes turn)
``body_iquat`` of the last link consistently: new mass m + mp, new COM the weighted mean, new inertia about the
new COM by the parallel-axis theorem, re-diagonalised.

``rotor_body_inertia`` is an unmodelled effect of the reduced model: a rotor with real inertia adds its
transverse inertia to the body it is mounted on and couples its spin to that body's motion (the off-diagonal
S(q) term and the gyroscopic torques of Spong's full model, which the reduced model drops). MuJoCo computes the
composite inertias, the mass matrix and the Coriolis/gyroscopic bias from ``body_mass``/``body_inertia``/
``body_ipos``/``body_iquat`` at every step (``mj_comPos``, ``mj_crb``, ``mj_rne``), so editing these compiled
fields and re-running ``mj_setConst`` (which recomputes the derived constants such as ``body_subtreemass`` and
``dof_invweight0``) gives the same model as re-compiling an edited ``MjSpec``; ``tests/test_perturb.py`` checks
the mass matrix and bias forces of both against each other.

Disturbance parameters (:func:`make_disturbance`), per joint, entering like the paper's f1, f2 (left-hand side
of eqs. 1-2), each a sum of the forms whose coefficients are given:

    f1 = f1_cos cos q1 + f1_bias + f1_sin_amp sin(f1_sin_omega t + f1_sin_phase)     [N m]
    f2 = f2_cos cos q2 + f2_bias + f2_sin_amp sin(f2_sin_omega t + f2_sin_phase)     [N m]

(the paper's case b is f1_cos = f2_cos = -0.5).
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
    "stiffness_quadratic": "N m/rad^2",
    "stiffness_cubic": "N m/rad^3",
    "rotor_friction": "N m",
    "torque_limit": "N m",
    "rotor_inertia": "kg m^2",
    "motor_damping": "N m s/rad",
    "link_damping": "N m s/rad",
    "link_friction": "N m",
    "link_mass_scale": "-",
    "link_mass": "kg",
    "link_inertia_scale": "-",
    "com_x": "m",
    "com_y": "m",
    "com_z": "m",
    "rotor_body_inertia": "kg m^2",
    "actuator_delay": "s",
}
PAYLOAD_PARAMETERS: dict[str, str] = {"mass": "kg", "x": "m", "y": "m", "z": "m"}
DISTURBANCE_PARAMETERS: dict[str, str] = {
    f"{f}_{form}": unit for f in ("f1", "f2") for form, unit in
    (("cos", "N m"), ("bias", "N m"), ("sin_amp", "N m"), ("sin_omega", "rad/s"), ("sin_phase", "rad"))
}
_POSITIVE = {"stiffness", "torque_limit", "rotor_inertia", "link_mass_scale", "link_mass", "link_inertia_scale",
             "rotor_body_inertia"}
_SIGNED = {"com_x", "com_y", "com_z", "stiffness_quadratic", "stiffness_cubic"}
#: Fields ``mj_setConst`` recomputes from the primary ones (they may change with any inertial change).
DERIVED_FIELDS = frozenset({
    "actuator_acc0", "actuator_length0", "body_invweight0", "body_subtreemass", "cam_poscom0", "cam_pos0",
    "cam_mat0", "dof_M0", "dof_invweight0", "dof_length", "light_poscom0", "light_pos0", "light_dir0",
    "tendon_invweight0", "tendon_length0", "stat.meaninertia", "stat.meanmass", "stat.meansize",
    "stat.extent", "stat.center",
})
#: Primary fields each parameter writes (``tests/test_perturb.py`` checks nothing else changes).
FIELDS: dict[str, frozenset[str]] = {
    "stiffness": frozenset({"tendon_stiffness"}),
    "stiffness_quadratic": frozenset({"tendon_stiffnesspoly"}),
    "stiffness_cubic": frozenset({"tendon_stiffnesspoly"}),
    "rotor_friction": frozenset({"dof_frictionloss"}),
    "torque_limit": frozenset({"actuator_forcerange", "actuator_forcelimited", "actuator_ctrllimited"}),
    "rotor_inertia": frozenset({"dof_armature"}),
    "motor_damping": frozenset({"dof_damping"}),
    "link_damping": frozenset({"dof_damping"}),
    "link_friction": frozenset({"dof_frictionloss"}),
    "link_mass_scale": frozenset({"body_mass", "body_inertia"}),
    "link_mass": frozenset({"body_mass"}),
    "link_inertia_scale": frozenset({"body_inertia"}),
    "com_x": frozenset({"body_ipos"}), "com_y": frozenset({"body_ipos"}), "com_z": frozenset({"body_ipos"}),
    "rotor_body_inertia": frozenset({"dof_armature", "body_inertia", "body_iquat"}),
    "actuator_delay": frozenset({"actuator_delay"}),
    "payload.mass": frozenset({"body_mass", "body_ipos", "body_inertia", "body_iquat"}),
}


def split_name(robot: RobotModel, name: str) -> tuple[int, str]:
    """'<joint>.<parameter>' -> (joint index, parameter); 'payload.<p>' -> (last joint, 'payload.<p>')."""
    joint, _, param = name.rpartition(".")
    if joint == "payload":
        if param not in PAYLOAD_PARAMETERS:
            raise ConfigError(f"perturbation '{name}': unknown payload parameter '{param}'; choose one of "
                              f"{', '.join(PAYLOAD_PARAMETERS)}")
        return robot.n - 1, name
    if joint not in robot.joint_names:
        raise ConfigError(f"perturbation '{name}': unknown joint '{joint}'; joints of {robot.source}: "
                          f"{', '.join(robot.joint_names)} (or 'payload')")
    if param not in PARAMETERS and param not in DISTURBANCE_PARAMETERS:
        raise ConfigError(f"perturbation '{name}': unknown parameter '{param}'; choose one of "
                          f"{', '.join([*PARAMETERS, *DISTURBANCE_PARAMETERS])}")
    return robot.joint_names.index(joint), param


def is_model_parameter(name: str) -> bool:
    joint, _, param = name.rpartition(".")
    return joint == "payload" or param in PARAMETERS


def nominal_value(robot: RobotModel, name: str) -> float:
    """The unperturbed value of a model or disturbance parameter (what ``uniform_rel`` etc. are relative to)."""
    i, param = split_name(robot, name)
    m = robot.model
    b = int(robot.link_body[i])
    if param == "stiffness":
        return float(m.tendon_stiffness[robot.tendon_id[i]])
    if param in ("stiffness_quadratic", "stiffness_cubic"):
        return float(m.tendon_stiffnesspoly[robot.tendon_id[i], int(param == "stiffness_cubic")])
    if param == "rotor_friction":
        return float(m.dof_frictionloss[robot.rotor_dof[i]])
    if param == "torque_limit":
        return float(robot.torque_limit[i])
    if param == "rotor_inertia":
        return float(m.dof_armature[robot.rotor_dof[i]])
    if param == "rotor_body_inertia":
        return float(robot.rotor_inertia[i])
    if param == "actuator_delay":
        return float(m.actuator_delay[robot.actuator_id[i]])
    if param == "motor_damping":
        return float(m.dof_damping[robot.rotor_dof[i]])
    if param == "link_damping":
        return float(m.dof_damping[robot.link_dof[i]])
    if param == "link_friction":
        return float(m.dof_frictionloss[robot.link_dof[i]])
    if param == "link_mass":
        return float(m.body_mass[b])
    if param in ("link_mass_scale", "link_inertia_scale"):
        return 1.0
    if param == "payload.x" or param == "payload.y" or param == "payload.z":
        return float(m.body_ipos[b]["xyz".index(param[-1])])
    return 0.0  # com offsets, payload mass, disturbances


def _check_value(name: str, param: str, v: float) -> None:
    if not np.isfinite(v):
        raise ConfigError(f"perturbation '{name}': value must be finite, got {v!r}")
    if param in _POSITIVE and not v > 0:
        raise ConfigError(f"perturbation '{name}': value must be > 0, got {v}")
    if param not in _POSITIVE and param not in _SIGNED and param not in ("payload.x", "payload.y", "payload.z") \
            and param not in DISTURBANCE_PARAMETERS and v < 0:
        raise ConfigError(f"perturbation '{name}': value must be >= 0, got {v}")


def _tensor(m: mujoco.MjModel, b: int) -> np.ndarray:
    """(3, 3) inertia tensor of body b about its COM, in the body frame."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    return R @ np.diag(m.body_inertia[b]) @ R.T


def _set_tensor(m: mujoco.MjModel, b: int, inertia: np.ndarray) -> None:
    """Write a body-frame inertia tensor as principal inertias + ``body_iquat`` (kept if already principal)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    local = R.T @ inertia @ R
    off = local - np.diag(np.diag(local))
    if np.max(np.abs(off)) <= 1e-12 * max(np.trace(local), 1e-300):
        m.body_inertia[b] = np.diag(local)
        return
    vals, vecs = np.linalg.eigh(inertia)
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] *= -1
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, vecs.ravel())
    m.body_inertia[b] = vals
    m.body_iquat[b] = q


#: The MjModel fields :func:`apply_changes` writes (the constants ``mj_setConst`` derives from them are recomputed
#: after every change); :func:`reset_changes` restores exactly these. tests/test_sweep_store.py checks that a
#: reused model equals a fresh copy on every field after any sequence of changes.
CHANGED_FIELDS = ("tendon_stiffness", "tendon_stiffnesspoly", "dof_frictionloss", "actuator_ctrllimited",
                  "actuator_forcelimited", "actuator_forcerange", "dof_armature", "dof_damping", "body_mass",
                  "body_inertia", "body_ipos", "body_iquat", "actuator_delay")


def reset_changes(robot: RobotModel, into: mujoco.MjModel) -> None:
    """Restore in ``into`` (a copy of ``robot.model``, possibly changed by :func:`apply_changes`) the nominal
    values of every field :func:`apply_changes` writes."""
    for name in CHANGED_FIELDS:
        np.copyto(getattr(into, name), getattr(robot.model, name))


def apply_changes(robot: RobotModel, changes: Mapping[str, float], *,
                  into: mujoco.MjModel | None = None) -> RobotModel:
    """A copy of ``robot`` with the named model parameters set to the given values (the original is untouched).

    Changes are applied in a fixed order whatever the order of ``changes``: per-joint drive and link parameters,
    then the rotor bodies, then the payload. The result is checked for physical validity (positive masses,
    principal inertias positive and satisfying the triangle inequality, positive K and rotor inertia);
    a violation raises :class:`ConfigError` naming the parameters involved and their values.

    ``into``: a model of the same structure to write into instead of a fresh copy (a sweep worker reuses a few,
    saving the copy of the whole model, its textures included, per sample); it is reset to ``robot``'s values
    first (:func:`reset_changes`), its time step is kept, and the result equals a fresh copy's on every field
    but the time step.
    """
    if into is None:
        m = copy.deepcopy(robot.model)
    else:
        m = into
        reset_changes(robot, m)
    parsed = []
    for name, value in changes.items():
        i, param = split_name(robot, name)
        if param in DISTURBANCE_PARAMETERS:
            raise ConfigError(f"perturbation '{name}' is a disturbance; use make_disturbance()")
        v = float(value)
        _check_value(name, param, v)
        parsed.append((name, i, param, v))
    touched: dict[int, list[str]] = {}  # body -> names that changed it
    vals = {name: v for name, _, _, v in parsed}
    for name, i, param, v in sorted(parsed, key=lambda p: (p[2] == "rotor_body_inertia", p[2].startswith("payload"),
                                                           p[1], p[2])):
        b = int(robot.link_body[i])
        if param == "stiffness":
            m.tendon_stiffness[robot.tendon_id[i]] = v
        elif param in ("stiffness_quadratic", "stiffness_cubic"):
            m.tendon_stiffnesspoly[robot.tendon_id[i], int(param == "stiffness_cubic")] = v
        elif param == "rotor_friction":
            m.dof_frictionloss[robot.rotor_dof[i]] = v
        elif param == "torque_limit":
            a = robot.actuator_id[i]
            m.actuator_ctrllimited[a] = 0  # the rating is the force range alone (no second clamp on ctrl)
            m.actuator_forcelimited[a] = 1
            m.actuator_forcerange[a] = (-v, v)
        elif param == "actuator_delay":
            a = int(robot.actuator_id[i])
            dt = float(m.opt.timestep)
            room = (int(m.actuator_history[a, 0]) - 2) * dt  # robot.with_actuator_delay's buffer: delay / dt + 2
            if v > 0 and not v <= room * (1 + 1e-9):
                raise ConfigError(f"perturbation '{name}' = {v:g} s: the motor's history buffer holds delays up "
                                  f"to {max(room, 0.0):g} s ({int(m.actuator_history[a, 0])} samples at dt = {dt:g} "
                                  "s); a run sizes it with delay_buffer (a sweep: for its spec's largest delay)")
            m.actuator_delay[a] = v
        elif param == "rotor_inertia":
            if f"{robot.joint_names[i]}.rotor_body_inertia" in vals:
                raise ConfigError(f"perturbation '{name}': cannot be combined with "
                                  f"'{robot.joint_names[i]}.rotor_body_inertia' (which moves the rotor inertia "
                                  f"from armature to the rotor body)")
            m.dof_armature[robot.rotor_dof[i]] = v
        elif param == "motor_damping":
            m.dof_damping[robot.rotor_dof[i]] = v
        elif param == "link_damping":
            m.dof_damping[robot.link_dof[i]] = v
        elif param == "link_friction":
            m.dof_frictionloss[robot.link_dof[i]] = v
        elif param == "link_mass_scale":
            m.body_mass[b] *= v
            m.body_inertia[b] *= v
        elif param == "link_mass":
            m.body_mass[b] = v
        elif param == "link_inertia_scale":
            m.body_inertia[b] *= v
        elif param in ("com_x", "com_y", "com_z"):
            m.body_ipos[b, "xyz".index(param[-1])] += v
        elif param == "rotor_body_inertia":
            dof = int(robot.rotor_dof[i])
            rb = int(m.dof_bodyid[dof])
            axis = np.asarray(m.jnt_axis[m.dof_jntid[dof]], dtype=float)
            axis = axis / np.linalg.norm(axis)
            m.dof_armature[dof] = 0.0
            _set_tensor(m, rb, v * np.outer(axis, axis) + 0.5 * v * (np.eye(3) - np.outer(axis, axis)))
            b = rb
        elif param == "payload.mass":
            if v == 0:
                continue
            p = np.array([vals.get(f"payload.{c}", m.body_ipos[b, k]) for k, c in enumerate("xyz")])
            m0, c0 = float(m.body_mass[b]), m.body_ipos[b].copy()
            mt = m0 + v
            c = (m0 * c0 + v * p) / mt

            def shift(mass, r):
                return mass * (float(r @ r) * np.eye(3) - np.outer(r, r))

            _set_tensor(m, b, _tensor(m, b) + shift(m0, c0 - c) + shift(v, p - c))
            m.body_mass[b] = mt
            m.body_ipos[b] = c
        elif param in ("payload.x", "payload.y", "payload.z"):
            if "payload.mass" not in vals:
                raise ConfigError(f"perturbation '{name}': a payload position needs 'payload.mass'")
            continue
        touched.setdefault(b, []).append(name)
    _validate(robot, m, touched, vals)
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return robot.with_model(m)


def _validate(robot: RobotModel, m: mujoco.MjModel, touched: dict[int, list[str]], vals: dict) -> None:
    def who(names):
        return ", ".join(f"'{nm}' = {vals[nm]!r}" for nm in names)

    for b, names in touched.items():
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}"
        I = np.sort(m.body_inertia[b])
        if not m.body_mass[b] > 0:
            raise ConfigError(f"perturbation {who(names)}: body '{bname}' mass {m.body_mass[b]:.6g} kg is not > 0")
        if not (np.all(np.isfinite(I)) and I[0] > 0):
            raise ConfigError(f"perturbation {who(names)}: body '{bname}' principal inertias {I.tolist()} "
                              f"are not all > 0")
        if I[0] + I[1] < I[2] * (1 - 1e-10):  # relative tolerance for round-off of the eigen-decomposition
            raise ConfigError(f"perturbation {who(names)}: body '{bname}' principal inertias {I.tolist()} violate "
                              f"the triangle inequality (I1 + I2 >= I3)")
    K = m.tendon_stiffness[robot.tendon_id]
    if np.any(~(K > 0)):
        raise ConfigError(f"perturbed model: stiffness K = {K.tolist()} must be > 0")


def make_disturbance(robot: RobotModel, values: Mapping[str, float]):
    """A :class:`~fjr_mujoco.simulate.Disturbance` from '<joint>.f1_cos' etc. (None if all coefficients are 0)."""
    from fjr_mujoco.simulate import Disturbance

    n = robot.n
    coef = {p: np.zeros(n) for p in DISTURBANCE_PARAMETERS}
    for name, value in values.items():
        i, param = split_name(robot, name)
        if param not in DISTURBANCE_PARAMETERS:
            continue
        v = float(value)
        _check_value(name, param, v)
        coef[param][i] = v
    from fjr_mujoco.simulate import TorqueTerms

    fns = []
    desc = []
    for f in ("f1", "f2"):
        a, c = coef[f"{f}_cos"], coef[f"{f}_bias"]
        s, w, ph = coef[f"{f}_sin_amp"], coef[f"{f}_sin_omega"], coef[f"{f}_sin_phase"]
        if not (np.any(a) or np.any(c) or np.any(s)):
            fns.append(None)
            continue
        desc.append(f"{f} = {a.tolist()} cos q + {c.tolist()} + {s.tolist()} sin({w.tolist()} t + {ph.tolist()})")
        fns.append(TorqueTerms(a, c, s, w, ph))
    if fns[0] is None and fns[1] is None:
        return None
    return Disturbance(f1=fns[0], f2=fns[1], description="; ".join(desc) + " [N m]")
