"""The paper's 20 s single-link run on the compiled loop under MuJoCo's RK4, against scipy's LSODA at rtol 1e-8:
errors against DOP853 at rtol 1e-12, wall times. Writes benchmarks/results/rk4_paper_ode.md.

The run is benchmarks/fast_path.py's section 3: case a (shipped model), the printed DSC gains and bounds, qd = 0.5
sin(0.5 t), initial state 'reference', 20 s, no torque limit. The testbed's controller is sampled: it reads the
sensors at the start of each control period, holds its torque over the period (zero-order hold) and advances its
filters and theta-hat over the period with that hold (DSCController.advance, exact for the held inputs). Two
systems are therefore compared, each against its own DOP853 rtol 1e-12 reference, never one against the other's:

  A. the continuous-time closed loop (fjr_mujoco.ode_reference: plant, filters and theta-hat as one ODE, the law
     at every instant), as in fast_path.md. The testbed with the controller at every step approximates it only
     up to the hold, which is first order in dt whatever the integrator: RK4 rows show how far that goes.
  B. the sampled-data closed loop the testbed simulates: the law at the start of every 1 ms control period, its
     torque held, its states advanced once per period. The ODE solvers integrate the plant (I, Mgl, K, J, B of
     case a) over each period with the torque held, restarting at each period (the torque jumps there, which a
     solver must not step across); the law at each period's start is ode_reference's, in plain floats, with
     DSCController.advance's update. The testbed runs RK4 with the plant step dt = 1 ms / m (the law every m
     steps). This is the like-for-like comparison of integrators for what the testbed computes.

The testbed's runs are RunSpecs (case a, the dt and control_every in the loop part) built by fjr_mujoco.run; the
integrator is a property of the plant (MjModel.opt), which the spec does not carry, so the plan's robot with RK4
set is handed to build_run as its plant.

The RK4 step at which the testbed's error matches LSODA rtol 1e-8's is reported for each. Wall times are the
fastest of --repeats runs after a warm-up (compile), on a machine whose cores are shared with other jobs: upper
bounds; the load average (`uptime`) at the start and end is printed.

Usage: python benchmarks/rk4_paper_ode.py [--repeats N] [--out FILE] [--quick]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numba
import numpy as np
import scipy
from scipy.integrate import solve_ivp

from fjr_mujoco.ode_reference import PLANTS, LoopSpec, _make_law, _make_rhs, initial_vector
from fjr_mujoco.run import RunSpec, build_run, plan_run

OUT = Path(__file__).resolve().parent / "results" / "rk4_paper_ode.md"
DURATION = 20.0  # [s], the paper's run
PERIOD = 1e-3  # [s], the testbed's control period (the shipped model's dt, the law every step)
RTOL_REF, ATOL_REF = 1e-12, 1e-13  # the DOP853 reference
RTOL_LSODA, ATOL_LSODA = 1e-8, 1e-10  # as fast_path.md's LSODA rows
SPEC = LoopSpec(case="a")  # printed bounds, eq. (37) filter start, initial 'reference'
LINES: list[str] = []
W_LSODA_CONTINUOUS: list[float] = []  # (wall [s], error [rad]) of LSODA on the continuous loop, from section A


def emit(line: str = "") -> None:
    print(line, flush=True)
    LINES.append(line)


def best_of(fn, repeats: int):
    """(fn(), fastest wall time [s] of ``repeats`` calls)."""
    best, out = math.inf, None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "(uptime not available)"


def cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "cpu unknown"


def commit() -> str:
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "(no git)"


def testbed(dt: float, *, integrator: str = "RK4", backend: str = "compiled", control_every: int = 1):
    """The paper's run at plant step dt [s], the law every ``control_every`` steps, records at 1 kHz: a function
    that builds it (a fresh controller) and simulates it."""
    plan = plan_run(RunSpec.from_options("single_link", controller="dsc", case="a", duration=DURATION, dt=dt,
                                         control_every=control_every, initial="reference", record_rate=1000.0,
                                         backend=backend))
    rb = plan.robot.with_timestep(dt)  # a copy of the plan's plant, on its step, with this integrator
    rb.model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    return lambda: build_run(plan, plant=rb).simulate()


# ---- B: the sampled-data loop integrated by scipy, period by period ---------------------------------------------
def sampled_loop(method: str, rtol: float, atol: float, periods: int, max_step: float = math.inf):
    """The sampled-data closed loop: at t_k = k PERIOD the law of ode_reference (plain floats) at the state, its
    torque held over [t_k, t_k+1] while solve_ivp integrates the plant, the filters and theta-hat advanced as
    DSCController.advance does (exact for the held x3*, x4*, Lambda). Returns (t (periods+1,), q1 (periods+1,))."""
    p, g = PLANTS["a"], SPEC.g
    I, Mgl, K, J, B = p["I"], p["Mgl"], p["K"], p["J"], p["B"]
    law = _make_law(SPEC)
    e3, e4, dec = math.exp(-PERIOD / g["tau3"]), math.exp(-PERIOD / g["tau4"]), math.exp(-g["sigma"] * PERIOD)
    sigma = g["sigma"]
    sin = math.sin
    s = initial_vector(SPEC)
    x, ctl = [float(v) for v in s[:4]], [float(v) for v in s[4:]]
    q1 = np.empty(periods + 1)
    q1[0] = x[0]
    for k in range(periods):
        t0 = k * PERIOD
        u, _, _, dth, x3s, x4s = law(t0, (*x, *ctl))
        lam = dth + sigma * ctl[2]

        def plant(t, y, u=u):
            return [y[1], (-Mgl * sin(y[0]) - K * (y[0] - y[2])) / I, y[3], (u - B * y[3] - K * (y[2] - y[0])) / J]

        sol = solve_ivp(plant, (t0, t0 + PERIOD), x, method=method, rtol=rtol, atol=atol, max_step=max_step)
        x = [float(v) for v in sol.y[:, -1]]
        ctl = [x3s + (ctl[0] - x3s) * e3, x4s + (ctl[1] - x4s) * e4, ctl[2] * dec + lam * (1 - dec) / sigma]
        q1[k + 1] = x[0]
    return np.arange(periods + 1) * PERIOD, q1


def err(q, ref) -> float:
    k = min(len(q), len(ref))
    return float(np.max(np.abs(np.asarray(q)[:k] - np.asarray(ref)[:k])))


def section_continuous(repeats: int, dts: tuple[float, ...]) -> None:
    emit("## A. The continuous-time closed loop (law, filters and theta-hat in continuous time)")
    emit()
    t_eval = np.linspace(0.0, DURATION, int(round(DURATION / PERIOD)) + 1)
    rhs, s0 = _make_rhs(SPEC), initial_vector(SPEC)
    ref, w_ref = best_of(lambda: solve_ivp(rhs, (0.0, DURATION), s0, method="DOP853", rtol=RTOL_REF, atol=ATOL_REF,
                                           t_eval=t_eval), 1)
    lsoda, w_lsoda = best_of(lambda: solve_ivp(rhs, (0.0, DURATION), s0, method="LSODA", rtol=RTOL_LSODA,
                                               atol=ATOL_LSODA, t_eval=t_eval), repeats)
    truth = ref.y[0]
    e_lsoda = err(lsoda.y[0], truth)
    W_LSODA_CONTINUOUS[:] = [w_lsoda, e_lsoda]
    emit("| integration | wall [s] | max abs q1 error vs DOP853 rtol 1e-12 [rad] |")
    emit("|---|---|---|")
    emit(f"| solve_ivp DOP853 rtol 1e-12 atol 1e-13 (reference; ode_reference's right-hand side) | {w_ref:.2f} | 0 |")
    emit(f"| solve_ivp LSODA rtol 1e-8 atol 1e-10 (same right-hand side) | {w_lsoda:.3f} | {e_lsoda:.3g} |")
    errs, first = {}, None
    for integ in ("Euler", "RK4"):
        for dt in dts:
            r, w = best_of(testbed(dt, integrator=integ), repeats if dt >= 1e-4 else 1)
            errs[(integ, dt)] = e = err(r["q1"][:, 0], truth)
            first = r if first is None else first
            emit(f"| testbed compiled, {integ}, dt = {dt:g} s, the law every step (zero-order hold over dt) | "
                 f"{w:.3f} | {e:.3g} |")
    emit()
    e_rk = [errs[("RK4", dt)] for dt in dts]
    slope = math.log(e_rk[0] / e_rk[-1]) / math.log(dts[0] / dts[-1])
    need = dts[-1] * (e_lsoda / e_rk[-1]) ** (1 / slope)
    row0 = [first[k][0].item() for k in ("q1", "dq1", "q2", "dq2", "x3_bar", "x4_bar", "theta_hat")]
    emit(f"Initial state: the testbed's first row (q1, q1', q2, q2', x3bar, x4bar, theta-hat) and ode_reference's "
         f"s(0) differ by at most {np.max(np.abs(np.subtract(row0, s0))):.1g}. RK4's error against the continuous "
         f"loop falls as dt^{slope:.2f} between dt = {dts[0]:g} and {dts[-1]:g} s (the hold of the law's output "
         f"over dt, first order with any integrator): matching LSODA's {e_lsoda:.2g} rad would take dt ~ "
         f"{need:.1g} s, {DURATION / need:.1g} steps. Against the continuous loop the sampled testbed does not reach "
         "LSODA's accuracy at any step it can afford, with either integrator; section B compares the integrators on "
         "the system the testbed does simulate.")
    emit()


def section_sampled(repeats: int, ms: tuple[int, ...]) -> None:
    emit(f"## B. The sampled-data closed loop (the law every {PERIOD * 1e3:g} ms, its torque held over the period)")
    emit()
    periods = int(round(DURATION / PERIOD))
    (t, truth), w_ref = best_of(lambda: sampled_loop("DOP853", RTOL_REF, ATOL_REF, periods), 1)
    (_, finer), _ = best_of(lambda: sampled_loop("DOP853", RTOL_REF, ATOL_REF, periods, PERIOD / 8), 1)
    (_, lsoda), w_lsoda = best_of(lambda: sampled_loop("LSODA", RTOL_LSODA, ATOL_LSODA, periods), 1)
    e_lsoda = err(lsoda, truth)
    emit("| integration | wall [s] | max abs q1 error vs DOP853 rtol 1e-12 of the sampled loop [rad] |")
    emit("|---|---|---|")
    emit(f"| solve_ivp DOP853 rtol 1e-12 atol 1e-13, restarted every period (reference) | {w_ref:.2f} | 0 |")
    emit(f"| solve_ivp DOP853 rtol 1e-12 atol 1e-13, restarted every period, max_step = period / 8 (another step "
         f"sequence: the reference's resolution) | | {err(finer, truth):.3g} |")
    emit(f"| solve_ivp LSODA rtol 1e-8 atol 1e-10, restarted every period | {w_lsoda:.2f} | {e_lsoda:.3g} |")
    rows = {}
    for m in ms:
        r, w = best_of(testbed(PERIOD / m, control_every=m), repeats)
        rows[m] = (r, w, err(r["q1"][:, 0], truth))
        emit(f"| testbed compiled, RK4, dt = {PERIOD / m:g} s (the law every {m} step{'s' if m > 1 else ''}) | "
             f"{w:.3f} | {rows[m][2]:.3g} |")
    r_py, w_py = best_of(testbed(PERIOD, backend="python"), 1)
    emit(f"| testbed Python loop, RK4, dt = {PERIOD:g} s | {w_py:.2f} | {err(r_py['q1'][:, 0], truth):.3g} |")
    r_eu, w_eu = best_of(testbed(PERIOD, integrator="Euler"), repeats)
    emit(f"| testbed compiled, semi-implicit Euler, dt = {PERIOD:g} s | {w_eu:.3f} | "
         f"{err(r_eu['q1'][:, 0], truth):.3g} |")
    emit()
    r1 = rows[ms[0]][0]
    same = all(np.array_equal(r1[k], r_py[k]) for k in r1.signals)
    matched = next((m for m in ms if rows[m][2] <= e_lsoda), None)
    text = (f"Compiled and Python RK4 loops at dt = {PERIOD:g} s: "
            f"{'bit for bit the same record' if same else 'DIFFER'} (tests/test_rk4_compiled.py). The reference "
            f"resolves {err(finer, truth):.1g} rad (the row with max_step); RK4's error there grows as the step "
            "shrinks, with the number of steps: at 1 ms its truncation error is already below the rounding the run "
            "accumulates, and no smaller step is more accurate. ")
    if matched is None:
        emit(text + f"None of the RK4 steps tried reaches LSODA rtol 1e-8's error ({e_lsoda:.2g} rad).")
    else:
        emit(text + f"RK4 matches LSODA rtol 1e-8's error on this system ({e_lsoda:.2g} rad) already at dt = "
             f"{PERIOD / matched:g} s, the largest step the system allows (a longer step would move the law's "
             f"sampling instants), with {rows[matched][2]:.2g} rad; compiled it took {rows[matched][1]:.3f} s against "
             f"{w_lsoda:.2f} s for LSODA restarted every period ({w_lsoda / rows[matched][1]:.0f}x) and "
             f"{W_LSODA_CONTINUOUS[0]:.2f} s for LSODA on the continuous loop of section A "
             f"({W_LSODA_CONTINUOUS[0] / rows[matched][1]:.1f}x; error {W_LSODA_CONTINUOUS[1]:.2g} rad against that "
             "loop's reference, each error measured against the DOP853 reference of the system integrated).")
    emit()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed repetitions of the short runs (fastest kept)")
    ap.add_argument("--quick", action="store_true", help="section A without the dt = 1e-5 s rows")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    load0 = uptime()
    testbed(PERIOD)()  # compile (or load) the law's callback before anything is timed
    testbed(PERIOD, integrator="Euler")()
    emit("# The paper's 20 s single-link run: compiled RK4 against LSODA rtol 1e-8 (benchmarks/rk4_paper_ode.py)")
    emit()
    command = " ".join(["python benchmarks/rk4_paper_ode.py", *(argv if argv is not None else sys.argv[1:])])
    emit(f"Command `{command}`, "
         f"commit {commit()}; MuJoCo {mujoco.__version__}, numba {numba.__version__}, SciPy {scipy.__version__}, "
         f"Python {platform.python_version()}, {platform.machine()}, {cpu()} ({os.cpu_count()} CPUs).")
    emit()
    emit(f"Load at the start: `{load0}`. The cores are shared with other jobs: every wall time is an upper bound "
         "(fastest of the repeats, after a warm-up that compiled the law).")
    emit()
    section_continuous(a.repeats, (1e-3, 1e-4) if a.quick else (1e-3, 1e-4, 1e-5))
    section_sampled(a.repeats, (1, 2, 4))
    emit(f"Load at the end: `{uptime()}`.")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(LINES) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
