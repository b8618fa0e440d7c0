"""The theorems' ultimate bounds at a run's gains (fjr_mujoco.guarantee; issue 23, part 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fjr_mujoco.controllers.base import Controller
from fjr_mujoco.guarantee import VACUOUS_RAD, UltimateBound, lyapunov_envelope, lyapunov_value, run_bound
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate


def _run(spec):
    plan = plan_run(spec)
    run = build_run(plan)
    return plan, run, run.simulate()


def test_paper_case_a_constants_by_hand():
    """Case a (I = 1, Mgl = 3, K = 5, J = 1, B_m = 4) with the paper's DSC gains. By hand: a = k1^2/m2 = 25;
    theta (text after eq. 8) = k2^2/(a^2 m1^2) max(theta0 = Mgl^2 + K^2 = 34, theta1 = 0, m1^2 = 1, k2^2 = 25,
    a^2 m1^2 = 625, a m1^2/k2 = 5, theta2 a^2 m1^2/k2^2 = 16 * 625/25 = 400) = 25/625 * 625 = 25;
    c = 2 min(c1 = 1.5, a c2/k2 = 15, c3 = 2.5, c4/b2 = 3, sigma/2 = 2e-4, tau3*, tau4*) = 4e-4 (sigma);
    sigma theta^2/(2 gamma) = 4e-4 * 625 / 1.1e-3 = 227.27...; the bound sqrt(2 d/c) >= sqrt(2 * 227.27/4e-4)
    = 1066 rad: vacuous. Backstepping: theta = max(25, kappa = 3 max(k2^2, theta0, theta1)/m1^2 = 102) = 102.
    Rounding only (1e-12 relative)."""
    plan, run, r = _run(RunSpec.from_options(model="single_link", case="a", duration=2.0))
    b = run_bound(plan, r)
    assert b["theorem"].startswith("Theorem 2")
    assert b["a"] == pytest.approx(25.0, rel=1e-12) and b["theta"] == pytest.approx(25.0, rel=1e-12)
    assert b["c"] == pytest.approx(4e-4, rel=1e-12) and b["c_set_by"] == "sigma/2"
    assert b["d_adaptation"] == pytest.approx(4e-4 * 625 / 1.1e-3, rel=1e-12)
    assert b["bound_z1"] >= math.sqrt(2 * 227.27 / 4e-4) and b["vacuous"]
    plan, run, r = _run(RunSpec.from_options(model="single_link", case="a", controller="backstepping", duration=0.2))
    b = run_bound(plan, r)
    assert b["theorem"].startswith("Theorem 1") and b["theta"] == pytest.approx(102.0, rel=1e-12)
    assert b["d_adaptation"] == pytest.approx(4e-4 * 102**2 / 1.1e-3, rel=1e-12)


def test_no_bound_for_baselines_and_the_frozen_law():
    for name in ("pd_gravity", "dsc_nonadaptive"):
        plan, run, r = _run(RunSpec.from_options(model="single_link", case="a", controller=name, duration=0.2))
        b = run_bound(plan, r)
        assert b["theorem"] is None and b["why"]


class _Flipped(Controller):
    """The law with its torque's sign flipped: a wrong law the bound must reject."""

    def __init__(self, inner):
        super().__init__(inner.n)
        self.inner, self.gains = inner, inner.gains

    def reset(self, t, meas, ref):
        self.inner.reset(t, meas, ref)

    def compute(self, t, meas, ref):
        out = self.inner.compute(t, meas, ref)
        return out._replace(u=-np.asarray(out.u))

    def advance(self, dt):
        self.inner.advance(dt)


# gains where Theorem 2's bound says something: sigma theta^2/(2 gamma) small (gamma = 1e3) and c large (sigma = 2),
# tau4 = 3 ms so that the tau4 condition leaves room at eta2 ~ 14; at dt = 1e-4 s (the loop diverges at 1 ms with
# this gamma: a sampled-data effect the continuous-time theorem does not cover)
NONVACUOUS = (("sigma", 2.0), ("gamma", 1e3), ("tau4", 3e-3))


