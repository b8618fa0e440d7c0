"""The paper's single-link experiment (Sec. 5, Figs. 1-3): adaptive DSC, cases a and b, with an honest report.

Runs the modified adaptive DSC law (eq. 62) with the printed gains on the single-link model, case a (shipped
model) and case b (produced by perturbing case a), and writes to OUT (default out/single_link_paper/):
  fig1_position.png, fig2_theta_hat.png, fig3_input.png   the paper's figures, from the documented default
  variants.png                                            |z1| of every variant, one panel each, divergence marked
  dt_sweep.png                                            |z1| from rest against dt, with the continuous loop
  metrics.json                                            metrics, dt verdicts, sweep and basin of every run
  report.md                                               what the printed law does and why, each claim with its dt
  results/<variant>_<case>.npz                            every variant's full result

Every run at the paper's dt = 1 ms is rerun at 0.5 ms (fjr_mujoco.convergence.check_dt) and reported as
converged / changed / diverged; the continuous-time loop (fjr_mujoco.ode_reference, solve_ivp) is the reference
that a divergence is compared with. Every run is a RunSpec (a variant's law options in its DSC part, the dt in
its loop part) built by fjr_mujoco.run, on the compiled loop. The studies are independent tasks run on
worker processes (--workers, default: this process's CPUs; the numbers and figures do not depend on it). Wall time
with the defaults (--sweep-duration 2, --basin-duration 10) on 2 cores, measured against the previous one-process
script on the same machine: 42 s from a cold compile cache (15 s of it compiling the law once, while the other
worker integrates the continuous loops) and 39 s warm with the cores nearly free (load average 1.5-2; one process:
85 s and 65 s); 77 s and 55 s at a load of ~3 from other jobs; with the cores oversubscribed (load 5-13) 140-160
s, no faster than one process (the workers only share out CPU time that is free). The report states the measured
time.

Usage: python experiments/single_link_paper.py [--out DIR] [--duration S] [--sweep-duration S]
       [--basin-duration S] [--quick] [--workers N] [--video FILE.mp4 [--fps F]]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

from fjr_mujoco.controllers import DSCGains
from fjr_mujoco.convergence import check_dt, q1_change
from fjr_mujoco.errors import ConfigError, run_script
from fjr_mujoco.ode_reference import LoopSpec, integrate
from fjr_mujoco.paper import paper_case
from fjr_mujoco.plots import plot_error_grid, plot_paper_figures
from fjr_mujoco.result import Result, metrics, write_json
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import InitialState

DURATION = 20.0  # s, the paper's plots span 20 s
T_TRANSIENT = 5.0  # s, start of the metrics window
DT_PAPER = 1e-3  # s, the shipped model's physics and control step
SWEEP_DTS = (1e-3, 1e-4, 1e-5, 5e-6, 2e-6)  # s, the from-rest dt sweep
PRINTED_SWEEP_DTS = (1e-4, 1e-5)  # s, the printed filter values from rest
SWEEP_DURATION = 2.0  # s, default length of the sweep runs (2e-6 s x 2 s = 1e6 steps per case)
BASIN_DURATION = 10.0  # s, basin runs; metrics window [BASIN_DURATION / 2, BASIN_DURATION]
BASIN_OFFSETS = np.linspace(-1.0, 1.0, 11)  # rad, q1(0) - qd(0)
BASIN_RATES = (0.0, 0.25)  # rad/s, q1'(0) (0.25 = qd'(0))
THETA_BOUNDS = (1e-3, 0.2)  # projection interval of the robustified variants
#: every run on the compiled loop (fjr_mujoco.compiled: bit for bit the Python loop's on the single link,
#: tests/test_fastpath.py); "python" gives the same numbers about 30 times slower
BACKEND = "compiled"
MODEL = "single_link"  # the paper cases' model (models/single_link)
TOL_RAD = 2e-3  # rad, step-convergence tolerance on q1: 10 % of the smallest tracking error claimed (0.019 rad)


@dataclass(frozen=True)
class Variant:
    key: str
    label: str
    initial: str
    filter_init: str = "eq37"
    theta_bounds: tuple[float, float] | None = None
    bounds: str = "printed"
    x4bar_ff: bool = False
    departs: str = "none"


VARIANTS = [
    Variant("printed_rest", "printed filter values, from rest", "rest", "printed",
            departs="none (the text as printed)"),
    Variant("printed_reference", "printed filter values, from the reference", "reference", "printed",
            departs="initial state"),
    Variant("eq37_rest", "filters per eq. 37, from rest", "rest", departs="filter initial values per eq. 37"),
    Variant("eq37_reference", "filters per eq. 37, from the reference (DEFAULT)", "reference",
            departs="filter initial values per eq. 37; initial state on the reference"),
    Variant("eq37_reference_assumption3", "filters per eq. 37, from the reference, phi1/phi2 of Assumption 3",
            "reference", bounds="assumption3", departs="filter initial values; initial state; bounds (case b)"),
    Variant("eq37_rest_proj", f"filters per eq. 37, from rest, theta-hat projected onto {list(THETA_BOUNDS)}",
            "rest", theta_bounds=THETA_BOUNDS, departs="filter initial values; theta-hat projection"),
    Variant("eq37_rest_x4ff", "filters per eq. 37, from rest, x4bar' in u", "rest", x4bar_ff=True,
            departs="filter initial values; u += b2 x4bar'"),
    Variant("robust_rest", "ROBUSTIFIED: x4bar' in u + projection, from rest", "rest", theta_bounds=THETA_BOUNDS,
            x4bar_ff=True, departs="filter initial values; u += b2 x4bar'; theta-hat projection"),
]
DEFAULT = "eq37_reference"
BASIN_VARIANTS = ("eq37_reference", "eq37_rest_proj", "eq37_rest_x4ff", "robust_rest")  # their law options
C1_VALUES = (0.75, 1.5, 3.0, 6.0)


@cache
def case_data(case: str):
    """paper_case(case), built once per process: its parameters (J, Mgl, K) are read, never changed."""
    return paper_case(case)


def spec(v: Variant, case: str, duration: float, dt: float, gain: tuple[tuple[str, float], ...] = ()) -> RunSpec:
    """The run of variant v in case `case` at physics step dt [s] (the law every step), the paper's printed gains
    with the overrides ``gain``; "x4bar' in u" is DSCSpec.x4bar_feedforward with b2 = J (the rotor inertia: the
    bound of Assumption 2 at equality)."""
    b2 = case_data(case).parameters["J"] if v.x4bar_ff else None
    return RunSpec.from_options(MODEL, controller="dsc", case=case, duration=duration, dt=dt, initial=v.initial,
                                bounds=v.bounds, filter_init=v.filter_init, theta_bounds=v.theta_bounds,
                                x4bar_feedforward=b2, gain=gain, backend=BACKEND)


def runner(v: Variant, case: str, duration: float, initial: InitialState | None = None,
           gain: tuple[tuple[str, float], ...] = ()):
    """run(dt) -> Result of variant v in case `case` (for fjr_mujoco.convergence.check_dt); ``initial``: an
    explicit start instead of the variant's initial mode."""

    def run(dt: float) -> Result:
        return build_run(plan_run(spec(v, case, duration, dt, gain)), initial=initial).simulate(
            meta={"case": case, "variant": v.key})

    return run


