"""Pinocchio link-side M, C q', h (fjr_mujoco.dynamics) against MuJoCo's mj_fullM / qfrc_bias."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from _models import INLINE

from fjr_mujoco.dynamics import LinkDynamics
from fjr_mujoco.robot import MODELS_DIR, index_robot, load_robot, robot_from_xml_string

SHIPPED = sorted(MODELS_DIR.glob("*/scene.xml"))
# Both sides evaluate the same rigid-body algorithms in double precision on O(1) numbers (masses <= 2 kg,
# lengths <= 0.5 m, rates <= 3 rad/s): observed differences are ~1e-15, 1e-10 leaves 5 orders of headroom
# while still catching any missing body (the lightest rotor body, 1e-6 kg at 0.1 m, changes M by 1e-8).
ATOL = 1e-10
N_STATES = 20


def _robots():
    out = [pytest.param(p, id=p.parent.name) for p in SHIPPED]
    out += [pytest.param(name, id=name) for name in INLINE]
    return out


def _load(key):
    return load_robot(key) if isinstance(key, Path) else robot_from_xml_string(INLINE[key])


def _mujoco_link_side(robot, q1, dq1, q2):
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[robot.link_qpos] = q1
    d.qpos[robot.rotor_qpos] = q2
    d.qvel[robot.link_dof] = dq1
    d.qvel[robot.rotor_dof] = 0.0  # rotors at rest: the rotor spin adds gyroscopic terms outside eq. (1)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    M = full[np.ix_(robot.link_dof, robot.link_dof)] - np.diag(m.dof_armature[robot.link_dof])
    return M, d.qfrc_bias[robot.link_dof].copy()


@pytest.mark.parametrize("key", _robots())
def test_pinocchio_matches_mujoco(key):
    robot = _load(key)
    dyn = LinkDynamics(robot)
    rng = np.random.default_rng(1234)
    for _ in range(N_STATES):
        q1 = rng.uniform(-np.pi, np.pi, robot.n)
        dq1 = rng.uniform(-3.0, 3.0, robot.n)
        M_mj, bias_mj = _mujoco_link_side(robot, q1, dq1, np.zeros(robot.n))
        np.testing.assert_allclose(dyn.M(q1), M_mj, rtol=0, atol=ATOL)
        np.testing.assert_allclose(dyn.bias(q1, dq1), bias_mj, rtol=0, atol=ATOL)
        np.testing.assert_allclose(dyn.Cqdot(q1, dq1) + dyn.h(q1), bias_mj, rtol=0, atol=ATOL)
        _, grav_mj = _mujoco_link_side(robot, q1, np.zeros(robot.n), np.zeros(robot.n))
        np.testing.assert_allclose(dyn.h(q1), grav_mj, rtol=0, atol=ATOL)


def test_axisymmetric_heavy_rotors_any_rotor_angle():
    """With 0.5 kg axisymmetric rotors the welded (q2 = 0) rotor is exact for every rotor angle q2."""
    robot = robot_from_xml_string(INLINE["two_link_heavy_rotors"])
    dyn = LinkDynamics(robot)
    rng = np.random.default_rng(5)
    for _ in range(N_STATES):
        q1, q2 = rng.uniform(-np.pi, np.pi, (2, robot.n))
        dq1 = rng.uniform(-3.0, 3.0, robot.n)
        M_mj, bias_mj = _mujoco_link_side(robot, q1, dq1, q2)
        np.testing.assert_allclose(dyn.M(q1), M_mj, rtol=0, atol=ATOL)
        np.testing.assert_allclose(dyn.bias(q1, dq1), bias_mj, rtol=0, atol=ATOL)


def test_rotor_mass_is_on_the_link_side():
    """The 0.5 kg rotor of joint2 rides on link1: dropping it changes M by far more than the tolerance."""
    robot = robot_from_xml_string(INLINE["two_link_heavy_rotors"])
    spec = mujoco.MjSpec.from_string(INLINE["two_link_heavy_rotors"])
    spec.body("joint2_rotor_body").mass = 1e-6
    light = index_robot(spec.compile(), None)
    q = np.array([0.3, -0.4])
    # 0.5 kg at 0.4 m from joint1 adds 0.5 * 0.4^2 = 0.08 kg m^2 to M11
    assert LinkDynamics(robot).M(q)[0, 0] - LinkDynamics(light).M(q)[0, 0] == pytest.approx(0.08, abs=1e-4)


def test_link_armature_excluded():
    """Armature on a link joint is MuJoCo's, not part of the rigid-link M of eq. (1)."""
    spec = mujoco.MjSpec.from_string(INLINE["two_link_world_rotors"])
    spec.joint("joint1").armature = 0.7
    robot = index_robot(spec.compile(), None)
    base = robot_from_xml_string(INLINE["two_link_world_rotors"])
    q = np.array([0.2, 1.1])
    np.testing.assert_allclose(LinkDynamics(robot).M(q), LinkDynamics(base).M(q), rtol=0, atol=ATOL)
    M_mj, _ = _mujoco_link_side(robot, q, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(LinkDynamics(robot).M(q), M_mj, rtol=0, atol=ATOL)


def test_world_child_rotor_kept():
    """Both rigid links are present although the rotor of joint1 is a second child of <worldbody>."""
    dyn = LinkDynamics(robot_from_xml_string(INLINE["two_link_world_rotors"]))
    assert dyn.model.nq == 2
    # total link mass 1.5 + 0.8 kg plus the 1e-6 kg rotor of joint2 riding on link1
    total = sum(dyn.model.inertias[i].mass for i in range(1, dyn.model.njoints))
    assert total == pytest.approx(2.3 + 1e-6, abs=1e-12)
