"""How sweep wall time grows with samples and workers (local ProcessPoolExecutor).

Runs the single-link model under examples/specs/moderate_uncertainty.toml for SAMPLES x WORKERS, each into a
fresh folder (no resume, no figures), and writes benchmarks/results/sweep_scaling.md with the wall time, the
time per sample and the parallel efficiency E = T(1 worker) / (W * T(W workers)) at the same sample count.

    PYTHONPATH=. python benchmarks/sweep_scaling.py [--samples 4 8 16] [--workers 1 2] [--duration 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import mujoco

from fjr_mujoco.sweep import SweepConfig, load_spec, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples/specs/moderate_uncertainty.toml"
OUT = ROOT / "benchmarks/results/sweep_scaling.md"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per sample (dt = 1 ms)")
    ap.add_argument("--repeats", type=int, default=2, help="best of this many runs")
    a = ap.parse_args()
    cfg = SweepConfig(model="single_link", spec=load_spec(SPEC), seed=0, duration=a.duration, transient=1.0)
    times: dict[tuple[int, int], float] = {}
    for n in a.samples:
        for w in a.workers:
            best = float("inf")
            for _ in range(a.repeats):
                with tempfile.TemporaryDirectory() as d:
                    t0 = time.perf_counter()
                    run_sweep(cfg, n, d, workers=w, progress=False, figures=False)
                    best = min(best, time.perf_counter() - t0)
            times[n, w] = best
            print(f"samples {n:3d} workers {w}: {best:.2f} s")
    lines = [
        "# Sweep scaling (local ProcessPoolExecutor)", "",
        f"Machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, Python "
        f"{platform.python_version()}, MuJoCo {mujoco.__version__}. Spec: `{SPEC.relative_to(ROOT)}` on "
        f"`single_link`, {a.duration:g} s simulated per sample (dt = 1 ms, {int(a.duration * 1000)} steps), "
        f"best of {a.repeats}. Wall time includes the pool start-up and writing the per-sample records and "
        f"table (no figures). Efficiency E = T(1) / (W T(W)) at the same sample count. Produced by "
        f"`benchmarks/sweep_scaling.py`. Some samples of this spec diverge and stop early, so sample costs are "
        f"uneven and, at small sample counts, the last sample's tail and the pool start-up limit the efficiency.",
        "",
        "| samples | workers | wall time [s] | per sample [s] | speed-up | efficiency |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for n in a.samples:
        for w in a.workers:
            t = times[n, w]
            t1 = times.get((n, 1))
            sp = f"{t1 / t:.2f}" if t1 else "-"
            ef = f"{t1 / (w * t):.2f}" if t1 else "-"
            lines.append(f"| {n} | {w} | {t:.2f} | {t / n:.3f} | {sp} | {ef} |")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
