"""The non-ideal wrapper on the compiled loop (fjr_mujoco.compiled.laws.nonideal) against the Python wrapper.

The wrapper's own arithmetic (noise added, rint quantisation, delay ring, clip) is numpy's operation for
operation, and its noise is drawn by numpy from the same Generator in the same order, so around an inner law
that is bit-identical on the compiled loop (DSC on the single link) the whole run is bit-identical, divergence
included; around the others it inherits their rounding differences (tests/test_fast_baselines.py's bounds,
reused here). The mutation tests show that a wrong seed or a delay off by one period is seen.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_fast_baselines import assert_same  # noqa: E402  (the compiled-vs-Python tolerances, justified there)

from fjr_mujoco import compiled
from fjr_mujoco.controllers import DSCController
from fjr_mujoco.controllers.nonideal import NonIdeal, NonIdealController
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate

#: every corruption at once, small enough that the printed law on the paper's single link still tracks (checked
#: here: not diverged, the clip acting on 0.2 % of the steps; ten times the noise, or a limit of 8 N m, diverge it:
#: the printed gains are that fragile)
ALL = NonIdeal(noise_q1=1e-6, noise_dq1=1e-5, noise_q2=1e-6, noise_dq2=1e-5, quant_q1=1e-6, quant_q2=1e-6, delay=1,
               torque_limit=12.0)


def _single(spec: NonIdeal, backend: str, *, seed: int = 11, dt: float = 1e-3, duration: float = 5.0,
            control_every: int = 1):
    robot = paper_case("a").robot.with_timestep(dt)
    c = NonIdealController(DSCController(1, paper_bounds("a")), spec, np.random.default_rng(seed))
    return simulate(robot, c, Sinusoid(1), duration=duration, backend=backend, control_every=control_every)


def _identical(a, b) -> bool:
    return (a.signals.keys() == b.signals.keys() and np.array_equal(a.time, b.time)
            and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a.signals)
            and a.meta["peak_abs_u"] == b.meta["peak_abs_u"]
            and a.meta["mujoco_warnings"] == b.meta["mujoco_warnings"] and (a.divergence == b.divergence))


@pytest.mark.parametrize("spec", [ALL, NonIdeal(quant_q1=1e-3), NonIdeal(delay=3), NonIdeal(torque_limit=0.5),
                                  NonIdeal(noise_dq1=1e-3, control_every=3)],
                         ids=["all", "quantised", "delayed", "saturated", "noise_every_3"])
def test_single_link_dsc_is_python_bit_for_bit(spec):
    """The paper's single link, DSC with its printed gains, 5 s at dt = 1 ms: every signal, the peak torque, MuJoCo's
    warnings and the divergence (if any) bit for bit the Python wrapper's."""
    a = _single(spec, "python", control_every=spec.control_every)
    b = _single(spec, "compiled", control_every=spec.control_every)
    assert b.meta["backend"] == "compiled"
    assert list(b.signals)[-2:] == ["u_unsat", "q1_meas"]
    assert _identical(a, b)
    if spec == ALL:
        assert not a.diverged
        assert np.max(np.abs(a["u_unsat"])) > spec.torque_limit >= np.max(np.abs(a["u"]))  # the clip acted
        assert not np.array_equal(a["q1_meas"], a["q1"])  # the inner law saw the corrupted, delayed angle


def test_noise_across_chunks_and_the_mutations_are_seen():
    """25,000 steps at dt = 1e-4 s: two chunks of the compiled loop (CHUNK = 20,000), the second one's noise drawn
    between them, bit for bit the Python run. Another seed, or the wrapper delayed by one period less, gives another
    run: the equality above is not vacuous."""
    assert compiled.CHUNK < 25_000
    spec = NonIdeal(noise_q1=2e-5, noise_dq2=2e-4, delay=2)
    a = _single(spec, "python", dt=1e-4, duration=2.5)
    b = _single(spec, "compiled", dt=1e-4, duration=2.5)
    assert not a.diverged and a.time.size == b.time.size > 2000
    assert _identical(a, b)
    assert not _identical(a, _single(spec, "compiled", dt=1e-4, duration=2.5, seed=12))
    shorter = NonIdeal(noise_q1=2e-5, noise_dq2=2e-4, delay=1)
    assert not _identical(a, _single(shorter, "compiled", dt=1e-4, duration=2.5))


@pytest.mark.parametrize("controller", ["backstepping", "feedback_linearization"])
def test_arm_controllers_match_python(controller):
    """Through the run builder on two_link_paper (its gains, dt, reference, initial state), 0.5 s with noise,
    quantisation, a delay, saturation and a control period of 2 steps: the compiled wrapper around a compiled arm law
    within test_fast_baselines' bounds of the Python wrapper (the inner law's rounding differences). Two inner laws,
    the two that take the most of the wrapper: backstepping (a state, the reference's jerk, generated pieces) and
    feedback linearisation (the reference's snap, generated dynamics); the wrapper's code is one for all laws, and
    each compiled wrapper costs a cold compile of 10-20 s (DSC's parameter map per control period is covered on the
    single link). Backstepping diverges under this spec at the builder's dt = 1 ms (at 0.27 s: a 2 ms control period
    plus a period of delay), so for it the same divergence is what is asserted; feedback linearisation tracks.
    Quantisation is where rounding differences could split the runs: a last-bit difference (<= 1e-13 rad here)
    flips a 1e-5 rad level only if the angle lies within it of a level's edge, a chance of ~2e-8 a sample, ~1e-5 over
    the 250 periods and 2 joints (a flip does split them: fjr_mujoco.compiled.laws.nonideal's docstring)."""
    spec = NonIdeal(noise_q1=1e-5, noise_dq1=1e-4, quant_q2=1e-5, delay=1, torque_limit=200.0, control_every=2)
    runs = []
    for backend in ("python", "compiled"):
        plan = plan_run(RunSpec.from_options("two_link_paper", controller=controller, duration=0.5, backend=backend))
        runs.append(build_run(plan, nonideal=spec, rng=np.random.default_rng(3)).simulate())
    a, b = runs
    assert b.meta["backend"] == "compiled", b.meta["backend_notes"]
    assert_same(a, b)


def test_wrapper_around_a_wrapper_is_refused():
    inner = NonIdealController(DSCController(1, paper_bounds("a")), NonIdeal(delay=1))
    with pytest.raises(Exception, match="around another non-ideal wrapper"):
        compiled.kernel_for(NonIdealController(inner, NonIdeal(delay=1)))