def _variant(key: str) -> Variant:
    return next(x for x in VARIANTS if x.key == key)


def _fmt(x, spec=".3g"):
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, spec)


def _dtc(verdict: dict | None) -> str:
    if not verdict:
        return "not run (--quick)"
    ch = verdict.get("max_q1_change")
    return verdict["status"] + (f" (q1 moved {ch:.2g} rad)" if ch is not None and verdict["status"] != "diverged"
                                else "")


def _outcome(r: Result, met: dict | None = None) -> str:
    if r.diverged:
        dv = r.divergence
        return f"**diverged** at {dv['time']:.4g} s ({dv['signal']}: {dv['reason']})"
    if met is not None and met.get("max_abs_error") is not None and np.isfinite(met["max_abs_error"]):
        return f"tracks, max abs z1 = {met['max_abs_error']:.3g} rad"
    return f"no divergence in {r.time[-1]:.3g} s"


# The studies are split into tasks, each a pure function of its arguments that returns (value, log line): the
# tasks are independent, so they run on worker processes (main) and every number is the one a sequential run
# gives (each run is deterministic; only the wall times differ).

def variant_jobs() -> list[tuple[str, str]]:
    return [(v.key, case) for v in VARIANTS for case in ("a", "b")
            if not (v.bounds == "assumption3" and case == "a")]  # identical to printed for case a (no disturbance)


