"""Perturbations change exactly the intended model fields, keep the model physical, and refuse bad values."""

import copy
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nonideal import NonIdeal, NonIdealController
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.perturb import DERIVED_FIELDS, FIELDS, PARAMETERS, apply_changes, make_disturbance
from fjr_mujoco.reference import RefSample
from fjr_mujoco.robot import robot_from_xml_string

sys.path.insert(0, str(Path(__file__).parent))
from two_link_inline import TWO_LINK_XML  # noqa: E402


@pytest.fixture(scope="module")
def robot():
    return robot_from_xml_string(TWO_LINK_XML)


def _fields(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for obj, prefix in ((m, ""), (m.opt, "opt."), (m.stat, "stat.")):
        for nm in dir(obj):
            if nm.startswith("_"):
                continue
            try:
                v = getattr(obj, nm)
            except Exception:  # some properties raise on access; they are not model arrays
                continue
            if isinstance(v, (np.ndarray, float, int)) and not isinstance(v, bool):
                out[prefix + nm] = np.array(v, copy=True)
    return out


# a value for each parameter that differs from the nominal of the inline model
VALUES = {"stiffness": 7.0, "rotor_inertia": 0.7, "motor_damping": 3.0, "link_damping": 0.2, "link_friction": 0.1,
          "link_mass_scale": 1.3, "link_mass": 0.8, "link_inertia_scale": 1.2, "com_x": 0.01, "com_y": 0.02,
          "com_z": -0.03, "rotor_body_inertia": 0.9, "stiffness_quadratic": 0.5, "stiffness_cubic": 40.0,
          "rotor_friction": 0.05, "torque_limit": 3.0, "actuator_delay": 0.002}
OPTIONAL = {"body_iquat", "actuator_ctrllimited"}  # may stay: a still-principal tensor, a ctrllimited already off


def _with_history(nsample: int):
    """The inline model with a history buffer of ``nsample`` samples on every motor (what
    RobotModel.with_actuator_delay compiles for a delay buffer), built with MjSpec."""
    spec = mujoco.MjSpec.from_string(TWO_LINK_XML)
    for act in spec.actuators:
        act.nsample = nsample
    return robot_from_xml_string(spec.to_xml())


@pytest.mark.parametrize("param", [*PARAMETERS, "payload.mass"])
def test_only_intended_fields_change(robot, param):
    if param == "actuator_delay":  # needs a history buffer that holds it: 2 ms at dt 1 ms, 4 samples
        robot = _with_history(4)
    name = "payload.mass" if param == "payload.mass" else f"joint2.{param}"
    changes = {name: 0.2} if param == "payload.mass" else {name: VALUES[param]}
    if param == "payload.mass":
        changes["payload.x"] = 0.05  # off the COM, so the COM and inertia must move too
    before = _fields(robot.model)
    after = _fields(apply_changes(robot, changes).model)
    changed = {k for k in before if not np.array_equal(before[k], after[k], equal_nan=True)}
    primary = changed - DERIVED_FIELDS
    # body_iquat may stay when the new tensor is still principal in the old frame
    assert primary <= FIELDS[param] and primary >= FIELDS[param] - OPTIONAL, (param, sorted(changed))
    assert _fields(robot.model).keys() == before.keys()  # the original is untouched
    assert all(np.array_equal(before[k], v, equal_nan=True) for k, v in _fields(robot.model).items())


def test_payload_parallel_axis(robot):
    """A point mass mp at p on link2 adds mp * J_p^T J_p to M(q) and mp g to the gravity load (to round-off)."""
    mp, p = 0.3, np.array([0.04, 0.0, -0.45])
    pert = apply_changes(robot, {"payload.mass": mp, "payload.x": p[0], "payload.y": p[1], "payload.z": p[2]})
    q = np.array([0.3, -0.7])
    m0, m1 = robot.model, pert.model
    d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
    for m, d in ((m0, d0), (m1, d1)):
        d.qpos[robot.link_qpos] = q
        mujoco.mj_forward(m, d)
    b = int(robot.link_body[1])
    # point jacobian of the payload (world position from the link frame)
    pw = d0.xpos[b] + d0.xmat[b].reshape(3, 3) @ p
    jp = np.zeros((3, m0.nv))
    mujoco.mj_jac(m0, d0, jp, None, pw, b)
    M0, M1 = np.zeros((m0.nv, m0.nv)), np.zeros((m0.nv, m0.nv))
    mujoco.mj_fullM(m0, d0, M0)
    mujoco.mj_fullM(m1, d1, M1)
    # 1e-12: the re-diagonalised inertia is exact up to eigen-decomposition round-off on O(10) entries
    np.testing.assert_allclose(M1 - M0, mp * jp.T @ jp, atol=1e-12)
    grav = -mp * np.array(m0.opt.gravity) @ jp  # generalized gravity of the payload (qfrc_bias sign: +)
    np.testing.assert_allclose(d1.qfrc_bias - d0.qfrc_bias, grav, atol=1e-12)
    assert m1.body_subtreemass[0] == pytest.approx(m0.body_subtreemass[0] + mp, rel=1e-14)


def test_rotor_body_matches_mjspec(robot):
    """Compiled-field edit == MjSpec re-compile: same mass matrix and bias (gyroscopic/Coriolis) forces."""
    J = 0.9
    pert = apply_changes(robot, {"joint2.rotor_body_inertia": J})
    spec = mujoco.MjSpec.from_string(TWO_LINK_XML)
    spec.joint("joint2_rotor").armature = 0.0
    body = spec.body("joint2_rotor_body")
    body.inertia = [J / 2, J, J / 2]  # disc about its axis y
    ref = spec.compile()
    rng = np.random.default_rng(0)
    q, v = rng.uniform(-1, 1, ref.nq), rng.uniform(-2, 2, ref.nv)
    out = []
    for m in (pert.model, ref):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        out.append((M, d.qfrc_bias.copy()))
    np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-12)  # round-off only
    np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-12)
    # the rotor now couples into link1: M[link1, rotor2] = J (parallel axes), was 0 with armature
    assert out[0][0][robot.link_dof[0], robot.rotor_dof[1]] == pytest.approx(J, rel=1e-9)
    assert pert.rotor_inertia[1] == pytest.approx(J, rel=1e-6)  # + the 1e-9 of the original body


