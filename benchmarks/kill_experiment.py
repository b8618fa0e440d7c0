"""SIGKILL a sweep and a compare at a random moment, then rerun: no orphan workers, and the same table byte for byte.

For each command (a SAMPLES-sample ``fjr sweep`` and a ``fjr compare`` with a perturbed sweep per pair, both on the
single-link model with short runs and 2 workers): one uninterrupted reference run (its wall time, and when its
first pool worker appeared), then RUNS trials that each start the command into a fresh folder, wait for its first
pool worker, SIGKILL the ``fjr`` process (only it, not its workers) a time drawn uniformly from
[0, 0.95 * (reference wall time - reference pool start)] later, check that none of its pool workers is still
running 3 s after, rerun the same command to completion and compare its ``table.csv`` with the reference's.
Writes benchmarks/results/kill_experiment.md.

    PYTHONPATH=. python benchmarks/kill_experiment.py [--runs 10] [--samples 64] [--duration 0.5]
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples/specs/moderate_uncertainty.toml"
OUT = ROOT / "benchmarks/results/kill_experiment.md"
ORPHAN_WAIT_S = 3.0  # [s] after the kill: the workers poll their parent every 0.2 s (PR_SET_PDEATHSIG: at once)


def children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc)."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                stat = (p / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(p.name))
    return out


def running(pid: int) -> bool:
    """Alive and not a zombie (a zombie runs nothing; this container's PID 1 may never reap it)."""
    try:
        return (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]) != "Z"
    except OSError:
        return False


def commit() -> str:
    """The checkout's commit (short), '+' when it has uncommitted changes."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                           text=True).stdout.strip()
    return (head or "unknown") + ("+" if dirty else "")


def fjr(args: list[str], out: Path) -> list[str]:
    return [sys.executable, "-m", "fjr_mujoco", *args, "--out", str(out)]


def reference(args: list[str], out: Path) -> tuple[float, float]:
    """Run the command to the end: (wall time, time its first pool worker appeared) [s]."""
    t0 = time.monotonic()
    p = subprocess.Popen(fjr(args, out), stdout=subprocess.DEVNULL)
    pool = None
    while p.poll() is None:
        if pool is None and children(p.pid):
            pool = time.monotonic() - t0
        time.sleep(0.02)
    if p.returncode != 0:
        raise SystemExit(f"reference run failed: {' '.join(fjr(args, out))}")
    wall = time.monotonic() - t0
    return wall, wall if pool is None else pool


def trial(args: list[str], out: Path, delay: float) -> dict:
    """Start the command, SIGKILL it ``delay`` seconds after its first pool worker appeared, count surviving
    workers, rerun to the end."""
    p = subprocess.Popen(fjr(args, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    seen: set[int] = set()
    t0 = time.monotonic()
    while not seen and p.poll() is None:
        seen.update(children(p.pid))
        time.sleep(0.01)
    t_pool = time.monotonic()
    while time.monotonic() - t_pool < delay and p.poll() is None:
        seen.update(children(p.pid))  # the pool workers, while the parent lives
        time.sleep(0.02)
    kill_at = time.monotonic() - t0
    finished = p.poll() is not None
    if not finished:
        seen.update(children(p.pid))
        p.send_signal(signal.SIGKILL)
    p.wait()
    time.sleep(ORPHAN_WAIT_S)
    orphans = [pid for pid in seen if running(pid)]
    for pid in orphans:  # leave nothing behind on this machine
        os.kill(pid, signal.SIGKILL)
    t1 = time.monotonic()
    rc = subprocess.run(fjr(args, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True).returncode
    return {"kill_at": kill_at, "finished_before_kill": finished, "workers_seen": len(seen), "orphans": len(orphans),
            "rerun_rc": rc, "rerun_s": time.monotonic() - t1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--duration", type=float, default=0.5, help="simulated time of every run [s]")
    ap.add_argument("--seed", type=int, default=25, help="seed of the kill times")
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    commands = {
        "sweep": ["sweep", str(SPEC), "--model", "single_link", "--samples", str(a.samples), "--duration",
                  str(a.duration), "--workers", "2", "--no-figures", "--no-progress"],
        "compare": ["compare", "--models", "single_link", "--controllers", "dsc", "pd_gravity",
                    "--spec", str(SPEC), "--samples", "4", "--duration", str(a.duration), "--workers", "2"],
    }
    lines = ["# Kill experiment: SIGKILL at a random moment, then rerun", "",
             f"Written by `PYTHONPATH=. python benchmarks/kill_experiment.py --runs {a.runs} --samples {a.samples} "
             f"--duration {a.duration:g} --seed {a.seed}` at commit {commit()} on {platform.node() or 'this machine'} "
             f"({os.cpu_count()} cores, Python {platform.python_version()}).", "",
             "| command | reference wall [s] | reference pool start [s] | trials | killed before the end | "
             "workers seen | orphans | reruns exit 0 | table.csv byte-identical |",
             "|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory(prefix="fjr-kill-") as tmp:
        for name, args in commands.items():
            ref = Path(tmp) / f"{name}-ref"
            wall, pool = reference(args, ref)
            table = (ref / "table.csv").read_bytes()
            rows = []
            for k in range(a.runs):
                out = Path(tmp) / f"{name}-{k}"
                r = trial(args, out, float(rng.uniform(0.0, 0.95 * (wall - pool))))
                r["identical"] = (out / "table.csv").is_file() and (out / "table.csv").read_bytes() == table
                rows.append(r)
                print(f"{name} #{k}: kill at {r['kill_at']:.2f} s, {r['workers_seen']} workers seen, "
                      f"{r['orphans']} orphans, rerun rc {r['rerun_rc']}, identical {r['identical']}", flush=True)
            killed = sum(not r["finished_before_kill"] for r in rows)
            lines.append(f"| {name} | {wall:.1f} | {pool:.1f} | {len(rows)} | {killed} "
                         f"| {sum(r['workers_seen'] for r in rows)} | {sum(r['orphans'] for r in rows)} | "
                         f"{sum(r['rerun_rc'] == 0 for r in rows)} | {sum(r['identical'] for r in rows)} |")
    lines += ["", "Kill times: after the trial's first pool worker appeared, uniform in [0, 0.95 x (reference wall "
              "- reference pool start)], numpy default_rng(seed); a compare starts one pool for all its pairs. "
              "'workers seen': pool processes observed as children of the killed process (summed over the trials); "
              f"'orphans': those still running {ORPHAN_WAIT_S:g} s after the kill.", ""]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    from fjr_mujoco.atomic import write_text
    write_text(OUT, "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