def variant_task(key: str, case: str, duration: float, out: Path, quick: bool):
    """One variant at dt = 1 ms, its dt check (rerun at 0.5 ms) unless quick; saves its result; (row, Result)."""
    v = _variant(key)
    run = runner(v, case, duration)
    r = run(DT_PAPER)
    verdict = check_dt(run, DT_PAPER, factor=0.5, tol_rad=TOL_RAD, t_transient=min(T_TRANSIENT, duration / 4),
                       base=r) if not quick else None
    r.save(out / "results" / f"{v.key}_{case}.npz")
    met = metrics(r, t_transient=min(T_TRANSIENT, duration / 4))
    row = {"variant": v.key, "case": case, "label": v.label, "departs": v.departs, "dt": DT_PAPER,
           "u0": float(abs(r["u"][0, 0])), **met, "dt_check": verdict.as_dict() if verdict else None}
    line = (f"{v.key:28s} case {case}: {_outcome(r, met)}; dt check: "
            f"{verdict.status if verdict else 'skipped (--quick)'}")
    return (row, r), line


def continuous_task(case: str, initial: str, duration: float):
    """The ODE reference (eq. 37 filters, printed law) from `initial`: its outcome."""
    t0 = time.perf_counter()
    o = integrate(LoopSpec(case=case, initial=initial), duration, rtol=1e-9, atol=1e-10, method="LSODA")
    e = o.q1 - 0.5 * np.sin(0.5 * o.t)
    w = o.t >= min(T_TRANSIENT, duration / 4)
    res = {"case": case, "initial": initial, "t_diverged": o.t_diverged,
           "max_abs_error": float(np.max(np.abs(e[w]))) if o.t_diverged is None and w.any() else None,
           "theta_hat_end": float(o.theta_hat[-1]) if o.t.size else None, "wall_s": time.perf_counter() - t0}
    line = (f"continuous loop case {case} from {initial}: "
            + (f"escapes at {o.t_diverged:.4g} s" if o.t_diverged is not None else
               f"tracks, max abs z1 = {res['max_abs_error']:.3g} rad"))
    return res, line


def continuous_jobs() -> list[tuple[str, str]]:
    return [(case, initial) for case in ("a", "b") for initial in ("reference", "rest")]


def sweep_task(key: str, case: str, dt: float, duration: float):
    """From rest, printed law (eq. 37 or printed filter values) at one dt: (row without the q1 change, Result)."""
    t0 = time.perf_counter()
    r = runner(_variant(key), case, duration)(dt)
    met = metrics(r, t_transient=duration / 2)
    row = {"variant": key, "case": case, "dt": dt, "diverged": r.diverged,
           "t_diverged": r.divergence["time"] if r.diverged else None,
           "max_abs_error_2nd_half": met["max_abs_error"], "theta_hat_end": met["theta_hat_final"],
           "q1_change_from_previous_dt": None, "wall_s": time.perf_counter() - t0}
    return (row, r), f"sweep {key} case {case} dt {dt:g}: {_outcome(r)} ({row['wall_s']:.1f} s wall)"


def sweep_jobs(dts) -> list[tuple[str, str, float]]:
    """(variant, case, dt) of the eq. 37 sweep over dts and of the printed filter values over PRINTED_SWEEP_DTS, in
    the order of the report."""
    return ([("eq37_rest", case, dt) for case in ("a", "b") for dt in dts]
            + [("printed_rest", case, dt) for case in ("a", "b") for dt in PRINTED_SWEEP_DTS])


def sweep_rows(done: list[tuple[dict, Result]]) -> list[dict]:
    """The sweep's rows with each run's q1 change against the previous dt of its variant and case."""
    rows, prev = [], {}
    for row, r in done:
        k = (row["variant"], row["case"])
        rows.append({**row, "q1_change_from_previous_dt": q1_change(prev[k], r) if k in prev else None})
        prev[k] = r
    return rows


