"""Sweep throughput against open-loop MuJoCo stepping, and how sweep wall time grows with samples and workers.

Section 1 (the issue-26 figure): ``run_sweep`` of SAMPLES perturbed single-link samples, DURATION s each, on a pool
of WORKERS processes, ``--batch`` BATCH, no figures; against ``mujoco.rollout`` stepping the same perturbed models
open loop (zero torque) on WORKERS threads. Two specs: PLANT_SPEC (the plant part of
examples/specs/moderate_uncertainty.toml, no sensor noise, so every sample compiles and a task's samples share one
``mujoco.batch``) and moderate_uncertainty.toml itself (noise: batched too, each sample's own stream). Start-up is
left out by construction: the pool is started and its workers set up (imports, nominal design, compiled law, model
copies) by a warm-up sweep of the same settings, then the timed sweeps run on the warm pool. A sample that diverges
stops early in the sweep, so the open-loop time is taken for the steps the sweep really took: (rollout time per
member-step) x (sum over samples of t_end / dt). Ratio = open-loop time / sweep time: 1 means the sweep costs what
bare stepping costs.
Section 2: wall time for samples x workers of examples/specs/moderate_uncertainty.toml (sensor noise, batched) and the
parallel efficiency E = T(1 worker) / (W T(W workers)).

Every measurement prints the 1-minute load average (os.getloadavg) before and after it: on a shared machine a load
above the cores' number means the times are upper bounds. Writes benchmarks/results/sweep_scaling.md.

    PYTHONPATH=. python benchmarks/sweep_scaling.py [--samples 64] [--workers 2] [--duration 5] [--repeats 3]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import shutil
import subprocess
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

from fjr_mujoco.run import RunSpec
from fjr_mujoco.sweep import SweepConfig, build_sample, load_spec, nominal_plan, parse_spec, resolve, run_sweep, sample

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples/specs/moderate_uncertainty.toml"
OUT = ROOT / "benchmarks/results/sweep_scaling.md"
REL20 = {"dist": "uniform_rel", "range": 0.2}
#: moderate_uncertainty.toml without its sensor noise and quantisation (nonideal.*)
PLANT_SPEC = {"description": "single link: +-20 % drive and link parameters, small payload, f1 = a cos q1",
              "parameters": {"joint1": {"stiffness": REL20, "rotor_inertia": REL20, "motor_damping": REL20,
                                        "link_mass_scale": {"dist": "uniform", "low": 0.8, "high": 1.2},
                                        "link_damping": {"dist": "uniform", "low": 0.0, "high": 0.2},
                                        "f1_cos": {"dist": "normal", "mean": 0.0, "std": 0.1}},
                             "payload": {"mass": {"dist": "uniform", "low": 0.0, "high": 0.1}}}}


def load() -> float:
    return os.getloadavg()[0]


def timed_sweep(cfg: SweepConfig, n: int, workers: int, batch: int) -> tuple[float, Path]:
    d = Path(tempfile.mkdtemp(prefix="fjr-sweep-bench-"))
    t0 = time.perf_counter()
    run_sweep(cfg, n, d, workers=workers, progress=False, figures=False, batch=batch)
    return time.perf_counter() - t0, d


def steps_taken(folder: Path, dt: float) -> int:
    """Physics steps the sweep's samples took (t_end / dt each; an invalid sample none)."""
    with open(folder / "table.csv") as f:
        return sum(int(round(float(r["t_end"]) / dt)) for r in csv.DictReader(f) if r["t_end"] != "nan")


