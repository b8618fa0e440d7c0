"""fjr_mujoco.convergence.check_dt on the paper's single link (DSC, printed gains, eq. 37 filters)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.convergence import check_dt, q1_change
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.simulate import simulate

#: The MuJoCo DSC loop runs compiled: on the single link it is the Python loop's bit for bit
#: (tests/test_fastpath.py::test_dsc_single_link_2s_matches_python), so every number here is unchanged, ~30x faster.
BACKEND = "compiled"


def runner(case: str, initial: str, duration: float):
    pc = paper_case(case)

    def run(dt: float):
        return simulate(pc.robot.with_timestep(dt), DSCController(1, paper_bounds(case, "printed"), DSCGains()),
                        Sinusoid(1), duration=duration, initial=initial, disturbance=pc.disturbance, backend=BACKEND)

    return run


def test_converged_from_the_reference():
    """Case a from the reference, 1 s, dt = 1e-3 -> 5e-4, 2.5e-4 s. First order: the run at 1e-3 s is 1.75e-3 rad
    off the continuous loop in q1 (measured against fjr_mujoco.ode_reference), so the reruns move q1 by about
    1/2 and 3/4 of that (measured 8.7e-4, 1.32e-3 rad); within tol 2e-3 rad: converged. JSON-able verdict."""
    v = check_dt(runner("a", "reference", 1.0), 1e-3, factor=(0.5, 0.25), tol_rad=2e-3)
    assert v.status == "converged" and v.converged, v.message
    assert 1.1e-3 < v.max_q1_change < 1.5e-3, v.max_q1_change  # the 3/4 of 1.75e-3 rad, +-15 %
    assert 7e-4 < v.runs[1].max_q1_change < 1e-3  # the 1/2
    d = json.loads(json.dumps(v.as_dict()))
    assert d["status"] == "converged" and [r["dt"] for r in d["runs"]] == [1e-3, 5e-4, 2.5e-4]


def test_changed_when_the_tolerance_is_below_the_step_error():
    """dt = 1e-3 -> 5e-4 s with tol 1e-4 rad: the 8.7e-4 rad change exceeds it, status "changed"."""
    v = check_dt(runner("a", "reference", 1.0), 1e-3, tol_rad=1e-4)
    assert v.status == "changed" and not v.converged, v.message


def test_a_divergence_is_never_converged():
    """Case a from rest, 10 ms: at dt = 4e-6 s the sampled loop diverges in the start-up burst (~7 ms), at 2e-6 s
    it passes (tests/test_continuous_reference.py): status "diverged", with the divergence time of the base run."""
    v = check_dt(runner("a", "rest", 0.01), 4e-6, factor=0.5)
    assert v.status == "diverged" and not v.converged, v.message
    assert v.runs[0].diverged and v.runs[0].t_diverged < 0.01 and not v.runs[1].diverged


def test_q1_change_is_zero_against_itself_and_inputs_are_checked():
    r = runner("a", "reference", 0.05)(1e-3)
    assert q1_change(r, r) == 0.0
    assert q1_change(r, r, t_transient=1.0) is None  # no record time in the window
    with pytest.raises(ConfigError, match="factor must be in"):
        check_dt(lambda dt: r, 1e-3, factor=2.0)
    with pytest.raises(ConfigError, match="tol_rad must be > 0"):
        check_dt(lambda dt: r, 1e-3, tol_rad=-1.0)
    assert np.isfinite(q1_change(r, runner("a", "reference", 0.05)(5e-4)))