@pytest.mark.parametrize(("changes", "match"), [
    ({"joint1.link_mass_scale": -0.5}, r"joint1.link_mass_scale.*> 0, got -0.5"),
    ({"joint1.stiffness": 0.0}, r"joint1.stiffness.*> 0, got 0.0"),
    ({"joint1.link_damping": float("nan")}, r"joint1.link_damping.*finite, got nan"),
    ({"payload.mass": -0.1}, r"payload.mass.*>= 0, got -0.1"),
    ({"joint3.stiffness": 1.0}, r"unknown joint 'joint3'.*joint1, joint2"),
    ({"joint1.wobble": 1.0}, r"unknown parameter 'wobble'"),
    ({"joint1.rotor_inertia": 1.0, "joint1.rotor_body_inertia": 1.0}, r"cannot be combined"),
])
def test_invalid_changes_refused(robot, changes, match):
    with pytest.raises(ConfigError, match=match):
        apply_changes(robot, changes)


def test_triangle_inequality_refused(robot):
    m = copy.deepcopy(robot.model)
    m.body_inertia[robot.link_body[1]] = [0.1, 0.1, 1.0]  # a body no rigid mass distribution has
    bad = robot.with_model(m)
    with pytest.raises(ConfigError, match=r"'joint2.link_mass_scale' = 2.0.*triangle inequality"):
        apply_changes(bad, {"joint2.link_mass_scale": 2.0})


def test_disturbance_forms(robot):
    d = make_disturbance(robot, {"joint1.f1_cos": -0.5, "joint2.f1_bias": 0.2, "joint2.f2_sin_amp": 0.3,
                                 "joint2.f2_sin_omega": 2.0})
    q = np.array([0.4, -0.2])
    np.testing.assert_allclose(d.f1(1.0, q, q), [-0.5 * np.cos(0.4), 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.f2(1.0, q, q), [0.0, 0.3 * np.sin(2.0)], rtol=0, atol=1e-15)
    assert make_disturbance(robot, {"joint1.stiffness": 3.0}) is None


class _Echo(Controller):
    """Records the measurement it is given; u = 100 q1 (to test saturation)."""

    def __init__(self, n):
        super().__init__(n)
        self.seen = []

    def reset(self, t, meas, ref):
        pass

    def compute(self, t, meas, ref):
        self.seen.append(meas.q1.copy())
        return ControlOutput(100.0 * meas.q1, {})

    def advance(self, dt):
        pass


def _drive(spec, seed=1, steps=6):
    inner = _Echo(2)
    c = NonIdealController(inner, spec, np.random.default_rng(seed))
    ref = RefSample(np.zeros(2), np.zeros(2), np.zeros(2))
    meas = [Measurement(np.array([0.1 * k, -0.1 * k]), np.zeros(2), np.zeros(2), np.zeros(2)) for k in range(steps)]
    c.reset(0.0, meas[0], ref)
    us = []
    for m in meas:
        us.append(c.compute(0.0, m, ref).u)
        c.advance(1e-3)
    return np.array(inner.seen), np.array(us)


def test_nonideal_delay_quantisation_saturation():
    seen, us = _drive(NonIdeal(delay=2, quant_q1=0.25, torque_limit=15.0))
    q = np.array([[0.1 * k, -0.1 * k] for k in range(6)])
    expect = np.vstack([q[:1], q[:1], q[:4]])  # two periods late, the first measurement before that
    expect = 0.25 * np.round(expect / 0.25)
    np.testing.assert_array_equal(seen, expect)
    np.testing.assert_array_equal(us, np.clip(100 * expect, -15, 15))


def test_nonideal_noise_seeded():
    a, _ = _drive(NonIdeal(noise_q1=0.01), seed=3)
    b, _ = _drive(NonIdeal(noise_q1=0.01), seed=3)
    c, _ = _drive(NonIdeal(noise_q1=0.01), seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    q = np.array([[0.1 * k, -0.1 * k] for k in range(6)])
    assert 0 < np.std(a - q) < 0.05  # std 0.01 noise on 12 readings: well inside (0, 5 sigma)
    with pytest.raises(ConfigError, match=r"nonideal.delay must be a whole number >= 0, got 1.5"):
        NonIdeal(delay=1.5)


def test_actuator_delay_needs_a_buffer_that_holds_it(robot):
    """MuJoCo applies a wrong (earlier) command when its history buffer is shorter than the delay (checked on
    MuJoCo 4.1: delay / dt samples are needed), so a delay beyond (nsample - 2) dt is refused, naming the buffer."""
    with pytest.raises(ConfigError, match="history buffer holds delays up to 0 s"):
        apply_changes(robot, {"joint1.actuator_delay": 0.001})
    buffered = _with_history(4)
    assert float(apply_changes(buffered, {"joint1.actuator_delay": 0.002}).model.actuator_delay[0]) == 0.002
    with pytest.raises(ConfigError, match="holds delays up to 0.002 s"):
        apply_changes(buffered, {"joint1.actuator_delay": 0.003})
    assert np.all(apply_changes(robot, {"joint1.actuator_delay": 0.0}).model.actuator_delay == 0)
