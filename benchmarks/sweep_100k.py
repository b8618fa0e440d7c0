"""A 100,000-sample single-link sweep through the command line, with its memory over time (run by hand).

Runs ``python -m fjr_mujoco sweep SPEC --model single_link --samples N --duration T --workers W`` in a fresh folder,
samples the resident memory (VmRSS from /proc) of the command and of all its worker processes once a second, and
writes benchmarks/results/sweep_100k.md: the command, the commit, the wall time, the rate the command printed,
the peak memory of the process tree and its course over the run, the load average beside each sample.

``--kill-at F`` also proves the resume at this size: the command is killed (SIGKILL of its process group) once
F * N samples are stored, then the same command is run again; the table says how many samples the kill lost (tasks
in flight) and that the second run ran exactly the rest.

    PYTHONPATH=. python benchmarks/sweep_100k.py [--samples 100000] [--duration 1] [--workers 2] [--kill-at 0.3]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples/specs/moderate_uncertainty.toml"
OUT = ROOT / "benchmarks/results/sweep_100k.md"
POLL_S = 1.0  # [s] memory sampling period


def plant_toml() -> str:
    """PLANT_SPEC (benchmarks/sweep_scaling.py, beside this script: on the path of a script run as
    ``python benchmarks/sweep_100k.py``) as TOML."""
    from sweep_scaling import PLANT_SPEC

    def val(v):
        return "{" + ", ".join(f"{k} = {json.dumps(x)}" for k, x in v.items()) + "}"

    lines = [f"description = {json.dumps(PLANT_SPEC['description'])}", "", "[parameters]"]
    for group, params in PLANT_SPEC["parameters"].items():
        lines += [f"{group}.{k} = {val(v)}" for k, v in params.items()]
    return "\n".join(lines) + "\n"


def spec_shown_note() -> str:
    return ("`PLANT_SPEC` of benchmarks/sweep_scaling.py, the plant part of "
            "examples/specs/moderate_uncertainty.toml without its sensor noise, so a task's samples share one "
            "mujoco.batch")


def tree_rss(pid: int) -> tuple[int, int, int]:
    """(bytes of resident memory summed over ``pid`` and its descendants, number of processes, bytes of ``pid``
    alone)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(d))
    total, n, own, stack = 0, 0, 0, [pid]
    while stack:
        p = stack.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                m = re.search(r"^VmRSS:\s+(\d+) kB", f.read(), re.M)
        except OSError:
            continue
        if m:
            total += int(m.group(1)) * 1024
            n += 1
            own = own or (int(m.group(1)) * 1024 if p == pid else 0)
        stack.extend(children.get(p, []))
    return total, n, own


def stored(out: Path) -> int:
    """Samples stored so far (from the records files' names)."""
    n = 0
    for p in (out / "records").glob("*.jsonl"):
        a, b = p.stem.split("-")
        n += int(b) - int(a) + 1
    return n