def basin_task(key: str, case: str, duration: float, quick: bool, dt: float = DT_PAPER):
    """Grid of starts (q1(0) = qd(0) + offset, q1'(0) in BASIN_RATES, rotor at the static deflection, at rest) at
    step dt for one law and case; a start 'converges' when the run does not diverge AND check_dt says converged
    (q1 within TOL_RAD at dt/2 over the second half)."""
    offsets = BASIN_OFFSETS[::5] if quick else BASIN_OFFSETS
    v = _variant(key)
    p = case_data(case).parameters
    starts = [(float(o), float(w)) for w in BASIN_RATES for o in offsets]
    cells = []
    for off, rate in starts:
        q1 = 0.0 + off  # qd(0) = 0
        x0 = InitialState(np.array([q1]), np.array([rate]), np.array([q1 + p["Mgl"] * np.sin(q1) / p["K"]]),
                          np.zeros(1))
        verdict = check_dt(runner(v, case, duration, initial=x0), dt, factor=0.5, tol_rad=TOL_RAD,
                           t_transient=duration / 2)
        base = verdict.runs[0]
        cells.append({"q1_offset": off, "dq1": rate, "diverged": base.diverged, "t_diverged": base.t_diverged,
                      "status": verdict.status, "max_q1_change": verdict.max_q1_change})
    conv = sum(c["status"] == "converged" for c in cells)
    tracks = sum(not c["diverged"] for c in cells)
    res = {"variant": key, "case": case, "n": len(cells), "converged": conv, "dt": dt, "no_divergence": tracks,
           "cells": cells}
    return res, (f"basin {key:16s} case {case}: {conv}/{len(cells)} converge (dt-checked), {tracks} do not "
                 f"diverge at dt = {dt:g} s")


def basin_jobs() -> list[tuple[str, str]]:
    return [(key, case) for key in BASIN_VARIANTS for case in ("a", "b")]


def c1_task(case: str, c1: float, duration: float):
    """The default variant with gain c1, at dt = 1 ms and its dt check."""
    run = runner(_variant(DEFAULT), case, duration, gain=(("c1", c1),))
    r = run(DT_PAPER)
    verdict = check_dt(run, DT_PAPER, factor=0.5, tol_rad=TOL_RAD, t_transient=min(T_TRANSIENT, duration / 4),
                       base=r)
    met = metrics(r, t_transient=min(T_TRANSIENT, duration / 4))
    row = {"case": case, "c1": c1, "diverged": r.diverged, "max_abs_error": met["max_abs_error"],
           "peak_torque": met["peak_torque"], "status": verdict.status}
    return row, f"c1 = {c1:g} case {case}: {_outcome(r, met)} ({verdict.status})"


def c1_jobs() -> list[tuple[str, float]]:
    return [(case, c1) for case in ("a", "b") for c1 in C1_VALUES]


def plot_task(kind: str, *args, **kwargs):
    """One figure (plots are pure functions of results); returns (None, "")."""
    {"paper": plot_paper_figures, "grid": plot_error_grid}[kind](*args, **kwargs)
    return None, ""


class InlineExecutor:
    """submit() runs the task at once in this process (--workers 1): the same tasks, no worker processes."""

    def submit(self, fn, *args, **kwargs) -> Future:
        f: Future = Future()
        f.set_result(fn(*args, **kwargs))
        return f

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


def default_workers() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def collect(futures: list[Future]) -> list:
    """The tasks' values in submission order, each log line printed as it is collected (so the log reads in the
    order of the studies, whichever worker finished first)."""
    values = []
    for f in futures:
        value, line = f.result()
        if line:
            print(line, flush=True)
        values.append(value)
    return values


