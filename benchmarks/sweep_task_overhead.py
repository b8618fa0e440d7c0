"""Per-task overhead of a sweep on the local process pool and on a local Dask cluster (run by hand).

The same samples are run with one sample per task (``--batch 1``) and with BATCH per task; samples of
examples/specs/moderate_uncertainty.toml (sensor noise: each runs compiled on its own whatever the batch, so the
per-sample work is the same in both) of 10 ms each, so that the difference is the cost of a task: submit (the sweep's
settings pickled and sent), schedule, return the records, write one records file. Per-task overhead =
(T(batch 1) - T(batch BATCH)) / (tasks(batch 1) - tasks(batch BATCH)). Each figure is the best of REPEATS, with the
1-minute load average beside it. Writes benchmarks/results/sweep_task_overhead.md.

    PYTHONPATH=. python benchmarks/sweep_task_overhead.py [--samples 384] [--batch 16] [--workers 2]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import mujoco

from fjr_mujoco.run import RunSpec
from fjr_mujoco.sweep import SweepConfig, load_spec, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples/specs/moderate_uncertainty.toml"
OUT = ROOT / "benchmarks/results/sweep_task_overhead.md"


def timed(cfg, n, batch, repeats, **kw) -> tuple[float, float]:
    best, ld = math.inf, 0.0
    for _ in range(repeats):
        d = tempfile.mkdtemp(prefix="fjr-task-overhead-")
        ld = max(ld, os.getloadavg()[0])
        t0 = time.perf_counter()
        run_sweep(cfg, n, d, progress=False, figures=False, batch=batch, **kw)
        best = min(best, time.perf_counter() - t0)
        ld = max(ld, os.getloadavg()[0])
        shutil.rmtree(d)
    return best, ld


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=384)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    cfg = SweepConfig(run=RunSpec(model="single_link", duration=0.01, transient=0.0), spec=load_spec(SPEC), seed=0)
    rows = []
    executors = [("process pool", lambda: {"workers": a.workers}, None)]
    try:
        import distributed
        executors.append(("Dask LocalCluster", None, distributed))
    except ImportError:
        print("dask.distributed is not installed: the process pool only")
    for name, kw, dist in executors:
        cluster = None
        if dist is not None:
            cluster = dist.LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                        dashboard_address=None)
            kw = (lambda addr: lambda: {"scheduler": addr})(cluster.scheduler_address)
        try:
            timed(cfg, 2 * a.workers, 1, 1, **kw())  # warm up (a Dask worker keeps its imports between sweeps)
            t1, l1 = timed(cfg, a.samples, 1, a.repeats, **kw())
            tb, lb = timed(cfg, a.samples, a.batch, a.repeats, **kw())
        finally:
            if cluster is not None:
                cluster.close()
        n1, nb = a.samples, math.ceil(a.samples / a.batch)
        per_task = (t1 - tb) / (n1 - nb)
        rows.append((name, t1, l1, tb, lb, per_task))
        print(f"{name}: batch 1 {t1:.2f} s, batch {a.batch} {tb:.2f} s, per task {per_task * 1e3:.2f} ms "
              f"(load {l1:.2f}, {lb:.2f})")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    lines = ["# Per-task overhead of a sweep", "",
             f"Written by `PYTHONPATH=. python benchmarks/sweep_task_overhead.py --samples {a.samples} --batch "
             f"{a.batch} --workers {a.workers} --repeats {a.repeats}` at commit {commit}, MuJoCo "
             f"{mujoco.__version__}, {os.cpu_count()} cores (shared: load beside each figure; above "
             f"{os.cpu_count()} the times are upper bounds). {a.samples} samples of "
             f"`{SPEC.relative_to(ROOT)}` on `single_link`, 10 ms simulated each (the per-sample work is the same "
             f"at any batch: sensor noise runs each sample on its own), {a.workers} workers, best of {a.repeats}, "
             f"warm workers for Dask (a LocalCluster, processes, one thread each), fresh pool per sweep for the "
             f"process pool (its start-up is in both times and cancels). Per task = (T(batch 1) - T(batch "
             f"{a.batch})) / ({a.samples} - {math.ceil(a.samples / a.batch)} tasks).", "",
             f"| executor | batch 1 [s] | load | batch {a.batch} [s] | load | per-task overhead [ms] |",
             "|---|---:|---:|---:|---:|---:|"]
    for name, t1, l1, tb, lb, pt in rows:
        lines.append(f"| {name} | {t1:.2f} | {l1:.2f} | {tb:.2f} | {lb:.2f} | {pt * 1e3:.2f} |")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
