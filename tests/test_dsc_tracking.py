"""Tracking bounds of the adaptive DSC (Theorem 2) on the paper's single-link cases, and Remark 4."""

from dataclasses import replace

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController, DSCGains, DSCOptions
from fjr_mujoco.errors import GainError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.simulate import simulate

AMPLITUDE = 0.5  # rad, qd = 0.5 sin(0.5 t)
#: On the compiled loop: on the single link it is the Python loop's bit for bit (tests/test_fastpath.py::
#: test_dsc_single_link_2s_matches_python and the options' tests), so every number here is unchanged, ~30x faster.
BACKEND = "compiled"


def run(case, gains=None, options=None, duration=20.0, initial="reference"):
    pc = paper_case(case)
    c = DSCController(1, paper_bounds(case), gains or DSCGains(), options)
    return simulate(pc.robot, c, Sinusoid(1), duration=duration, initial=initial, disturbance=pc.disturbance,
                    backend=BACKEND)


@pytest.fixture(scope="module")
def runs():
    return {c: run(c) for c in "ab"}


@pytest.mark.parametrize("case", ["a", "b"])
def test_dsc_tracks_from_the_documented_initial_state(case, runs):
    r = runs[case]
    m = metrics(r, t_transient=5.0)
    assert not r.diverged
    # Theorem 2 promises an ultimate bound whose size the gains set but the paper does not quantify. We assert
    # "well below the reference amplitude": 10 % of 0.5 rad. Measured 0.019 rad (case a) and 0.025 rad (case b);
    # a controller that merely held the link still (q1 = 0) would score 0.5 rad, one lagging by 0.2 rad fails.
    assert m["max_abs_error"] < 0.1 * AMPLITUDE
    # theta-hat stays positive (eq. 20's argument) and bounded: it hardly moves from 0.1 (gamma = 5.5e-4)
    th = r["theta_hat"]
    assert np.all(th > 0) and np.max(th) < 1.0
    # all signals bounded: link and rotor within a few rad, torque below 200 N m (the transient of case b is
    # 159 N m; case a 14 N m), filter states finite
    assert np.max(np.abs(r["q1"])) < 1.0 and np.max(np.abs(r["q2"])) < 3.0
    assert np.max(np.abs(r["u"])) < 200.0
    for name in ("x3_bar", "x4_bar", "z3", "z4"):
        assert np.all(np.isfinite(r[name]))


def test_from_rest_the_printed_law_diverges_and_keeps_the_partial_result():
    # A finding, asserted so that it cannot silently change: from rest, z2(0) = -0.25 rad/s gives a torque
    # burst that the adaptation turns into a finite escape within ~10 ms at dt = 1 ms.
    r = run("a", initial="rest", duration=1.0)
    assert r.diverged
    dv = r.divergence
    assert dv["time"] < 0.05 and dv["signal"] in ("u", "dq2", "q2", "theta_hat", "qacc")
    assert r.time.size >= 1 and np.all(np.isfinite(r["q1"]))  # partial data kept, all finite
    assert metrics(r)["diverged"] is True


def test_printed_filter_values_diverge_from_the_reference():
    r = run("a", options=DSCOptions(filter_init="printed"), duration=1.0)
    assert r.diverged


def test_theta_projection_keeps_theta_in_bounds():
    r = run("b", options=DSCOptions(theta_bounds=(0.05, 0.102)), duration=5.0)
    assert not r.diverged
    assert np.all(r["theta_hat"] >= 0.05) and np.all(r["theta_hat"] <= 0.102 + 1e-15)


def test_remark4_direction():
    """Remark 4: decreasing delta_j (and increasing c1) decreases the tracking error, where the loop stays stable.

    Measured at dt = 1 ms, case a, max |z1| over [5, 20] s: delta1 0.01 -> 0.005: 0.0251 -> 0.0189 rad;
    delta2 0.04 -> 0.02: 0.0189 -> 0.0173 rad; c1 1 -> 1.5: 0.0261 -> 0.0189 rad. Each step is a 7-30 % change,
    far above the 1e-6 numerical noise of a deterministic run. (Halving delta1 again, or doubling c2, makes the
    sampled loop diverge at dt = 1 ms: the direction holds only inside the stable range, which the paper does
    not mention.)
    """
    def err(**kw):
        return metrics(run("a", gains=replace(DSCGains(), **kw)))["max_abs_error"]

    base = err()
    assert err(delta1=0.01) > base * 1.2
    assert err(delta2=0.02) < base * 0.95
    assert err(c1=1.0) > base * 1.2


@pytest.mark.parametrize("field,value", [("c1", 0.0), ("delta1", -1.0), ("tau3", 0.0), ("eps2", float("nan")),
                                         ("gamma", float("inf")), ("sigma", -0.1), ("theta_hat0", 0.0)])
def test_invalid_gains_are_refused(field, value):
    with pytest.raises(GainError, match=f"{field} must be a finite number > 0"):
        DSCGains(**{field: value})


def test_invalid_options_are_refused():
    with pytest.raises(GainError, match="filter_init must be one of"):
        DSCOptions(filter_init="zero")
    with pytest.raises(GainError, match="theta_bounds must satisfy 0 < lo < hi"):
        DSCOptions(theta_bounds=(1.0, 0.5))


def test_control_period_multiple_of_physics_step():
    # Zero-order hold: physics at 0.5 ms, control every 2 steps (1 ms, the paper's rate): u is constant over each
    # pair of steps and tracking holds (measured max|z1| = 0.0188 rad). At a 2 ms control period the same law
    # diverges (measured at t = 2.14 s): the high-gain stages (1/tau3 = 1000 1/s) need the 1 ms rate.

    pc = paper_case("a")

    def run_at(dt, every):
        return simulate(pc.robot.with_timestep(dt), DSCController(1, paper_bounds("a")), Sinusoid(1), duration=6.0,
                        control_every=every, record_every=1,  # every physics step (the default: the control rate)
                        backend=BACKEND)

    r = run_at(5e-4, 2)
    u = r["u"][:, 0]
    assert not r.diverged and u.size == 12000
    assert np.all(u[0::2] == u[1::2]) and not np.all(u[1::2][:-1] == u[2::2])
    assert metrics(r)["max_abs_error"] < 0.1 * AMPLITUDE
    assert run_at(1e-3, 2).diverged