def studies(pool, a, out: Path, dts):
    """Every study as tasks on ``pool``. The first variant run compiles the control law (one kernel serves every
    variant, case and dt: they differ in parameters only) while the other workers integrate the continuous loops;
    the other compiled tasks are submitted once the compiled law is in the cache, so no two workers compile it.
    The figures are drawn on the workers as soon as their runs are in."""
    vjobs = variant_jobs()
    first = pool.submit(variant_task, *vjobs[0], a.duration, out, a.quick)
    cont_f = [pool.submit(continuous_task, case, initial, min(a.duration, 20.0)) for case, initial in continuous_jobs()]
    first.result()
    # the longest tasks first (the smallest sweep steps), so that the two workers finish together
    sjobs = sweep_jobs(dts)
    sweep_f = {job: None for job in sjobs}
    for job in sorted(sjobs, key=lambda j: j[2]):
        sweep_f[job] = pool.submit(sweep_task, *job, a.sweep_duration)
    var_f = [first] + [pool.submit(variant_task, *job, a.duration, out, a.quick) for job in vjobs[1:]]
    done = collect(var_f)
    rows = [row for row, _ in done]
    results = {(row["variant"], row["case"]): r for row, r in done}
    default = {c: results[(DEFAULT, c)] for c in ("a", "b")}
    plots = [pool.submit(plot_task, "paper", default, out),
             pool.submit(plot_task, "grid", [(f"{k}, case {c}", r) for (k, c), r in results.items()],
                         out / "variants.png", ncols=2)]
    basin_f = [pool.submit(basin_task, *job, a.basin_duration, a.quick, a.basin_dt) for job in basin_jobs()]
    cont = dict(zip(continuous_jobs(), collect(cont_f), strict=True))
    sdone = collect([sweep_f[job] for job in sjobs])
    srows = sweep_rows(sdone)
    sweep_runs = {(row["case"], row["dt"]): r for row, r in sdone if row["variant"] == "eq37_rest"}
    plots.append(pool.submit(
        plot_task, "grid", [(f"case {c}, dt = {dt:g} s", r) for (c, dt), r in sweep_runs.items()],
        out / "dt_sweep.png", ncols=len(dts),
        marks={f"case {c}, dt = {dt:g} s": cont[(c, "rest")]["t_diverged"] for (c, dt) in sweep_runs}))
    c1_f = [pool.submit(c1_task, *job, min(a.duration, 10.0)) for job in c1_jobs()]
    basins = dict(zip(basin_jobs(), collect(basin_f), strict=True))
    c1_rows = collect(c1_f)
    collect(plots)
    return rows, results, cont, srows, basins, c1_rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/single_link_paper", help="output folder")
    ap.add_argument("--duration", type=float, default=DURATION, help="simulated time per variant run [s]")
    ap.add_argument("--sweep-duration", type=float, default=SWEEP_DURATION,
                    help=f"simulated time of each from-rest dt sweep run [s] (default {SWEEP_DURATION:g}; the "
                         "2e-6 s runs cost about 1.5 s of wall time per simulated second)")
    ap.add_argument("--basin-duration", type=float, default=BASIN_DURATION, help="simulated time per basin run [s]")
    ap.add_argument("--basin-dt", type=float, default=DT_PAPER,
                    help="time step of the basin runs [s] (default 1e-3; 1e-5 costs about 100x the wall time)")
    ap.add_argument("--quick", action="store_true",
                    help="no dt checks of the variants, 4 basin starts per case, sweep only to 1e-5 s")
    ap.add_argument("--video", default=None, metavar="FILE.mp4",
                    help="render cases a and b of the default side by side (EGL, headless)")
    ap.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    ap.add_argument("--workers", type=int, default=default_workers(),
                    help="worker processes for the independent studies (default: this process's CPUs; 1: run "
                         "everything in this process); the numbers do not depend on it")
    a = ap.parse_args(argv)
    for name in ("duration", "sweep_duration", "basin_duration", "basin_dt"):
        val = getattr(a, name)
        if not (np.isfinite(val) and val > 0):
            raise ConfigError(f"{name.replace('_', '-')}: duration must be > 0 s, got {val}")
    if a.workers < 1:
        raise ConfigError(f"workers: must be >= 1, got {a.workers}")
    out = Path(a.out)
    wall0 = time.perf_counter()
    dts = SWEEP_DTS[:3] if a.quick else SWEEP_DTS
    pool = ProcessPoolExecutor(a.workers) if a.workers > 1 else InlineExecutor()
    try:
        rows, results, cont, srows, basins, c1_rows = studies(pool, a, out, dts)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    default = {c: results[(DEFAULT, c)] for c in ("a", "b")}
    wall = time.perf_counter() - wall0
    write_json(out / "metrics.json", {
        "rows": rows, "default_variant": DEFAULT, "t_transient": T_TRANSIENT, "duration": a.duration,
        "continuous": list(cont.values()), "dt_sweep": srows, "sweep_duration": a.sweep_duration,
        "basin": [{k: v for k, v in b.items()} for b in basins.values()], "basin_duration": a.basin_duration,
        "c1_lever": c1_rows, "mujoco_version": mujoco.__version__, "tol_rad": TOL_RAD})
    (out / "report.md").write_text(report(rows, results, cont, srows, basins, c1_rows, a, wall))
    if a.video:
        from fjr_mujoco.render import render_side_by_side

        panels = [(f"case {c}", default[c], paper_case(c).robot) for c in ("a", "b")]
        print(f"wrote {render_side_by_side(panels, a.video, fps=a.fps, width=480, height=360)}")
    print(f"wrote {out}/report.md, fig1-3, variants.png, dt_sweep.png, metrics.json ({wall:.0f} s wall)")
    # exit non-zero only if the documented default does not track
    return 0 if not any(default[c].diverged for c in default) else 3


