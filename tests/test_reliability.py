"""Reliability: bad input, divergence diagnosis, interruption, MuJoCo warnings, random inputs (hypothesis)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.errors import ConfigError, FjrError, SimulationError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.reference import PointToPoint, Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.simulate import check_timestep, simulate


def test_time_step_too_large_for_the_spring_is_refused(single_link):
    stiff = apply_changes(single_link, {"joint1.stiffness": 5e6})  # omega = sqrt(5e6 * 2) = 3162 rad/s
    with pytest.raises(SimulationError, match=r"time step 0.001 s is too large .* omega = 3.16e\+03 rad/s"):
        check_timestep(stiff)
    assert check_timestep(single_link) == pytest.approx(1e-3 * math.sqrt(10))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0, 0.0])
def test_bad_duration(single_link, bad):
    with pytest.raises(ConfigError, match="duration must be > 0"):
        simulate(single_link, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=bad)


def test_bad_reference_values():
    with pytest.raises(ConfigError, match="reference parameter 'amplitude' must be finite"):
        Sinusoid(1, amplitude=float("nan"))
    with pytest.raises(ConfigError, match="duration must be > 0"):
        PointToPoint([0.0], [1.0], duration=0.0)


def test_mismatched_sizes(single_link):
    with pytest.raises(ConfigError, match="1 flexible joints but the controller has 2"):
        simulate(single_link, DSCController(2, paper_bounds("a")), Sinusoid(2), duration=1.0)


@pytest.mark.parametrize("changes,match", [
    ({"joint9.stiffness": 1.0}, "unknown joint 'joint9'"),
    ({"joint1.colour": 1.0}, "unknown parameter 'colour'"),
    ({"joint1.stiffness": -1.0}, "must be > 0"),
    ({"joint1.motor_damping": float("nan")}, "must be finite"),
])
def test_bad_perturbations(single_link, changes, match):
    with pytest.raises(ConfigError, match=match):
        apply_changes(single_link, changes)


def test_divergence_reports_time_signal_and_cause(single_link):
    r = simulate(single_link, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=1.0, initial="rest")
    dv = r.divergence
    assert r.diverged and dv.signal == "u" and dv.joint == "joint1" and dv.reason and dv.value is not None
    assert "adaptation: theta-hat grew" in dv.likely_cause
    # every recorded value is finite: the run stopped before the non-finite/runaway row entered the record; the
    # applied torque of the stop row is NaN by definition (no step is taken there: nothing was applied)
    assert all(np.all(np.isfinite(v)) for k, v in r.signals.items() if k != "u_applied")
    assert np.all(np.isfinite(r["u_applied"][:-1])) and np.all(np.isnan(r["u_applied"][-1]))
    assert r.time[-1] == pytest.approx(dv.time, abs=2e-3)


def test_record_every_decimates_the_record_and_keeps_the_stop_row(single_link):
    """record_every only thins the record: the physics and the divergence test still run every step, so the
    decimated rows are bit-identical to every k-th row of the full record, and a run that diverges keeps the
    row at which it stopped (same stop time as the full record, exact equality: same deterministic steps)."""
    ref = Sinusoid(1)
    full = simulate(single_link, DSCController(1, paper_bounds("a")), ref, duration=0.2)
    thin = simulate(single_link, DSCController(1, paper_bounds("a")), ref, duration=0.2, record_every=7)
    assert np.array_equal(thin.time, full.time[::7])
    for key in full.signals:
        assert np.array_equal(thin[key], full[key][::7]), key
    assert thin.meta["record_every"] == 7
    # the peak torque is tracked on every step, so thinning the record does not hide a torque burst
    assert metrics(thin, t_transient=0.1)["peak_torque"] == metrics(full, t_transient=0.1)["peak_torque"]
    full_d = simulate(single_link, DSCController(1, paper_bounds("a")), ref, duration=1.0, initial="rest")
    thin_d = simulate(single_link, DSCController(1, paper_bounds("a")), ref, duration=1.0, initial="rest",
                      record_every=1000)
    assert full_d.diverged and thin_d.diverged
    assert thin_d.time[-1] == full_d.time[-1] and thin_d.divergence["time"] == full_d.divergence["time"]
    assert np.array_equal(thin_d["q1"][-1], full_d["q1"][-1])
    with pytest.raises(ConfigError, match="record_every"):
        simulate(single_link, DSCController(1, paper_bounds("a")), ref, duration=0.1, record_every=0)


def test_keyboard_interrupt_keeps_partial_result(single_link):
    calls = {"n": 0}

    def progress(t):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt

    r = simulate(single_link, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=10.0, progress=progress)
    assert r.interrupted and not r.diverged
    assert 2000 <= r.time.size <= 3001 and np.all(np.isfinite(r["q1"]))


def test_mujoco_warnings_are_surfaced():
    # a huge disturbance torque makes MuJoCo's acceleration blow up: that must stop the run and be reported,
    # not be silently reset by MuJoCo (mjWARN_BADQACC)
    from fjr_mujoco.simulate import Disturbance, DivergenceLimits

    pc = paper_case("a")
    r = simulate(pc.robot, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=0.5,
                 disturbance=Disturbance(f1=lambda t, q, v: np.array([1e300 if t > 0.1 else 0.0])),
                 limits=DivergenceLimits(angle=1e300, rate=1e300, torque=1e300))
    assert r.diverged and r.divergence["signal"] == "qacc"
    assert r.meta["mujoco_warnings"] == {"mjWARN_BADQACC": 1}
    assert r.divergence["time"] == pytest.approx(0.101, abs=1.5e-3)  # first step with t > 0.1, not 0
    assert np.all(np.isfinite(r["q1"])) and r.time[-1] == pytest.approx(0.1, abs=1.5e-3)


GAIN_NAMES = ("c1", "c2", "delta1", "tau3", "tau4", "eps2", "gamma", "sigma")
BAD_VALUES = st.one_of(st.floats(max_value=0.0), st.just(float("nan")), st.just(float("inf")), st.just(-float("inf")))
# valid gains around the paper's values (factor 0.5..2), then at most one entry replaced by a bad value:
# about half the examples must be accepted and run, the others refused
gains_strategy = st.tuples(
    st.fixed_dictionaries({k: st.floats(min_value=0.5, max_value=2.0) for k in GAIN_NAMES}),
    st.one_of(st.none(), st.tuples(st.sampled_from(GAIN_NAMES), BAD_VALUES)),
).map(lambda gb: {k: getattr(DSCGains(), k) * v for k, v in gb[0].items()} | (dict([gb[1]]) if gb[1] else {}))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gains=gains_strategy, k_scale=st.one_of(st.floats(min_value=0.2, max_value=10), BAD_VALUES))
def test_random_inputs_are_refused_or_run_finite(single_link, gains, k_scale):
    """Every input is either refused with an FjrError message, or accepted and the run's record is finite."""
    try:
        g = DSCGains(**gains)
        robot = apply_changes(single_link, {"joint1.stiffness": 5.0 * k_scale})
        check_timestep(robot)
    except FjrError as exc:
        assert str(exc)  # a message, naming the parameter
        return
    r = simulate(robot, DSCController(1, paper_bounds("a"), g), Sinusoid(1), duration=0.3)
    assert all(np.all(np.isfinite(v)) for k, v in r.signals.items() if k != "u_applied")
    # the applied torque too, but for a diverged run's stop row: NaN by definition (no step is taken there)
    assert np.all(np.isfinite(r["u_applied"][:-1] if r.diverged else r["u_applied"]))
    m = metrics(r, t_transient=0.0)
    assert m["diverged"] or np.isfinite(m["max_abs_error"])


