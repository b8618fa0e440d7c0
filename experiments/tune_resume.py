"""Does a killed and resumed ``fjr tune`` give the gains of an uninterrupted one? (issue 23)

Runs the same study three ways on MODEL / CONTROLLER: (A) BUDGET trials uninterrupted; (B) the same command
killed with SIGKILL inside the trial after the first KILL_AT complete ones (left RUNNING in the SQLite file),
then rerun to the end; (C) the same as B with Optuna's plain seeded sampler (``TPESampler(seed=SEED)`` made
once per process) instead of fjr_mujoco.tune's per-trial seeding, to show what the per-trial seeding buys. It
compares the completed trials' parameters, in order, and the best gains, and writes docs/results/tune_resume.md.

    PYTHONPATH=. python experiments/tune_resume.py [--budget 30] [--kill-at 15]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MODEL = "two_link_paper"
CONTROLLER = "pd_gravity"
BUDGET = 30  # complete trials
KILL_AT = 15  # complete trials before the SIGKILL, which lands inside the next trial
SEED = 0
DURATION = 3.0  # [s] per trial (the fjr tune default)
ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "tune_resume.md"

_PLAIN = """
import sys, optuna, fjr_mujoco.tune as t
t.make_sampler = lambda cfg, space: optuna.samplers.TPESampler(seed=cfg.seed, n_startup_trials=cfg.n_startup_trials)
from fjr_mujoco.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _cmd(db: Path, out: Path, budget: int, plain: bool) -> list[str]:
    head = [sys.executable, "-c", _PLAIN] if plain else [sys.executable, "-m", "fjr_mujoco.cli"]
    return head + ["tune", MODEL, "--controller", CONTROLLER, "--budget", str(budget), "--seed", str(SEED),
                   "--duration", str(DURATION), "--storage", str(db), "--out", str(out)]


def _mid_trial(db: Path, kill_at: int) -> bool:
    """At least ``kill_at`` trials COMPLETE and the next one RUNNING (so the kill lands inside a trial)."""
    try:
        with sqlite3.connect(db) as con:
            st = dict(con.execute("select state, count(*) from trials group by state").fetchall())
    except sqlite3.Error:
        return False
    return st.get("COMPLETE", 0) >= kill_at and st.get("RUNNING", 0) >= 1


def _states(db: Path) -> dict:
    with sqlite3.connect(db) as con:
        return dict(con.execute("select state, count(*) from trials group by state").fetchall())


def _trials(db: Path) -> list[dict]:
    """The COMPLETE trials' parameters, in trial order."""
    with sqlite3.connect(db) as con:
        rows = con.execute("select t.number, p.param_name, p.param_value from trials t join trial_params p on "
                           "p.trial_id = t.trial_id where t.state = 'COMPLETE' order by t.number").fetchall()
    out: dict[int, dict] = {}
    for num, name, val in rows:
        out.setdefault(num, {})[name] = val
    return [out[k] for k in sorted(out)]


def run(tmp: Path, name: str, budget: int, kill_at: int | None, plain: bool, env: dict) -> dict:
    db, out = tmp / f"{name}.db", tmp / f"{name}.json"
    t0 = time.perf_counter()
    info: dict = {"name": name}
    if kill_at is not None:
        p = subprocess.Popen(_cmd(db, out, budget, plain), cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        while p.poll() is None and not _mid_trial(db, kill_at):
            time.sleep(0.01)
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        info["at_kill"] = _states(db)
    done = subprocess.run(_cmd(db, out, budget, plain), cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{name}: fjr tune failed:\n{done.stderr}")
    info["wall_s"] = time.perf_counter() - t0
    info["record"] = json.loads(out.read_text())
    info["trials"] = _trials(db)
    info["states"] = _states(db)
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=BUDGET)
    ap.add_argument("--kill-at", type=int, default=KILL_AT)
    a = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        A = run(tmp, "uninterrupted", a.budget, None, False, env)
        B = run(tmp, "killed_resumed", a.budget, a.kill_at, False, env)
        A0 = run(tmp, "plain_uninterrupted", a.budget, None, True, env)
        C = run(tmp, "plain_killed_resumed", a.budget, a.kill_at, True, env)

    def first_diff(x, y):
        return next((i for i, (p, q) in enumerate(zip(x["trials"], y["trials"], strict=False)) if p != q), None)

    lines = [
        "# fjr tune: a killed and resumed study against an uninterrupted one",
        "",
        f"Written by `PYTHONPATH=. python experiments/tune_resume.py --budget {a.budget} --kill-at {a.kill_at}` "
        f"({MODEL}, {CONTROLLER}, TPE, seed {SEED}, {DURATION:g} s runs; the kill is a SIGKILL inside the trial "
        f"after the first {a.kill_at} complete ones, then the same command is rerun).",
        "",
        "| study | sampler seeding | at the kill (trial states) | after the rerun | complete trials identical to "
        "the uninterrupted study's | best gains | best value [rad] | wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row, ref, seeding in ((A, A, "per trial (fjr)"), (B, A, "per trial (fjr)"),
                              (A0, A0, "plain TPESampler(seed)"), (C, A0, "plain TPESampler(seed)")):
        d = first_diff(row, ref)
        same = "all" if d is None and len(row["trials"]) == len(ref["trials"]) else f"first {d}"
        g = ", ".join(f"{k} = {v:.6g}" for k, v in row["record"]["gains"].items())
        lines.append(f"| {row['name']} | {seeding} | {row.get('at_kill', '-')} | {row['states']} | {same} | {g} | "
                     f"{row['record']['value']:.6g} | {row['wall_s']:.1f} |")
    same_best = A["record"]["gains"] == B["record"]["gains"]
    lines += ["", f"Per-trial seeding: the resumed study's best gains are {'identical to' if same_best else 'NOT'} "
              "the uninterrupted study's" + (" (bit for bit)." if same_best else "."),
              "The plain sampler restarts its random stream in the rerun, so its trials after the kill differ "
              "from the uninterrupted study's (the table's 'first N': the index of the first differing complete "
              "trial). Its stale RUNNING trial stays RUNNING: only fjr's sampler records the worker's process id, "
              "by which a rerun recognises the trial of a dead worker.", ""]
    OUT.write_text("\n".join(lines))
    print("\n".join(lines))
    print(f"wrote {OUT}")
    return 0 if same_best else 1


if __name__ == "__main__":
    sys.exit(main())
