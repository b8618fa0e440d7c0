"""The run builder (fjr_mujoco.run): one description of a run, used by `fjr run`, `fjr sweep` and the experiments;
and the command-line behaviour that rests on it (bad input refused before the run, outputs that do not mislead)."""

from __future__ import annotations

import json
import socket
from dataclasses import replace

import numpy as np
import pytest

from fjr_mujoco.cli import build_parser, main, run_spec_from_args
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.result import metrics
from fjr_mujoco.run import ReferenceSpec, RunSpec, build_run, plan_run
from fjr_mujoco.sweep import SweepConfig, nominal_plan, parse_spec


def test_cli_arguments_become_the_same_spec_as_the_python_api():
    a = build_parser().parse_args(["run", "two_link_paper", "--duration", "3", "--gain", "c1=2", "--theta-bounds",
                                   "0.001", "0.1"])
    spec = run_spec_from_args(a)
    assert spec == RunSpec.from_options("two_link_paper", duration=3.0, gain=(("c1", 2.0),), theta_bounds=(0.001, 0.1))
    plan = plan_run(spec)
    assert plan.gains.c1 == 2.0  # the override reaches the controller's gains
    # arm defaults: the derived variant with its rule's gains at the affordable step, from the reference state
    assert plan.dsc_options.law == "feedforward_scaled" and plan.initial == "reference" and plan.dt == 1e-3
    assert any("a derived variant of Theorem 2" in n for n in plan.notes)
    assert plan_run(spec) is plan  # planned once (a sweep designs once per worker)
    printed = plan_run(replace(spec, gain=(), gains="suggested"))  # explicit gains: the printed law, as before
    assert printed.dsc_options.law == "printed" and printed.initial == "consistent"


def test_affordable_step_of_the_arm_variants():
    """dt = min(model dt, 0.01 / omega_max) on the 1-2-5 scale: the values docs/results/law_tradeoff.md measured."""
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.run import affordable_dt
    got = {m: affordable_dt(load_robot(m)) for m in ("two_link_planar", "two_link_paper", "three_link", "panda_flex")}
    assert got == {"two_link_planar": 5e-4, "two_link_paper": 1e-3, "three_link": 1e-4, "panda_flex": 1e-5}


def test_sweep_and_run_centre_the_reference_on_the_home_keyframe():
    """The sweep used to run the Panda about q = 0, outside joints 4 and 6's ranges; both now use the builder."""
    sweep = SweepConfig(run=RunSpec.from_options("panda_flex", duration=1e-4), spec=parse_spec({}))
    plan = nominal_plan(sweep)
    home = plan.robot.keyframe_link_angles("home")
    run_plan = plan_run(RunSpec.from_options(model="panda_flex", duration=1e-4, gains="printed", initial="reference"))
    ref0 = plan.reference(0.0).qd
    # the reference about home: qd(0) = home + 0.5 sin(i pi / 4), the same in the sweep and in `fjr run`
    np.testing.assert_allclose(ref0, home + 0.5 * np.sin(np.arange(7) * np.pi / 4), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ref0, run_plan.reference(0.0).qd)


def test_plan_defaults_are_stated_and_the_metrics_window_fits_short_runs():
    plan = plan_run(RunSpec.from_options(model="single_link", duration=1.0))
    assert plan.transient == 0.25  # min(5 s, duration / 4)
    assert any("metrics window" in n for n in plan.notes)
    r = build_run(plan).simulate()
    m = metrics(r, t_transient=plan.transient)
    assert np.isfinite(m["max_abs_error"]) and m["interrupted"] is False
    assert r.meta["run"]["spec"]["model"] == "single_link"  # provenance travels with the result


def test_record_rate_sets_the_thinning_from_dt():
    plan = plan_run(RunSpec.from_options(model="single_link", duration=1.0, dt=1e-4, record_rate=1000.0))
    assert plan.record_every == 10  # 1 / (1000 Hz * 1e-4 s)
    with pytest.raises(ConfigError, match="not both"):
        RunSpec.from_options(model="single_link", record_rate=1000.0, record_every=3)


