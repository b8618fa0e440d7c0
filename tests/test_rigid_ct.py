"""Rigid computed torque on the motor angles (fjr_mujoco.controllers.rigid_ct): what ignoring the flexibility costs.

On single_link (I = 1 kg m^2, m g l = 3 N m, J = 1 kg m^2, Bm = 4 N m s/rad, no link damping: models/single_link/
README.md) with its spring K replaced, and fixed gains kp = 4 1/s^2, kd = 4 1/s (a critically damped motor loop
at 2 rad/s, above the reference's 0.5 rad/s), so that only K changes between runs. Claims:

* a set point qd is held at the rigid law's own equilibrium (q1*, q2*), the root of the static equations
  K (q2 - q1) = m g l sin q1 and (I + J) kp (qd - q2) + m g l sin q2 = m g l sin q1, solved here by scipy
  without Pinocchio or MuJoCo: the link does not reach qd, it stops short by
  z1* = -(h(qd) / K) (1 - h'(qd) / ((I + J) kp)) + O(1/K^2);
* tracking a sinusoid, the link error falls as 1/K (K max |z1| converges) and is large on a soft spring.

Each claim is shown to fail on a mutated law (gravity compensation dropped; the sign of kp flipped).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from fjr_mujoco.controllers import BASELINES, RigidCTController, RigidCTGains
from fjr_mujoco.controllers.base import ControlOutput
from fjr_mujoco.errors import GainError
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.robot import load_robot
from fjr_mujoco.simulate import InitialState, simulate

I, MGL, J = 1.0, 3.0, 1.0  # single_link's link inertia [kg m^2], m g l [N m], rotor inertia [kg m^2] (its README)
GAINS = RigidCTGains(kp=4.0, kd=4.0)
QD = 0.5  # set point [rad]
DT = 1e-3  # [s]: single_link's own step; <= 0.2 / omega_max up to K = 5000 N m/rad (omega = 100 rad/s)


class NoGravity(RigidCTController):
    """Mutation: h(q2) dropped from the law."""

    def compute(self, t, meas, ref):
        out = super().compute(t, meas, ref)
        return ControlOutput(out.u - self.nominal.dyn.h(meas.q2), out.signals)


class NegativeKp(RigidCTController):
    """Mutation: e'' + kd e' - kp e = 0 (the sign of kp flipped)."""

    def __init__(self, nominal, gains):
        super().__init__(nominal, gains)
        self.kp = -self.kp


@pytest.fixture(scope="module")
def single_link():
    return load_robot("single_link")


def _robot(single_link, K: float):
    return apply_changes(single_link, {"joint1.stiffness": K}).with_timestep(DT)


def _equilibrium(K: float, kp: float) -> tuple[float, float]:
    """(q1*, q2*) [rad] of the rigid law at the set point QD, from the static equations (module docstring): q2
    from the link's balance, then the motor's balance solved for q1 (bracketed in [QD - 0.4, QD] rad, where it
    changes sign for K >= 50 N m/rad)."""
    def motor_balance(q1):
        q2 = q1 + MGL * np.sin(q1) / K
        return (I + J) * kp * (QD - q2) + MGL * np.sin(q2) - MGL * np.sin(q1)
    q1 = brentq(motor_balance, QD - 0.4, QD, xtol=1e-15, rtol=1e-15)
    return float(q1), float(q1 + MGL * np.sin(q1) / K)


def _set_point_miss(single_link, K: float, cls=RigidCTController) -> float:
    """max |q1 - q1*| [rad] over the last 2 s of an 18 s set-point run from rest at q = 0 (inf if it diverged)."""
    robot = _robot(single_link, K)
    z = np.zeros(1)
    res = simulate(robot, cls.from_robot(robot, GAINS), Sinusoid(1, amplitude=0.0, offset=QD), duration=18.0,
                   initial=InitialState(z, z, z, z), record_every=100)
    if res.divergence is not None:
        return float("inf")
    q1s, _ = _equilibrium(K, GAINS.kp)
    return float(np.max(np.abs(res["q1"][res.time >= 16.0, 0] - q1s)))


# 1e-9 rad: from the 0.5 rad step the miss falls about 30-fold every 2 s (the motor loop's double pole at 2 rad/s)
# and is below 2.2e-11 rad over 16-18 s at K = 50 and 500 (measured; the static point does not depend on dt),
# while the equilibria themselves are 1.9e-2 and 1.9e-3 rad from qd and the mutated laws miss by > 0.1 rad
SETTLE_TOL = 1e-9


