"""fjr_mujoco.tune: the objective, the search space, resumption after a kill, the gains file."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fjr_mujoco.errors import ConfigError
from fjr_mujoco.result import Divergence, Result
from fjr_mujoco.run import RunSpec, plan_run
from fjr_mujoco.tune import (
    DIVERGENCE_PENALTY,
    REFUSED_SCORE,
    TuneConfig,
    evaluate,
    load_gains_file,
    plan_with_gains,
    run_worker,
    score_result,
    search_space,
    tune,
    write_gains_file,
)

ROOT = Path(__file__).resolve().parents[1]
# short runs on the readable loop: no kernel compilation inside a test
SPEC = RunSpec.from_options(model="single_link", controller="pd_gravity", duration=1.0, backend="python")


def test_objective_ranks_a_bad_gain_set_below_the_default():
    from dataclasses import replace
    base = plan_run(replace(SPEC, duration=2.0))  # window t >= 0.5 s
    default = evaluate(base, {})
    bad = evaluate(base, {"kp": 0.5, "kd": 20.0})  # a soft, overdamped motor loop: the link lags and sags
    assert default.reason == "ok" and bad.reason == "ok"
    assert default.value == pytest.approx(default.max_abs_error)
    assert bad.value > 1.5 * default.value  # measured 0.431 against 0.216 rad


def _result(diverged_at=None, t_end=2.0):
    t = np.linspace(0.0, t_end, 201)
    z = np.zeros((t.size, 1))
    sig = {"q1": z + 0.01, "qd": z, "u": z}
    dv = Divergence(time=diverged_at, signal="u", reason="|u| = 1e9 > 1e8") if diverged_at is not None else None
    return Result.from_run(t, sig, dt=0.01, joint_names=("j",), divergence=dv)


def test_score_penalises_divergence_by_the_time_survived():
    ok = score_result(_result(), transient=0.5, duration=2.0)
    early = score_result(_result(diverged_at=0.2, t_end=0.2), transient=0.5, duration=2.0)
    late = score_result(_result(diverged_at=1.5, t_end=1.5), transient=0.5, duration=2.0)
    assert ok.value == pytest.approx(0.01) and ok.reason == "ok"
    assert DIVERGENCE_PENALTY < late.value < early.value <= DIVERGENCE_PENALTY + 10.0
    assert early.value == pytest.approx(DIVERGENCE_PENALTY + 10.0 * (1 - 0.2 / 2.0))
    assert "diverged at t = 0.2 s" in early.reason


def test_plan_with_gains_equals_the_builder():
    base = plan_run(SPEC)
    fast = plan_with_gains(base, {"kp": 7.5})
    slow = plan_run(SPEC.with_gains({"kp": 7.5}))
    assert fast.gains == slow.gains and fast.spec == slow.spec
    assert fast.describe() == slow.describe()


def test_search_space_is_log_around_the_defaults():
    base = plan_run(RunSpec.from_options(model="two_link_paper", controller="pd_gravity", duration=1.0))
    space = {p.name: p for p in search_space(base.gains)}
    kd = base.gains.kd  # per joint: one scalar for every joint, over both joints' decades
    assert space["kd"].per_joint and space["kd"].low == pytest.approx(min(kd) / 10)
    assert space["kd"].high == pytest.approx(max(kd) * 10)
    with pytest.raises(ConfigError, match="unknown gain\\(s\\) c1 in params; gains of PDGravityGains: kp, kd"):
        search_space(base.gains, params=("c1",))
    with pytest.raises(ConfigError, match="spread must be > 1"):
        search_space(base.gains, spread=0.5)


def _trials(storage, cfg):
    import optuna
    study = optuna.load_study(study_name=cfg.study_name(), storage=f"sqlite:///{storage}")
    return study, [t for t in study.get_trials() if t.state == optuna.trial.TrialState.COMPLETE]


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_resume_after_a_killed_trial_loses_nothing_and_matches_the_uninterrupted_study(tmp_path):
    cfg = TuneConfig(spec=SPEC, budget=8, seed=5, n_startup_trials=3)  # TPE proper from the 4th trial
    run_worker(cfg, str(tmp_path / "a.db"))
    _, ref = _trials(tmp_path / "a.db", cfg)
    assert len(ref) == 8 and ref[0].user_attrs.get("fjr:default")  # the defaults are the first trial
    # the same study, interrupted: 4 trials, then a worker dies inside its 5th trial (left RUNNING)
    b = tmp_path / "b.db"
    assert run_worker(cfg, str(b), stop_after=4) == 4
    study, _ = _trials(b, cfg)
    from fjr_mujoco.tune import make_sampler
    space = search_space(plan_run(SPEC).gains)
    study.sampler = make_sampler(cfg, space)
    killed = study.ask()
    for p in space:
        killed.suggest_float(p.name, p.low, p.high, log=True)
    study._storage.set_trial_system_attr(killed._trial_id, "fjr:worker", f"{os.uname().nodename}:{_dead_pid()}")
    run_worker(cfg, str(b))  # resumes: the stale trial is marked FAIL and redone
    study, got = _trials(b, cfg)
    assert len(got) == 8
    assert [t.params for t in got] == [t.params for t in ref]
    assert [t.value for t in got] == [t.value for t in ref]
    failed = [t for t in study.get_trials() if t.state.name == "FAIL"]
    assert [t.number for t in failed] == [killed.number]


def test_trial_orphaned_before_its_worker_was_recorded_is_failed_by_the_next_worker(tmp_path):
    """A kill between Optuna creating a trial and the sampler recording its worker leaves a RUNNING trial with no
    owner (seen once under load 15: the kill -9 test below then found it RUNNING). The next worker fails it when it
    is done: it was created before that worker started, and any live worker records itself within milliseconds.
    Without ``orphaned_before`` it stays RUNNING for 60 s (the age rule alone)."""
    import optuna
    cfg = TuneConfig(spec=SPEC, budget=3, seed=5, n_startup_trials=3)
    db = tmp_path / "o.db"
    assert run_worker(cfg, str(db), stop_after=1) == 1
    study, _ = _trials(db, cfg)
    orphan = study._storage.create_new_trial(study._study_id)  # RUNNING, no fjr:worker attribute
    run_worker(cfg, str(db))
    study, done = _trials(db, cfg)
    assert len(done) == 3
    states = {t._trial_id: t.state for t in study.get_trials()}
    assert states[orphan] == optuna.trial.TrialState.FAIL


def test_kill_9_mid_study_then_rerun_completes_the_budget(tmp_path):
    out, db = tmp_path / "g.json", tmp_path / "g.db"
    cmd = [sys.executable, "-m", "fjr_mujoco.cli", "tune", "single_link", "--controller", "pd_gravity",
           "--budget", "7", "--duration", "1", "--set", "backend=python", "--storage", str(db), "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import sqlite3
    t0, n = time.time(), 0
    while time.time() - t0 < 60 and proc.poll() is None:
        time.sleep(0.2)
        if db.exists():
            try:
                with sqlite3.connect(db) as con:
                    n = con.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
            except sqlite3.Error:
                continue
            if n >= 3:
                break
    assert proc.poll() is None, "the study finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "resumed:" in done.stdout
    rec = json.loads(out.read_text())
    assert rec["trials"]["complete"] == 7  # the budget, none lost: the killed run's trials are kept
    with sqlite3.connect(db) as con:
        states = dict(con.execute("select state, count(*) from trials group by state").fetchall())
    assert states.get("COMPLETE") == 7 and states.get("RUNNING", 0) == 0


def test_gains_file_round_trips_and_refuses_another_model(tmp_path):
    cfg = TuneConfig(spec=SPEC, budget=2, seed=0)
    res = tune(cfg, tmp_path / "s.db", command="fjr tune single_link --controller pd_gravity --budget 2")
    path = write_gains_file(tmp_path / "gains.json", res.record)
    rec = json.loads(path.read_text())
    for key in ("model", "controller", "objective", "budget", "seed", "command", "gains", "value"):
        assert key in rec
    gains = load_gains_file(path, "single_link", "pd_gravity")
    assert gains == rec["gains"] and set(gains) == {"kp", "kd"}
    # the file's gains reproduce the tuned value through the run builder
    again = evaluate(plan_run(SPEC), gains)
    assert again.value == pytest.approx(rec["value"], rel=1e-12)
    assert load_gains_file(path, str(ROOT / "models" / "single_link" / "scene.xml"), "pd_gravity") == gains
    with pytest.raises(ConfigError, match=f"--gains-file {path}: tuned for model 'single_link', not "
                                          "'two_link_paper'"):
        load_gains_file(path, "two_link_paper", "pd_gravity")
    with pytest.raises(ConfigError, match="tuned for controller 'pd_gravity', not 'dsc'"):
        load_gains_file(path, "single_link", "dsc")
    (tmp_path / "bad.json").write_text('{"gains": {}}')
    with pytest.raises(ConfigError, match="bad.json: not a gains file of fjr tune"):
        load_gains_file(tmp_path / "bad.json", "single_link", "pd_gravity")


def test_cli_run_refuses_a_mismatched_gains_file(tmp_path, capsys):
    from fjr_mujoco.cli import main
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"model": "single_link", "controller": "pd_gravity", "gains": {"kp": 1.0}}))
    rc = main(["run", "two_link_paper", "--controller", "pd_gravity", "--gains-file", str(f), "--out",
               str(tmp_path / "run")])
    assert rc == 2
    assert "tuned for model 'single_link', not 'two_link_paper'" in capsys.readouterr().err


def test_cli_set_refuses_unknown_fields():
    from fjr_mujoco.cli.tune import spec_overrides
    assert spec_overrides(["dt=5e-4", "design_box=[-1, 1]", "dsc_law=printed"]) == {
        "dt": 5e-4, "design_box": (-1, 1), "dsc_law": "printed"}
    with pytest.raises(ConfigError, match="--set torque: not a RunSpec field; choose one of case, dt"):
        spec_overrides(["torque=3"])
    assert REFUSED_SCORE > DIVERGENCE_PENALTY + 10.0