@pytest.mark.parametrize("kwargs,match", [
    ({"model": "two_link_paper", "case": "a"}, "single-link case; this model has 2 flexible joints"),
    ({"model": "single_link", "bounds": "assumption3"}, "bounds 'assumption3' is unknown without a paper case"),
    ({"model": "single_link", "case": "a", "bounds": "design"}, "not available with a paper case"),
    ({"model": "single_link", "controller": "pd_gravity", "gains": "suggested"}, "not available for controller"),
    ({"model": "two_link_planar", "controller": "backstepping", "gains": "printed", "x3_law": "scaled"},
     "takes its gains from its own rule"),
])
def test_bad_run_specs_are_refused_with_the_reason(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        plan_run(RunSpec.from_options(**kwargs))
    with pytest.raises(ConfigError, match="reference 'ramp' is unknown; choose one of sinusoid, point_to_point"):
        ReferenceSpec("ramp")


def test_a_study_builds_named_readings_explicit_starts_and_wrapped_controllers():
    """What the experiment scripts need of the builder: the DSC reading "x4bar' in u" (DSCSpec.x4bar_feedforward),
    an explicit start state (a basin grid), a wrapper around the built controller, and with a paper case the
    backstepping knownB's B from the case's constants (J), as the paper-case studies use."""
    from fjr_mujoco.simulate import InitialState
    spec = RunSpec.from_options("single_link", case="b", duration=0.05, x4bar_feedforward=0.5, backend="python")
    assert spec.flat()["x4bar_feedforward"] == 0.5
    plan = plan_run(spec)
    assert plan.dsc_options.x4bar_feedforward == 0.5
    x0 = InitialState(np.array([0.3]), np.zeros(1), np.array([0.3]), np.zeros(1))
    calls = []

    def wrap(c):
        calls.append(c)
        return c

    run = build_run(plan, initial=x0, wrap=wrap)
    assert calls == [run.controller]
    assert run.simulate()["q1"][0, 0] == pytest.approx(0.3)
    with pytest.raises(ConfigError, match="x4bar_feedforward must be None or b2 > 0"):
        RunSpec.from_options("single_link", x4bar_feedforward=-1.0)
    knownb = build_run(RunSpec.from_options("single_link", controller="backstepping", case="b", law="knownB"))
    assert knownb.controller.law.B.tolist() == [0.5]  # the paper's J, not the MJCF rotor's 0.5 + 1e-9


def test_a_derived_law_can_be_designed_on_the_joint_ranges():
    """design_box "joint_ranges": the printed law's default box (every joint's own range) for a derived law too,
    instead of the box its reference visits."""
    from fjr_mujoco.design import design_box
    from fjr_mujoco.robot import load_robot
    ranges = design_box(load_robot("two_link_planar"))
    spec = RunSpec.from_options("two_link_planar", duration=0.1, dsc_law="feedforward_scaled")
    assert plan_run(spec).design.box.q_lo != ranges.q_lo  # the default: the visited box
    plan = plan_run(replace(spec, design_box="joint_ranges"))
    assert (plan.design.box.q_lo, plan.design.box.q_hi) == (ranges.q_lo, ranges.q_hi)
    with pytest.raises(ConfigError, match="design_box 'ranges' is unknown; give"):
        RunSpec.from_options("two_link_planar", design_box="ranges")


def test_interrupted_run_says_so_in_its_metrics():
    # progress per 1000 steps
    plan = plan_run(RunSpec.from_options("single_link", duration=2.0, case="a", backend="python"))
    calls = []

    def progress(t):
        calls.append(t)
        if len(calls) == 2:
            raise KeyboardInterrupt

    r = build_run(plan).simulate(progress=progress)
    m = metrics(r, t_transient=0.0)
    assert m["interrupted"] is True and m["diverged"] is False
    assert 0 < r.time[-1] < 2.0


def test_out_folder_that_cannot_be_made_is_refused_before_the_run(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    rc = main(["run", "single_link", "--duration", "50", "--out", str(blocker / "run")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and err.count("\n") == 1
    assert f"--out {blocker / 'run'}: cannot be written: '{blocker}' is a file, not a folder" in err


def test_unreachable_scheduler_is_one_line_naming_the_address(tmp_path, capsys, monkeypatch):
    import fjr_mujoco.sweep.runner as runner
    monkeypatch.setattr(runner, "SCHEDULER_TIMEOUT_S", 2)
    with socket.socket() as s:  # a free port with nothing listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    rc = main(["sweep", "examples/specs/moderate_uncertainty.toml", "--model", "single_link", "--samples", "1",
               "--scheduler", addr, "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and err.count("\n") == 1
    assert f"--scheduler {addr}: no Dask scheduler answered" in err


def test_stopped_run_reports_steps_done_of_planned(tmp_path, capsys):
    rc = main(["run", "single_link", "--initial", "rest", "--duration", "1", "--out", str(tmp_path)])
    out = capsys.readouterr()
    assert rc == 3
    assert "stopped after" in out.out and "of 1000 steps" in out.out
    assert "lower --transient" not in out.out  # the run stopped before the window: that is not the user's fix
    assert "dt = 0.001 s" in out.err


def test_second_run_into_the_same_folder_says_it_replaces(tmp_path, capsys):
    argv = ["run", "single_link", "--case", "a", "--duration", "0.2", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert "replacing" not in capsys.readouterr().out
    assert main(argv) == 0
    assert f"replacing the previous run in {tmp_path}" in capsys.readouterr().out


def test_models_are_listed_with_joints_and_description(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "single_link" in out and "n = 1" in out and "flexible-joint robot of the paper" in out
    assert "panda_flex" in out and "n = 7" in out


def test_gain_overrides_in_a_study_use_the_nominal_plan():
    """A gain study changes the controller's gains, never the nominal design or the time step."""
    cfg = SweepConfig(run=RunSpec.from_options("single_link", duration=0.1, bounds="paper"),
                      spec=parse_spec({"parameters": {"gain.c1": 2.0}}))
    from fjr_mujoco.sweep import build_sample
    run = build_sample(cfg, {"gain.c1": 2.0}, 0)
    assert run.controller.gains.c1 == 2.0
    assert run.plan.dt == nominal_plan(cfg).dt and nominal_plan(cfg).gains.c1 == 1.5
    assert cfg.with_run(duration=0.2).run.duration == 0.2


@pytest.mark.parametrize("name", ["pd_gravity", "torque_pd", "composite", "feedback_linearization",
                                  "command_filtered", "dsc_nonadaptive"])
def test_every_baseline_runs_from_the_command_line(name, tmp_path, capsys):
    """`fjr run MODEL --controller NAME` builds each baseline through the registry; model-based ones say so."""
    from fjr_mujoco.run import CONTROLLERS
    rc = main(["run", "two_link_paper", "--controller", name, "--duration", "0.5", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    assert ("is model-based: it uses the nominal model" in out) == CONTROLLERS[name].model_based
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["controller"] == name and np.isfinite(m["max_abs_error"])


def test_check_dt_reruns_the_same_controller_and_reports_in_metrics(tmp_path, capsys):
    """--check-dt reruns at dt / 2 with the same gains (the variant laws' gains depend on dt: the check must not
    re-tune them) and writes the verdict. Case a from the reference over 2 s: q1 moves by about 1e-3 rad between
    dt = 1 ms and 0.5 ms (first order in dt, tests/test_continuous_reference.py), so a 1e-2 rad tolerance is met
    and 1e-5 rad is not; from rest the run diverges at both steps and is never called converged."""
    base = ["run", "single_link", "--case", "a", "--duration", "2", "--check-dt"]
    assert main([*base, "--check-dt-tol", "1e-2", "--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    v, c = m["dt_check"], m["control_rate_check"]
    for w in (v, c):
        assert w["status"] == "converged" and [r["dt"] for r in w["runs"]] == [1e-3, 5e-4]
    # refining only the plant's step at the 1 ms control period moves q1 far less than refining the control
    # period with it (measured 8.3e-6 against 9.2e-4 rad): the single link's error at 1 ms is the zero-order
    # hold's, not the integrator's; a factor 10 between them is a wide margin on a factor 110
    assert v["max_q1_change"] < 0.1 * c["max_q1_change"]
    assert main([*base, "--check-dt-tol", "1e-4", "--out", str(tmp_path / "b")]) == 0
    m = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert m["control_rate_check"]["status"] == "changed" and m["dt_check"]["status"] == "converged"
    assert main([*base, "--initial", "rest", "--out", str(tmp_path / "c")]) == 3
    m = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert m["dt_check"]["status"] == "diverged" and m["control_rate_check"]["status"] == "diverged"
    assert main([*base[:-1], "--check-dt", "0.3", "--out", str(tmp_path / "d")]) == 2  # not 1/k: refused
    assert "must be 1/k" in capsys.readouterr().err
    plan = plan_run(RunSpec.from_options(model="two_link_planar", duration=0.1))
    half = plan.at_dt(plan.dt / 2)
    assert half.gains == plan.gains and half.dsc_options == plan.dsc_options and half.steps == 2 * plan.steps
    # the control period is the plan's (control_every steps; the arm's 1 kHz at dt 5e-4 s is 2 steps): without
    # holding it, the steps per period stay and the period halves; held, 4x the steps per period at dt / 4
    assert plan.control_every == 2 and half.control_every == plan.control_every
    held = plan.at_dt(plan.dt / 4, hold_control_period=True)
    assert held.control_every == 4 * plan.control_every and held.control_period == pytest.approx(plan.control_period)
    assert held.steps == 4 * plan.steps and held.gains == plan.gains
    with pytest.raises(ConfigError, match="whole number"):
        plan.at_dt(plan.dt * 0.3, hold_control_period=True)


def test_flat_holds_every_run_option():
    """RunSpec.flat() is the provenance of every run and the source of cache and resume keys (rule search, shipped
    designs, sweeps, compare): an option missing there would let two different runs share a key."""
    from fjr_mujoco.run import RUN_OPTIONS
    assert set(RunSpec(model="two_link_planar").flat()) == set(RUN_OPTIONS)