@pytest.mark.parametrize("K", [50.0, 500.0])
def test_set_point_is_held_at_the_rigid_equilibrium(single_link, K):
    """The link settles at q1* (the spring's static deflection, not qd), dt = 1e-3 s; and q1* agrees with the
    first-order formula z1* = -(h/K)(1 - h'/((I + J) kp)) to the next order's size, (I + J) kp / K (16 % at
    K = 50, 1.6 % at K = 500: measured 3.5 % and 0.37 %)."""
    assert _set_point_miss(single_link, K) < SETTLE_TOL
    q1s, _ = _equilibrium(K, GAINS.kp)
    first_order = -(MGL * np.sin(QD) / K) * (1 - MGL * np.cos(QD) / ((I + J) * GAINS.kp))
    assert q1s - QD == pytest.approx(first_order, rel=(I + J) * GAINS.kp / K)


@pytest.mark.parametrize("cls", [NoGravity, NegativeKp])
def test_set_point_check_fails_on_a_mutated_law(single_link, cls):
    """Without h the motor stops h/((I + J) kp) short (0.13 rad measured at K = 500); with -kp the loop leaves
    the set point: both far outside SETTLE_TOL."""
    assert _set_point_miss(single_link, 500.0, cls) > 1e3 * SETTLE_TOL


def _tracking_error(single_link, K: float, cls=RigidCTController) -> float:
    """max |z1| [rad] over 7.5-15 s tracking 0.5 sin(0.5 t), started on the reference with the quasi-static
    deflection q1 = qd - K^-1 (I qd'' + h(qd)) so that the lightly damped link mode is barely excited."""
    robot = _robot(single_link, K)
    ref = Sinusoid(1)
    c = cls.from_robot(robot, GAINS)
    s = ref(0.0)
    tau = c.nominal.dyn.inverse_dynamics(s.qd, s.dqd, s.ddqd)
    res = simulate(robot, c, ref, duration=15.0, initial=InitialState(s.qd - tau / K, s.dqd, s.qd, s.dqd),
                   record_every=10)
    assert res.divergence is None
    return float(np.max(np.abs(res["z1"][res.time >= 7.5, 0])))


def test_tracking_error_falls_as_one_over_k(single_link):
    """dt = 1e-3 s. K max |z1| at K = 500 and 5000 agree within 2 % (the O(1/K) correction at K = 500,
    (I + J) kp / K = 1.6 %; measured 0.985 and 0.988 rad N m/rad), and the paper's soft spring K = 5 leaves more
    than 0.1 rad, 20 % of the 0.5 rad amplitude (0.145 rad measured): the rigid design is only as good as the
    spring is stiff."""
    e = {K: _tracking_error(single_link, K) for K in (5.0, 500.0, 5000.0)}
    assert e[5.0] > e[500.0] > e[5000.0]
    assert 500.0 * e[500.0] == pytest.approx(5000.0 * e[5000.0], rel=0.02)
    assert e[5.0] > 0.1


def test_one_over_k_check_fails_without_gravity_compensation(single_link):
    """Mutation: without h the motor error h/((I + J) kp) does not shrink with K, so K max |z1| grows about
    tenfold from K = 500 to 5000, far outside the 2 % above."""
    e500, e5000 = (_tracking_error(single_link, K, NoGravity) for K in (500.0, 5000.0))
    assert 5000.0 * e5000 > 5 * 500.0 * e500


def test_gains_rule_and_validation(single_link):
    """for_robot: kp = omega_c^2, kd = 2 omega_c at omega_c = 0.1 min spring mode (single_link:
    sqrt(K (1/J + 1/I)) = sqrt(10) rad/s); bad gains and ratios get one-line GainErrors."""
    g = RigidCTGains.for_robot(single_link)
    wc = 0.1 * np.sqrt(5.0 * (1 / J + 1 / I))
    assert g.kp == pytest.approx(wc**2, rel=1e-6) and g.kd == pytest.approx(2 * wc, rel=1e-6)
    assert BASELINES["rigid_ct"] == (RigidCTController, RigidCTGains)
    with pytest.raises(GainError, match=r"RigidCTGains: kp must be > 0, got -1.0"):
        RigidCTGains(kp=-1.0)
    with pytest.raises(GainError, match=r"ratio must be in \(0, 1\), got 1.5"):
        RigidCTGains.for_robot(single_link, ratio=1.5)