def run(cmd: list[str], out: Path, trace: list, t_origin: float, kill_at: int | None) -> tuple[int, str, float]:
    """Run ``cmd`` while sampling its memory into ``trace`` (t [s], rss [B], processes, load, stored); returns
    (exit status, its stdout, wall time [s]). With ``kill_at``: SIGKILL once that many samples are stored."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as log:
        p = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.DEVNULL, start_new_session=True)
        while p.poll() is None:
            rss, n, own = tree_rss(p.pid)
            done = stored(out)
            trace.append((time.perf_counter() - t_origin, rss, n, os.getloadavg()[0], done, own))
            if kill_at is not None and done >= kill_at:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
                break
            time.sleep(POLL_S)
        log.seek(0)
        return p.returncode, log.read(), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per sample")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--spec", default="plant",
                    help="a spec file, or 'plant' (default): benchmarks/sweep_scaling.py's PLANT_SPEC, the plant part "
                         "of examples/specs/moderate_uncertainty.toml (no sensor noise: a task's samples share one "
                         "mujoco.batch), written to a TOML file in the sweep's parent folder")
    ap.add_argument("--kill-at", type=float, default=None, metavar="F", help="kill at this fraction, then resume")
    ap.add_argument("--results", default=str(OUT), help=f"the page to write (default {OUT.relative_to(ROOT)})")
    ap.add_argument("--out", default=None, help="sweep folder (default: a temporary one, removed at the end)")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="fjr-sweep-100k-")) / "sweep"
    spec_shown = a.spec
    if a.spec == "plant":
        out.parent.mkdir(parents=True, exist_ok=True)
        a.spec = str(out.parent / "plant_spec.toml")
        Path(a.spec).write_text(plant_toml())
        spec_shown = "PLANT_SPEC.toml"
    cmd = [sys.executable, "-m", "fjr_mujoco", "sweep", a.spec, "--model", "single_link", "--samples",
           str(a.samples), "--duration", f"{a.duration:g}", "--workers", str(a.workers), "--batch", str(a.batch),
           "--out", str(out), "--no-progress"]
    shown = ["fjr", *cmd[3:]]
    shown[shown.index(a.spec)] = spec_shown if spec_shown != a.spec else os.path.relpath(a.spec, ROOT)
    shown[shown.index(str(out))] = "DIR"
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    trace: list = []
    t_origin = time.perf_counter()
    runs = []
    kill = int(a.kill_at * a.samples) if a.kill_at else None
    if kill is not None:
        rc, text, wall = run(cmd, out, trace, t_origin, kill)
        runs.append(("killed", rc, text, wall, stored(out)))
    rc, text, wall = run(cmd, out, trace, t_origin, None)
    runs.append(("complete" if kill is None else "resumed", rc, text, wall, stored(out)))
    print(text)
    if rc != 0:
        raise SystemExit(f"the sweep failed with exit status {rc}:\n{text}")
    peak = max(t[1] for t in trace)
    lines = [
        f"# A {a.samples:,}-sample sweep: wall time, rate, memory", "",
        f"Written by `PYTHONPATH=. python benchmarks/sweep_100k.py --samples {a.samples} --duration {a.duration:g} "
        f"--workers {a.workers} --batch {a.batch}{f' --kill-at {a.kill_at:g}' if kill else ''}"
        f"{'' if Path(a.results).resolve() == OUT.resolve() else ' --results ' + os.path.relpath(a.results, ROOT)}` "
        f"at commit "
        f"{commit}, on {os.cpu_count()} cores (shared: the load average is beside every figure; above "
        f"{os.cpu_count()} the times are upper bounds).", "",
        f"Command: `{' '.join(shown)}` ({a.duration:g} s simulated per sample"
        f"{', shorter than the 5 s of the throughput benchmark, to fit the time available' if a.duration < 5 else ''}"
        f"{'; PLANT_SPEC.toml: ' + spec_shown_note() if spec_shown == 'PLANT_SPEC.toml' else ''}"
        f").", "",
        "| run | exit | wall [s] | samples stored after it | what the command printed |",
        "|---|---:|---:|---:|---|",
    ]
    for name, rc_, text_, wall_, n_ in runs:
        said = " ".join(ln.strip() for ln in text_.splitlines() if ln.startswith("fjr sweep: ran"))
        lines.append(f"| {name} | {rc_} | {wall_:.0f} | {n_} | {said or '-'} |")
    loads = [t[3] for t in trace]
    lines += ["", f"Peak resident memory of the process tree (command + workers, VmRSS summed, sampled every "
                  f"{POLL_S:g} s): **{peak / 2**20:.0f} MiB**. Load average over the run: min {min(loads):.2f}, "
                  f"max {max(loads):.2f}.", "",
              "| t [s] | samples stored | RSS, all processes [MiB] | of which the command [MiB] | processes | "
              "load (1 min) |",
              "|---:|---:|---:|---:|---:|---:|"]
    step = max(1, len(trace) // 40)
    for t, rss, n, ld, done, own in trace[::step] + ([trace[-1]] if (len(trace) - 1) % step else []):
        lines.append(f"| {t:.0f} | {done} | {rss / 2**20:.0f} | {own / 2**20:.0f} | {n} | {ld:.2f} |")
    res = Path(a.results)
    res.parent.mkdir(parents=True, exist_ok=True)
    res.write_text("\n".join(lines) + "\n")
    print(f"wrote {res}")
    if not a.out:
        shutil.rmtree(out.parent)


if __name__ == "__main__":
    main()