def report(rows, results, cont, sweep_rows, basins, c1_rows, a, wall: float) -> str:
    g = DSCGains()
    by = {(r["variant"], r["case"]): r for r in rows}
    lines = [
        "# Reproduction report: single-link FJR, adaptive DSC (Theorem 2, eq. 62)",
        "",
        f"Generated by `experiments/single_link_paper.py` in {wall:.0f} s of wall time (this machine, 2 shared "
        "cores); every number below is measured in this run. Each claim names the time step dt it holds at and "
        f"whether it is **step-converged**: the run was repeated at dt/2 and q1 changed by at most {TOL_RAD:g} rad "
        "over the metrics window (`fjr_mujoco.convergence.check_dt`; a run that diverges at either step is never "
        "called converged). The **continuous loop** is the closed loop integrated as an ODE "
        "(`fjr_mujoco.ode_reference`: plant, filters and theta-hat as states, solve_ivp LSODA, rtol 1e-9), "
        "independent of MuJoCo; tests/test_continuous_reference.py shows the MuJoCo loop converging to it at "
        "first order.",
        "",
        "Plant: MuJoCo model `models/single_link` (case a: I = 1, Mgl = 3, K = 5, J = 1, B = 4), case b by "
        "perturbation (I = 0.5, Mgl = 1.5, K = 2.5, J = 0.5, B = 2; f1 = -0.5 cos q1, f2 = -0.5 cos q2). "
        f"Reference qd = 0.5 sin(0.5 t) rad. Gains as printed: c1..c4 = {g.c1}, {g.c2}, {g.c3}, {g.c4}; "
        f"delta1 = {g.delta1}, delta2 = {g.delta2}; tau3 = {g.tau3}, tau4 = {g.tau4}; eps1..3 = {g.eps1}, "
        f"{g.eps2}, {g.eps3}; sigma = {g.sigma}, gamma = {g.gamma}, theta-hat(0) = {g.theta_hat0}. Semi-implicit "
        "Euler; the controller's filters and theta-hat integrated exactly under a zero-order hold.",
        "",
        "## 1. What the printed law does in continuous time, and at dt = 1 ms",
        "",
        "| case | start | continuous loop | MuJoCo, dt = 1 ms | dt check (1 ms vs 0.5 ms) |",
        "|---|---|---|---|---|",
    ]
    for case in ("a", "b"):
        for initial, key in (("reference", "eq37_reference"), ("rest", "eq37_rest")):
            c = cont[(case, initial)]
            cl = (f"escapes at {c['t_diverged']:.3g} s" if c["t_diverged"] is not None else
                  f"tracks, max abs z1 = {_fmt(c['max_abs_error'])} rad over [{min(T_TRANSIENT, a.duration / 4):g}, "
                  f"{min(a.duration, 20.0):g}] s")
            r = by[(key, case)]
            dtc = _dtc(r["dt_check"])
            lines.append(f"| {case} | {initial} (eq. 37 filters) | {cl} | {_outcome(results[(key, case)], r)} | "
                         f"{dtc} |")
    ra = results.get(("eq37_rest", "a"))
    lines += ["", "Reading (measured):", ""]
    for case in ("a", "b"):
        r, c = by[("eq37_reference", case)], cont[(case, "reference")]
        lines.append(f"* case {case} from the reference: dt = 1 ms gives max abs z1 = {_fmt(r['max_abs_error'])} rad, "
                     f"the continuous loop {_fmt(c['max_abs_error'])} rad; dt check: {_dtc(r['dt_check'])}.")
    for case in ("a", "b"):
        rr, c = results[("eq37_rest", case)], cont[(case, "rest")]
        surv = [s["dt"] for s in sweep_rows if s["case"] == case and s["variant"] == "eq37_rest"
                and (not s["diverged"] or s["t_diverged"] > 0.1)]
        lines.append(
            f"* case {case} from rest: {_outcome(rr)} at dt = 1 ms; the continuous loop "
            + (f"escapes at {c['t_diverged']:.3g} s" if c["t_diverged"] is not None else "does not escape")
            + "; in the dt sweep the sampled loop passes the start-up burst (no divergence before 0.1 s) "
            + (f"at dt <= {max(surv):g} s" if surv else "at no dt tried")
            + ". So the divergence at 1 ms "
            + ("is a sampling effect of the burst" if surv else "is not shown to be a sampling effect") + ".")
    lines += [
        "",
        "The burst from rest: z2(0) = -qd'(0) = -0.25 rad/s gives x3*(0) = "
        f"{ra['x3_star'][0, 0]:.3g} rad and |u(0)| = {abs(ra['u'][0, 0]):.3g} N m (case a); the rotor speed jumps, "
        "omega2 = |q1 - q2|^2/(2 eps1) + q2'^2/(2 eps2) grows with q2'^2, and the gain omega2 theta-hat of u grows "
        "beyond what a zero-order hold at that dt can follow.",
        "",
        f"## 2. From rest: dt sweep (printed law, {a.sweep_duration:g} s per run)",
        "",
        "| filters | case | dt [s] | outcome | q1 change against the previous dt [rad] | theta-hat at the end | "
        "wall [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in sweep_rows:
        out = (f"**diverged** at {s['t_diverged']:.4g} s" if s["diverged"] else
               f"no divergence in {a.sweep_duration:g} s, max abs z1 over the 2nd half = "
               f"{_fmt(s['max_abs_error_2nd_half'])} rad")
        filt = "eq. 37" if s["variant"] == "eq37_rest" else "printed values"
        lines.append(f"| {filt} | {s['case']} | {s['dt']:g} | {out} | {_fmt(s['q1_change_from_previous_dt'])} | "
                     f"{_fmt(s['theta_hat_end'])} | {s['wall_s']:.1f} |")
    lines += [
        "",
        "The continuous loop from rest: " + "; ".join(
            f"case {c}: " + (f"escapes at {cont[(c, 'rest')]['t_diverged']:.3g} s" if cont[(c, "rest")]["t_diverged"]
                             is not None else "does not escape") for c in ("a", "b"))
        + ". A divergence time that stays put over a decade of dt (the burst, a few ms) is not evidence of a "
          "continuous-time escape: the halving check calls every such run 'diverged', never converged. "
          "`dt_sweep.png` shows each run, the dotted line the continuous loop's escape time.",
        "",
        "## 3. All variants at dt = 1 ms (each rerun at 0.5 ms)",
        "",
        "| variant | case | departs from the printed text in | outcome at dt = 1 ms | dt check | RMS z1 [rad] | "
        "peak abs u [N m] | abs u(0) [N m] | theta-hat end |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        dtc = _dtc(r["dt_check"])
        res = results[(r["variant"], r["case"])]
        lines.append(f"| {r['label']} | {r['case']} | {r['departs']} | {_outcome(res, r)}"
                     f" | {dtc} | {_fmt(r['rms_error'])} | {_fmt(r['peak_torque'])} | {_fmt(r['u0'])} | "
                     f"{_fmt(r['theta_hat_final'], '.4g')} |")
    lines += [
        "",
        "* **Printed filter values** (\"x3bar(0) = 1.5 and x3bar(0) = 3.5\", read as x3bar(0) = 1.5, x4bar(0) = 3.5): "
        "z3(0) = q2 - 1.5 and z4(0) = q2' - 3.5 are large at t = 0; the rows above say at dt = 1 ms whether the loop "
        "survives that burst; the dt check says whether the answer holds at 0.5 ms.",
        "* **x4bar' in u** (a named reading, `DSCOptions.x4bar_feedforward` with b2 = J):"
        " (50) contains z4^T B x4bar', which "
        "the printed (54) dominates with 1/(eps3 tau4^2) z4 (= 131 z4). This reading cancels it with the known b2 "
        "of Assumption 2, u += b2 x4bar'. Not the printed law.",
        f"* **Projection** of theta-hat onto {list(THETA_BOUNDS)} (not in the paper) caps the gain omega2 theta-hat "
        "that the burst drives up.",
        "* **Robustified** = x4bar' in u + projection, both named above.",
        "* **Bounds of Assumption 3 for case b**: the printed phi1 = 0, phi2 = q2'^2 do not bound f1 = -0.5 cos q1, "
        "f2 = 2 q2' - 0.5 cos q2 near zero speed (case b as printed is outside the theorem); phi1 = 1 and "
        "phi2 = q2'^2 + 1 raise omega1 by 1/delta1 = 200 and omega2 by 1/(2 eps2) = 50.",
        "",
        "`variants.png`: one panel per variant and case, |z1| on a log scale; a red x and the label mark where a "
        "run diverged.",
        "",
        f"## 4. Basin of initial states (dt = {a.basin_dt:g} s, {a.basin_duration:g} s per run)",
        "",
        f"Starts: q1(0) = qd(0) + offset, offset in {len(BASIN_OFFSETS)} values from {BASIN_OFFSETS[0]:g} to "
        f"{BASIN_OFFSETS[-1]:g} rad, q1'(0) in {list(BASIN_RATES)} rad/s, rotor at the static deflection and at "
        "rest, filters per eq. 37. 'Converges': no divergence at 1 ms AND step-converged (q1 within "
        f"{TOL_RAD:g} rad at dt/2 over the second half).",
        "",
        f"| law | case | starts | converge (dt-checked) | no divergence at dt = {a.basin_dt:g} s |",
        "|---|---|---|---|---|",
    ]
    names = {"eq37_reference": "printed law (eq. 37 filters)", "eq37_rest_proj": "projection",
             "eq37_rest_x4ff": "x4bar' in u", "robust_rest": "robustified (x4bar' in u + projection)"}
    for b in basins.values():
        lines.append(f"| {names[b['variant']]} | {b['case']} | {b['n']} | {b['converged']} "
                     f"({100 * b['converged'] / b['n']:.0f} %) | {b['no_divergence']} |")
    lines += [
        "",
        "## 5. The c1 lever (default start, dt = 1 ms)",
        "",
        "c1 sets the z1 pole -(c1 + 1) of z2 = z1' + (c1 + 1) z1 and enters omega1 through (c1 + 1)^4 / 2.",
        "",
        "| case | c1 | outcome | dt check | peak abs u [N m] |",
        "|---|---|---|---|---|",
    ]
    for c in c1_rows:
        out = "**diverged**" if c["diverged"] else f"tracks, max abs z1 = {_fmt(c['max_abs_error'])} rad"
        lines.append(f"| {c['case']} | {c['c1']:g} | {out} | {c['status']} | {_fmt(c['peak_torque'])} |")
    lines += [
        "",
        "## The default of `fjr run` and of the figures",
        "",
        "Filter initial values per eq. (37), x3bar(0) = x3*(0), x4bar(0) = x4*(0), and the plant starting on the "
        "reference: q1(0) = qd(0) = 0, q1'(0) = qd'(0) = 0.25 rad/s, rotor at the static spring deflection and at "
        "rest. The paper does not state its initial state; this is our choice, and sections 1-4 show how much the "
        "result depends on it.",
        "",
    ]
    for c in ("a", "b"):
        r = by[(DEFAULT, c)]
        conv = _dtc(r["dt_check"])
        lines.append(f"* case {c} (dt = 1 ms, {conv}): max |z1| over [{r['t_transient']:g}, {a.duration:g}] s = "
                     f"{_fmt(r['max_abs_error'], '.4g')} rad, RMS = {_fmt(r['rms_error'], '.4g')} rad, peak |u| = "
                     f"{_fmt(r['peak_torque'], '.4g')} N m, theta-hat(end) = {_fmt(r['theta_hat_final'], '.4g')}.")
    change = max(abs(by[(DEFAULT, c)]["theta_hat_max"] / g.theta_hat0 - 1) for c in ("a", "b"))
    lines += [
        "",
        f"theta-hat moves by at most {100 * change:.2g}% from theta-hat(0) = {g.theta_hat0} in the default runs "
        f"(gamma = {g.gamma}, sigma = {g.sigma}): the tracking comes mostly from the high static gains of the law.",
        "",
        "## Log lines such as \"theta = 6.438e+31 (printed a)\"",
        "",
        "`fjr run --design-box` and `fjr sweep --design-box` print the constant theta of Theorem 1 that the proof "
        "needs with the printed a = m2/k1^2 (theta = k2^2/(a^2 m1^2) max{theta0, theta1, ...}, after eq. 8) and "
        "with a = k1^2/m2. It is a bound in the proof, not an estimate, and no controller uses it; it is huge "
        "because a = m2/k1^2 enters as 1/a^2. theta-hat (the adaptive estimate) is unrelated to its size.",
        "",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(run_script(main, "single_link_paper"))
