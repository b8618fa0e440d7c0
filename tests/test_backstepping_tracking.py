"""Backstepping (Theorem 1, corrected law) tracks the paper's single-link cases with
``BacksteppingGains.tracking_single_link()`` (c3 = 30, c4 = 500, nu = 1e4; docs/theory/derivations.md, "Gain search").

All runs: printed phi, Sinusoid(1) (0.5 rad, 0.5 rad/s), initial = "reference", dt = 1 ms (the model's step).
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from _models import unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco.controllers.backstepping import BacksteppingController, BacksteppingGains, paper_case_constants
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.simulate import simulate

#: The law's claims run on the compiled loop (the same corrected law, evaluated from CasADi's graph; ~30x faster
#: than the Python loop, with one compiled kernel per arm shared by the suite). tests/test_fastpath.py::
#: test_backstepping_single_link_matches_python and ::test_backstepping_arms_match_python hold it to the Python loop
#: within 1e-10 rad, far inside the 5-20 % margins asserted here (the measured values are the Python loop's to their
#: 4 digits).
BACKEND = "compiled"


@cache
def _run(case: str, duration: float, **changes):
    pc, ref = paper_case(case), Sinusoid(1)
    gains = replace(BacksteppingGains.tracking_single_link(), **changes)
    c = BacksteppingController(1, paper_bounds(case, "printed"), paper_case_constants(case), gains, reference=ref)
    return simulate(pc.robot, c, ref, duration=duration, disturbance=pc.disturbance, backend=BACKEND)


def _err(case: str, **changes) -> float:
    """max|z1| over [5, 12] s (12 s keeps the Remark 4 runs short; the error is periodic after ~3 s)."""
    r = _run(case, 12.0, **changes)
    assert not r.diverged
    return metrics(r, t_transient=5.0)["max_abs_error"]


def test_tracking_gains_are_the_documented_ones():
    g, p = BacksteppingGains.tracking_single_link(), BacksteppingGains()
    assert (g.c3, g.c4, g.nu) == (30.0, 500.0, 1e4)
    assert replace(g, c3=p.c3, c4=p.c4, nu=p.nu) == p  # everything else is the paper's


@pytest.mark.parametrize("case, measured", [("a", 0.01843), ("b", 0.02430)])
def test_tracks_cases_a_and_b_for_20_s(case, measured):
    """max|z1| over [5, 20] s; measured 0.01843 rad (a) / 0.02430 rad (b), the DSC's 0.0189 / 0.0248 at the
    paper gains. Bound 1.1 x measured: the run is deterministic (bit-identical on one platform), 10 % absorbs
    other BLAS/libm rounding and still fails on any real loss of tracking (the paper gains diverge at < 1.1 s).
    Also |z1| stays below 5 % of the 0.5 rad amplitude, i.e. the law tracks, not merely stays bounded."""
    r = _run(case, 20.0)
    assert not r.diverged
    e = metrics(r, t_transient=5.0)["max_abs_error"]
    assert e < 1.1 * measured
    assert e < 0.05 * 0.5


@pytest.mark.parametrize("case", ["a", "b"])
def test_theta_hat_positive_and_bounded(case):
    """theta-hat' = Psi - sigma theta-hat with Psi >= 0 and theta-hat(0) = 0.1 > 0 gives
    theta-hat(t) >= 0.1 exp(-sigma t) = 0.09920 at 20 s (sigma = 4e-4): positive. Measured max 0.1007 (a, b):
    gamma = 5.5e-4 times the small tracking errors; bound 0.11 (10 % above theta-hat(0), 14x the measured rise)."""
    th = _run(case, 20.0)["theta_hat"]
    assert np.all(th >= 0.1 * np.exp(-4e-4 * 20.0) * (1 - 1e-9))
    assert np.max(th) < 0.11


@pytest.mark.parametrize("case", ["a", "b"])
def test_remark4_direction_backstepping(case):
    """Remark 4 (smaller delta_j, larger c_i: smaller tracking error) for the backstepping law, max|z1| over
    [5, 12] s. Measured (a / b): base 0.01843 / 0.02430; delta1 0.005 -> 0.01: 0.02521 / 0.03154 (+37 / +30 %);
    delta2 0.04 -> 0.02: 0.01702 / 0.02193 (-8 / -10 %); c1 1.5 -> 1: 0.02497 / 0.03364 (+35 / +38 %);
    c2 3 -> 6: 0.01546 / 0.01949 (-16 / -20 %). Thresholds (20 % for the large effects, 5 % for delta2) sit well
    inside the measured changes and far above the zero run-to-run spread of a deterministic run. (c3 30 -> 60
    changes it by < 1 %: not asserted; the z3 gain is not what limits the error.)"""
    base = _err(case)
    assert _err(case, delta1=0.01) > 1.2 * base
    assert _err(case, delta2=0.02) < 0.95 * base
    assert _err(case, c1=1.0) > 1.2 * base
    assert _err(case, c2=6.0) < 0.9 * base


def test_rotor_gain_is_what_stabilises():
    """The mechanism (docs/theory/derivations.md): with the tracking gains but the paper's c4 = 3 the corrected law
    diverges (|u| > 1e8) in case a before 2 s (measured 0.353 s, c3 = 30); with c4 = 500 it tracks (above)."""
    r = _run("a", 2.0, c4=3.0)
    assert r.diverged and r.divergence["time"] < 2.0


def test_two_link_backstepping_bounded_with_separated_gains():
    """Two-link arm: the corrected law with the DSC tuning rule's link stage (c2, theta_hat0, delta1 from
    fjr_mujoco.tuning on the designed bounds) and a fast rotor chain (c3 = 1000, c4 = 12000, nu = 1e4) at
    dt = 1e-5 s stays bounded (the paper gains diverge at 3 ms, test_backstepping.py).

    0.6 s keeps the test near 10 s; measured max|z1| over [0.3, 0.6] s = 0.089 rad, peak |u| = 784 N m (first
    milliseconds). Bound 0.3 A = 0.15 rad: the same quasi-static error budget as the DSC under the rule
    (x3* has no feed-forward; tests/test_multilink_tracking.py).
    """
    from fjr_mujoco.controllers.backstepping import BacksteppingBounds
    from fjr_mujoco.design import design_bounds
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.tuning import suggest_gains

    robot = unrated(load_robot("two_link_planar"))
    design = design_bounds(robot, n_samples=1000)
    link = suggest_gains(design).gains
    g = BacksteppingGains(c2=link.c2, theta_hat0=link.theta_hat0, delta1=link.delta1, c3=1000.0, c4=12000.0,
                          nu=1e4)
    ref = Sinusoid(2, amplitude=0.5, omega=1.0, phase=np.arange(2) * np.pi / 4)
    c = BacksteppingController(2, design.bounding_functions(), BacksteppingBounds(b2=design.b2), g, reference=ref)
    r = simulate(robot.with_timestep(1e-5), c, ref, duration=0.6, initial="consistent", backend=BACKEND)
    assert not r.diverged
    z1 = np.abs(r["q1"] - r["qd"])[r.time >= 0.3]
    assert np.max(z1) < 0.3 * 0.5
    th = r["theta_hat"]
    assert np.all(th > 0) and np.max(th) < 2 * th[0]  # measured 0.0100 -> 0.0115