def test_nonvacuous_bound_holds_along_the_run_and_rejects_a_flipped_law():
    """Case a, dt = 1e-4 s, 10 s from the reference, at gains where the bound is below pi (measured 0.92 rad):
    U3(t) <= U3(0) e^{-ct} + (d/c)(1 - e^{-ct}) (eq. 58 integrated) at every recorded sample, with U3 from the
    record, the true K = 5, B = J = 1 and the design's theta = 25 (a slack of 1e-9 relative: U3 is a sum of
    rounded squares), and |z1| <= the bound after it (measured max |z1| 2.5e-3 rad). The same check, at the same
    gains, fails for the law with its torque flipped (theta-hat escapes within 2 ms): the check can fail."""
    spec = RunSpec.from_options(model="single_link", case="a", duration=10.0, dt=1e-4, gain=NONVACUOUS)
    plan, run, r = _run(spec)
    b = run_bound(plan, r)
    assert not r.diverged and b["bound_z1"] < VACUOUS_RAD and not b["vacuous"]
    assert [c["name"] for c in b["conditions"] if c["holds"] is False] == []
    ub = UltimateBound(b["theorem"], b["c"], b["c_set_by"], b["d"], b["d_adaptation"], b["theta"], b["a"],
                       b["bound_z1"], (), {})

    def within(res):
        u3 = lyapunov_value(ub, res, K=5.0, B=1.0, gamma=1e3)
        return bool(np.all(u3 <= lyapunov_envelope(ub, res.time, u3[0]) * (1 + 1e-9)))

    assert within(r)
    assert np.max(np.abs(np.asarray(r["z1"], float))) <= b["bound_z1"]
    wrong = simulate(run.robot, _Flipped(run.controller), run.reference, duration=2.0, initial=plan.initial)
    assert not within(wrong)


def test_leaving_the_design_box_is_reported():
    """An arm run whose recorded link speed exceeds the design box's |q1'| <= v_max: Assumption 3 is not
    established there, so the condition must read False (the box is the design's; the run's states are the
    record's). Made by designing on a box narrower than the reference visits (--design-box)."""
    spec = RunSpec.from_options(model="two_link_planar", duration=0.5, design_box=(-0.05, 0.05))
    plan, run, r = _run(spec)
    b = run_bound(plan, r)
    box = [c for c in b["conditions"] if c["name"] == "Assumption 3 on the states visited"]
    assert box and box[0]["holds"] is False and not b["applies"]


def test_no_bound_where_the_tau_conditions_cannot_hold():
    """Theorem 2 needs 1/tau4 > 1 + eps3 b2^2/4 (the conditions after eq. 57): with eps3 = 1e15 (the size the arms'
    rule gives, three_link at 26 rad/s) no tau4* > 0 exists at any delta4, so there is no bound (inf, c and d
    undefined) and the condition reads False; the summary says so instead of printing a number."""
    from fjr_mujoco.controllers.dsc import DSCGains
    from fjr_mujoco.guarantee import Constants, dsc_bound, summary
    k = Constants(1.0, 1.0, 5.0, 5.0, 1.0, 34.0, 0.0, 16.0, "case a")
    ub = dsc_bound(DSCGains(eps3=1e15), k, 0.125, eta1=0.5, eta2=20.0)
    assert ub.bound_z1 == math.inf and math.isnan(ub.c) and not ub.applies
    assert [c.holds for c in ub.conditions if c.name.startswith("tau conditions")] == [False]
    ok = dsc_bound(DSCGains(), k, 0.125, eta1=0.5, eta2=20.0)  # the paper's eps3 = 8.5: room is left
    assert math.isfinite(ok.bound_z1)
    assert "no bound" in summary({**ub.as_dict()}) and "no bound" not in summary(ok.as_dict())