def rollout_time(cfg: SweepConfig, n: int, threads: int, repeats: int) -> float:
    """[s] best of ``repeats``: mujoco.rollout stepping the n samples' perturbed models open loop (zero torque)
    for the full duration on ``threads`` threads (persistent pool; building the models is not timed)."""
    models = [build_sample(cfg, sample(cfg.spec, cfg.seed, i), i).robot.model for i in range(n)]
    steps = int(round(cfg.run.duration / float(models[0].opt.timestep)))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.empty((n, mujoco.mj_stateSize(models[0], spec)))
    for i, m in enumerate(models):
        mujoco.mj_getState(m, mujoco.MjData(m), x0[i], spec)
    ctrl = np.zeros((n, steps, models[0].nu))
    datas = [mujoco.MjData(models[0]) for _ in range(threads)]
    best = float("inf")
    with mujoco.rollout.Rollout(nthread=threads) as ro:
        ro.rollout(models, datas, x0, ctrl[:, :10])  # warm up
        for _ in range(repeats):
            t0 = time.perf_counter()
            ro.rollout(models, datas, x0, ctrl)
            best = min(best, time.perf_counter() - t0)
    return best


def section_throughput(a, lines: list[str], which: str) -> None:
    spec = parse_spec(PLANT_SPEC, "PLANT_SPEC") if which == "plant" else load_spec(SPEC)
    cfg = SweepConfig(run=RunSpec(model="single_link", duration=a.duration, transient=1.0), spec=spec, seed=0)
    plan = nominal_plan(cfg)
    cfg_r = SweepConfig(**{**cfg.__dict__, "spec": resolve(cfg.spec, plan.robot, plan.gains)})
    dt = float(plan.dt)
    rows = []
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        # start-up, paid once and left out: the workers import, design the nominal plan, load the compiled law and
        # make their model copies on a warm-up sweep of the same settings (one sample per task, 2 per worker)
        d = tempfile.mkdtemp(prefix="fjr-sweep-bench-")
        t0 = time.perf_counter()
        run_sweep(cfg, 2 * a.workers, d, executor=pool, progress=False, figures=False, batch=1)
        t_warm = time.perf_counter() - t0
        shutil.rmtree(d)
        for rep in range(a.repeats):
            l0 = load()
            d = Path(tempfile.mkdtemp(prefix="fjr-sweep-bench-"))
            t0 = time.perf_counter()
            run_sweep(cfg, a.samples, d, executor=pool, progress=False, figures=False, batch=a.batch)
            t_sweep = time.perf_counter() - t0
            l1 = load()
            t_roll_full = rollout_time(cfg_r, a.samples, a.workers, 1)
            l2 = load()
            n_steps = steps_taken(d, dt)
            shutil.rmtree(d)
            per_step = t_roll_full / (a.samples * int(round(a.duration / dt)))
            t_open = per_step * n_steps
            ratio = t_open / t_sweep
            rows.append((t_sweep, t_roll_full, n_steps, t_open, ratio, (l0, l1, l2)))
            print(f"{which} repeat {rep}: sweep {t_sweep:.2f} s (warm-up {t_warm:.2f} s), rollout {t_roll_full:.2f} s "
                  f"({per_step * 1e6:.2f} us per member-step), steps {n_steps}, ratio {ratio:.2f}, "
                  f"load {l0:.2f}/{l1:.2f}/{l2:.2f}")
    what = (f"the plant part of `{SPEC.relative_to(ROOT)}` (no sensor noise: every sample compiles and a task's "
            f"{a.batch} samples step as one `mujoco.batch`)" if which == "plant" else
            f"`{SPEC.relative_to(ROOT)}` itself (sensor noise and quantisation: a task's {a.batch} samples step "
            f"as one `mujoco.batch` too, each drawing its noise from its own seeded stream between the batch's "
            f"chunks)")
    lines += [
        f"## 1{'ab'[which != 'plant']}. Throughput against open-loop stepping, {which} spec ({a.samples} samples, "
        f"{a.duration:g} s, {a.workers} workers)", "",
        f"`run_sweep` of {a.samples} samples of {what} on `single_link`, {a.duration:g} s each (dt = {dt * 1e3:g} "
        f"ms), `--batch {a.batch}`, no figures, on a pool of {a.workers} worker processes that a warm-up sweep of the "
        f"same settings started ({t_warm:.2f} s: imports, nominal design, compiled law, model copies; this is the "
        f"start-up left out); the timed sweep includes everything else (sampling, building the perturbed plants, "
        f"stepping, metrics, the records files, table.csv and summary.json). Open loop: `mujoco.rollout` of the same "
        f"{a.samples} perturbed models, zero torque, {a.workers} threads, persistent pool, over the steps the sweep "
        f"took (a diverged sample stops early). Ratio = open-loop time / sweep time (1: the sweep costs what bare "
        f"stepping costs). Load: 1-minute load average before the sweep / after it / after the rollout "
        f"({os.cpu_count()} cores; above that the machine was shared and the times are upper bounds).", "",
        "| repeat | sweep [s] | rollout, full duration [s] | steps taken | open loop, same steps [s] | ratio "
        "| samples/s | load |",
        "|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for k, (ts, tr, ns, to, ratio, ld) in enumerate(rows):
        lines.append(f"| {k} | {ts:.2f} | {tr:.2f} | {ns} | {to:.2f} | {ratio:.2f} | {a.samples / ts:.1f} | "
                     f"{' / '.join(f'{x:.2f}' for x in ld)} |")
    ratios = [r[4] for r in rows]
    lines += ["", f"Ratio: median {float(np.median(ratios)):.2f}, range {min(ratios):.2f} to {max(ratios):.2f}.", ""]


def section_scaling(a, lines: list[str]) -> None:
    cfg = SweepConfig(run=RunSpec(model="single_link", duration=a.duration, transient=1.0), spec=load_spec(SPEC),
                      seed=0)
    times: dict[tuple[int, int], tuple[float, float]] = {}
    for n in a.scaling_samples:
        for w in a.scaling_workers:
            best, l0 = float("inf"), load()
            for _ in range(2):
                t, folder = timed_sweep(cfg, n, w, a.batch)
                shutil.rmtree(folder)
                best = min(best, t)
            times[n, w] = best, max(l0, load())
            print(f"samples {n:3d} workers {w}: {best:.2f} s")
    lines += [
        "## 2. Wall time against samples and workers (sensor noise, batched)", "",
        f"Spec `{SPEC.relative_to(ROOT)}` on `single_link`, {a.duration:g} s per sample, `--batch {a.batch}`, best of "
        f"2, wall time including pool start-up, records and table (no figures). Efficiency E = T(1) / (W T(W)) at "
        f"the same sample count. Some samples diverge and stop early, so sample costs are uneven.", "",
        "| samples | workers | wall time [s] | per sample [s] | speed-up | efficiency | load (max of before, after) |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in a.scaling_samples:
        for w in a.scaling_workers:
            t, ld = times[n, w]
            t1 = times.get((n, 1), (None,))[0]
            sp = f"{t1 / t:.2f}" if t1 else "-"
            ef = f"{t1 / (w * t):.2f}" if t1 else "-"
            lines.append(f"| {n} | {w} | {t:.2f} | {t / n:.3f} | {sp} | {ef} | {ld:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per sample (dt = 1 ms)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--throughput", nargs="*", default=["plant", "moderate"], choices=["plant", "moderate"],
                    help="section 1's specs: plant (PLANT_SPEC) and moderate (moderate_uncertainty.toml)")
    ap.add_argument("--scaling-samples", type=int, nargs="*", default=[4, 8, 16])
    ap.add_argument("--scaling-workers", type=int, nargs="*", default=[1, 2])
    a = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    lines = ["# Sweep throughput and scaling (local ProcessPoolExecutor)", "",
             f"Machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, Python "
             f"{platform.python_version()}, MuJoCo {mujoco.__version__}, commit {commit}. Produced by "
             f"`PYTHONPATH=. python benchmarks/sweep_scaling.py --samples {a.samples} --workers {a.workers} "
             f"--duration {a.duration:g} --repeats {a.repeats}`.", ""]
    for which in a.throughput:
        section_throughput(a, lines, which)
    if a.scaling_samples and a.scaling_workers:
        section_scaling(a, lines)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