dist_strategy = st.one_of(
    st.fixed_dictionaries({"dist": st.just("uniform_rel"),
                           "range": st.one_of(st.floats(-1, 2), st.just(float("nan")), st.just(float("inf")))}),
    st.fixed_dictionaries({"dist": st.just("normal"), "mean": st.floats(-10, 10),
                           "std": st.one_of(st.floats(-1, 5), st.just(float("nan")))}),
    st.fixed_dictionaries({"dist": st.just("choice"), "values": st.lists(st.floats(-5, 20), max_size=3)}),
    st.fixed_dictionaries({"dist": st.sampled_from(["gamma", "", "Uniform"])}),
    st.floats(-5, 20) | st.just(float("nan")),
)
param_strategy = st.sampled_from(["joint1.stiffness", "joint1.rotor_inertia", "joint1.motor_damping",
                                  "joint1.link_mass_scale", "joint1.link_friction", "joint1.f1_cos",
                                  "gain.c1", "gain.delta1", "joint9.stiffness", "joint1.colour"])


@settings(max_examples=30, deadline=None)
@given(params=st.dictionaries(param_strategy, dist_strategy, min_size=1, max_size=3),
       index=st.integers(0, 1000))
def test_random_specs_are_refused_or_run_finite(params, index):
    """A random perturbation spec is refused with a message naming the problem, or each sample either is
    recorded invalid with a message or runs with a finite record (0.2 s of the single link)."""
    from fjr_mujoco.errors import GainError
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.run import RunSpec
    from fjr_mujoco.sweep import SweepConfig, parse_spec, resolve, run_sample, sample

    try:
        spec = resolve(parse_spec({"parameters": params}), load_robot("single_link"))
        sample(spec, 0, index)
    except (ConfigError, GainError) as exc:
        assert str(exc)
        return
    rec = run_sample(SweepConfig(run=RunSpec.from_options("single_link", duration=0.2, transient=0.0, bounds="paper"),
                                 spec=spec),
                     index)
    if rec["status"] == "invalid":
        assert rec["error"]
    else:
        assert rec["status"] in ("ok", "diverged")
        assert rec["diverged"] or math.isfinite(rec["metrics"]["max_abs_error"])


@pytest.mark.parametrize("script", ["single_link_paper.py", "two_link_paper.py", "theta_drift.py"])
def test_experiment_scripts_refuse_bad_input_in_one_line(script, tmp_path):
    """Experiment scripts are commands too: a bad value gives one line naming it and exit status 2."""
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    argv = [sys.executable, str(root / "experiments" / script), "--duration", "-1", "--out", str(tmp_path / "out")]
    p = subprocess.run(argv, capture_output=True, text=True, cwd=root, timeout=300)
    assert p.returncode == 2, p.stderr
    assert "duration must be > 0 s" in p.stderr and "Traceback" not in p.stderr and p.stderr.count("\n") == 1
