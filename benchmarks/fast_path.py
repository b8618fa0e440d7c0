"""Benchmark of the compiled closed loop (fjr_mujoco.compiled, fjr_mujoco.compiled.batch): one run prints everything and
writes benchmarks/results/fast_path.md.

Sections (issue 11's targets):
  1. cost per physics step, every shipped model and controller, recording at the default rate, against MuJoCo's
     open-loop stepping of the same model (``mujoco.rollout`` with the closed loop's torques precomputed, and bare
     ``mj_step(nstep=N)``); the Python loop for scale; cost against the number of joints (1, 2, 3, 7);
  2. batched sweep throughput (perturbed single-link plants, 5 s each) against open-loop batched stepping of the
     same models on the same threads;
  3. the paper's 20 s single-link run (case a, printed gains, initial 'reference') against ``solve_ivp`` (LSODA,
     rtol 1e-8) of the same continuous closed loop; errors of both against a tight (rtol 1e-12) integration;
  4. a 3-joint arm, 10 s with the tuning rule;
  5. a 20 s run at dt = 1e-3 s and 1e-6 s at the same record rate: peak Python memory and file size;
  6. an N-sample single-link sweep, 5 s each, in batches (memory held: one batch).

Arms in section 1 use the tuning rule (fjr_mujoco.tuning) at its dt, the 'consistent' initial state and a rest-to-rest
reference (home + 0.2 rad over 2 s; the printed gains diverge within milliseconds there, and a sinusoid's initial
rate throws the rule's high gains at |u| > 1e8 within 3 steps on panda_flex); backstepping runs on the single
link with its tracking gains. The rows marked "(run builder)" run as `fjr run MODEL --controller NAME` makes them:
its gains, its dt, its sinusoid about the model's centre, initial state 'reference': the five model-based
baselines (compiled: fjr_mujoco.compiled.laws.baselines) and on the arms the adaptive laws' defaults (DSC and
backstepping
feedforward_scaled; backstepping from CasADi's graph written out as numba code, fjr_mujoco.compiled.laws.backstepping).
Timings are wall times on whatever machine runs this: compare the ratios, which are measured back to back.

numpy's advice to the kernel to back arrays of 4 MiB and more with transparent huge pages is switched off here
(NUMPY_MADVISE_HUGEPAGE=0 unless set): on this VM (THP defrag "madvise") it made identical runs take 2.4 to 4.0 us a
step (two_link_paper, DSC), the page faults of a fresh array stalling on memory compaction; off, 2.5-2.7 us.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")  # before numpy is imported (module docstring)

import argparse
import ctypes
import gc
import platform
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import mujoco
import mujoco.batch
import mujoco.rollout
import numba
import numpy as np

from fjr_mujoco import compiled
from fjr_mujoco.compiled.batch import simulate_batch
from fjr_mujoco.controllers import DSCController
from fjr_mujoco.controllers.backstepping import (
    BacksteppingController,
    BacksteppingGains,
    paper_case_constants,
)
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.design import design_bounds
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.reference import PointToPoint, Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.robot import available_models, load_robot
from fjr_mujoco.simulate import simulate
from fjr_mujoco.tuning import suggest_gains

OUT = Path(__file__).resolve().parent / "results" / "fast_path.md"
LINES: list[str] = []



#: The run-builder rows are timed at the ideal drive (the controller every physics step, no torque limit), as their
#: earlier results were: a per-step cost of the law, comparable across models. At `fjr run`'s real-drive defaults the
#: backstepping rule refuses panda_flex's 1 ms period (docs/results/real_drives.md).
IDEAL_DRIVE = {"control_rate": float("inf"), "torque_limit": "none"}


def emit(line: str = "") -> None:
    print(line, flush=True)
    LINES.append(line)


def _timed(fn, *args, **kw):
    """(fn(*args, **kw), wall time [s])."""
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0


BASELINES = ("pd_gravity", "torque_pd", "composite", "feedback_linearization", "command_filtered")


def _baselines(name: str) -> list:
    """The model-based baselines, and on the arms the adaptive laws' defaults (the derived feedforward_scaled
    variants of DSC and of backstepping), as the run builder makes them (its gains, dt, reference
    and initial state): (label, robot at the run's dt, controller factory, reference, initial mode) each."""
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    out = []
    n = load_robot(name).n
    adaptive = () if n == 1 else ("dsc", "backstepping")
    for c in (*adaptive, *BASELINES):
        plan = plan_run(RunSpec.from_options(model=name, controller=c, duration=1.0, **IDEAL_DRIVE))
        out.append((f"{c} (run builder)", plan.robot, lambda plan=plan: build_run(plan).controller, plan.reference,
                    plan.initial))
    return out


#: the non-ideal wrapper's row: every sensor corruption on (tiny, so that the printed law still runs), one period
#: of delay; its numpy noise is drawn between chunks of the compiled loop (fjr_mujoco.compiled.laws.nonideal)
NONIDEAL = dict(noise_q1=1e-6, noise_dq1=1e-5, noise_q2=1e-6, noise_dq2=1e-5, quant_q1=1e-6, quant_q2=1e-6, delay=1)


def _nonideal(name: str) -> tuple:
    """The non-ideal wrapper around DSC (the single link: the printed law; the arms: the run builder's default)."""
    from fjr_mujoco.controllers.nonideal import NonIdeal, NonIdealController
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    spec = NonIdeal(**NONIDEAL)
    label = "nonideal(dsc) (noise, quantisation, delay 1)"
    if name == "single_link":
        robot, ctrls, ref, init = _setup(name)
        return (label, robot, lambda: NonIdealController(ctrls["dsc"](), spec, np.random.default_rng(0)), ref, init)
    plan = plan_run(RunSpec.from_options(model=name, controller="dsc", duration=1.0, **IDEAL_DRIVE))
    return (label + " (run builder)", plan.robot,
            lambda: build_run(plan, nonideal=spec, rng=np.random.default_rng(0)).controller, plan.reference,
            plan.initial)


def _runs(name: str) -> list:
    """Every controller timed on model ``name``: (label, robot, factory, reference, initial mode) each."""
    robot, ctrls, ref, init = _setup(name)
    return [(c, robot, make, ref, init) for c, make in ctrls.items()] + _baselines(name) + [_nonideal(name)]


def _setup(name: str):
    """(robot at the run's dt, controllers by name -> factory, reference, initial mode) of the adaptive laws."""
    robot = load_robot(name)
    n = robot.n
    if name == "single_link":
        ref = Sinusoid(1)
        bs = lambda: BacksteppingController(1, paper_bounds("a"), paper_case_constants("a"),  # noqa: E731
                                            BacksteppingGains.tracking_single_link(), reference=ref)
        return robot, {"dsc": lambda: DSCController(1, paper_bounds("a")), "backstepping": bs}, ref, "reference"
    box = (-1.0, 1.0) if name in ("three_link", "panda_flex") else None
    design = design_bounds(robot, n_samples=1000, q_range=box)
    s = suggest_gains(design)
    rb = robot.with_timestep(s.dt_max)
    q0 = robot.keyframe_link_angles()
    q0 = np.zeros(n) if q0 is None else q0
    ref = PointToPoint(q0, q0 + 0.2, t0=0.0, duration=2.0)  # rest to rest: no initial rate for the high gains
    bf = design.bounding_functions()
    ctrls = {"dsc (tuning rule)": lambda: DSCController(n, bf, s.gains)}
    return rb, ctrls, ref, "consistent"


def open_loop_costs(robot, u_rows: np.ndarray, steps: int) -> tuple[float, float]:
    """[s/step] of mujoco.rollout with precomputed controls (u_rows (steps, n) on the motors) and of bare
    mj_step(nstep) with a fixed control, same model and start state."""
    m = robot.model
    d = mujoco.MjData(m)
    ctrl = np.zeros((1, steps, m.nu))
    ctrl[0][:, robot.actuator_id] = u_rows[:steps]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.empty((1, mujoco.mj_stateSize(m, spec)))
    mujoco.mj_getState(m, d, x0[0], spec)
    mujoco.rollout.rollout(m, d, x0, ctrl[:, :10])  # warm up
    _, t_roll = _timed(lambda: mujoco.rollout.rollout(m, d, x0, ctrl))
    d2 = mujoco.MjData(m)
    _, t_step = _timed(lambda: mujoco.mj_step(m, d2, nstep=steps))
    return t_roll / steps, t_step / steps


def section_step_cost(steps: int, py_steps: int, repeats: int, models=(), controllers=()) -> dict:
    emit("## 1. Cost per physics step (recording at the default rate)")
    emit()
    emit(f"N = {steps} steps compiled (a run that diverges sooner: 90 % of the steps to its divergence, so that every "
         f"timed run is a run of the law, not of a blow-up and its replay), {py_steps} steps with the Python loop; "
         "open loop: `mujoco.rollout` of the same model with the closed loop's torques precomputed, and bare "
         "`mj_step(m, d, nstep)`. Compiled: marginal cost per step, (wall(N) - wall(N/10)) / (0.9 N), which leaves "
         "out the fixed cost of a run (initial state, controller reset, Result); 'with setup': wall(N) / N. Each "
         f"number is the minimum of {repeats} repetitions, closed and open loop interleaved, made in {repeats} passes "
         "over all rows so that a row's repetitions lie minutes apart (the machine is shared: a burst of load "
         "then spoils one pass, not a row).")
    emit()
    emit("| model | n | dt [s] | controller | N | compiled [us] | with setup [us] | rollout [us] | "
         "mj_step [us] | compiled / rollout | compiled / mj_step | Python loop [us] |")
    emit("|---|---|---|---|---|---|---|---|---|---|---|---|")
    per_joint = {}
    rows = []  # (name, cname, robot, make, ref, init, n_run, note, u)
    for name in available_models():
        if models and name not in models:
            continue
        for cname, robot, make, ref, init in _runs(name):
            if controllers and not any(cname.startswith(c) for c in controllers):
                continue
            dt = float(robot.model.opt.timestep)
            simulate(robot, make(), ref, duration=10 * dt, initial=init, backend="compiled")  # compile / load
            r = simulate(robot, make(), ref, duration=steps * dt, initial=init, backend="compiled")
            n_run = int(0.9 * (round(r.time[-1] / dt) + 1)) if r.diverged else steps
            note = f" (diverges at step {round(r.time[-1] / dt)})" if r.diverged else ""
            if n_run < 1000:
                emit(f"| {name} | {robot.n} | {dt:.3g} | {cname} | -{note} | - | - | - | - | - | - | - |")
                continue
            full = simulate(robot, make(), ref, duration=min(n_run, 20000) * dt, initial=init, record_rate=np.inf,
                            backend="compiled")
            u = np.concatenate([full["u"], np.repeat(full["u"][-1:], max(0, n_run - len(full["u"])), axis=0)])
            rows.append((name, cname, robot, make, ref, init, n_run, note, u))
    best = [{"c": np.inf, "w": np.inf, "roll": np.inf, "step": np.inf} for _ in rows]
    for _ in range(repeats):  # passes over every row: a row's repetitions minutes apart (the machine is shared)
        for (_name, _cname, robot, make, ref, init, n_run, _note, u), b in zip(rows, best, strict=True):
            dt = float(robot.model.opt.timestep)
            _, wall = _timed(simulate, robot, make(), ref, duration=n_run * dt, initial=init, backend="compiled")
            _, wall10 = _timed(simulate, robot, make(), ref, duration=(n_run // 10) * dt, initial=init,
                               backend="compiled")
            t_roll, t_step = open_loop_costs(robot, u, n_run)
            b["c"] = min(b["c"], (wall - wall10) / (n_run - n_run // 10))
            b["w"] = min(b["w"], wall / n_run)
            b["roll"] = min(b["roll"], t_roll)
            b["step"] = min(b["step"], t_step)
    for (name, cname, robot, make, ref, init, n_run, note, _u), b in zip(rows, best, strict=True):
        dt = float(robot.model.opt.timestep)
        _, t_py = _timed(simulate, robot, make(), ref, duration=min(py_steps, n_run) * dt, initial=init)
        c = b["c"]
        emit(f"| {name} | {robot.n} | {dt:.3g} | {cname} | {n_run}{note} | {c * 1e6:.2f} | {b['w'] * 1e6:.2f} | "
             f"{b['roll'] * 1e6:.2f} | {b['step'] * 1e6:.2f} | {c / b['roll']:.2f} | "
             f"{c / b['step']:.2f} | {t_py / min(py_steps, n_run) * 1e6:.1f} |")
        if cname.startswith("dsc"):
            per_joint[robot.n] = (name, c, b["step"])
    emit()
    emit("Cost per step against the number of joints (DSC, compiled): " + ", ".join(
        f"n = {n} ({nm}): {c * 1e6:.2f} us (mj_step {s * 1e6:.2f} us)" for n, (nm, c, s) in sorted(per_joint.items())))
    emit()
    return per_joint


def _sweep_members(count: int, seed: int):
    pc = paper_case("a")
    rng = np.random.default_rng(seed)
    k = rng.uniform(3.5, 6.5, count)
    m = rng.uniform(0.8, 1.2, count)
    return [apply_changes(pc.robot, {"joint1.stiffness": float(a), "joint1.link_mass_scale": float(b)})
            for a, b in zip(k, m, strict=True)]


def section_batch(count: int, nthread: int, duration: float, repeats: int) -> None:
    emit(f"## 2. Batched sweep: {count} perturbed single-link plants, {duration:g} s each, {nthread} threads "
         f"(minimum of {repeats} interleaved repetitions)")
    emit()
    robots = _sweep_members(count, 1)
    ref = Sinusoid(1)
    make = lambda: DSCController(1, paper_bounds("a"))  # noqa: E731
    simulate_batch(robots[:2], [make(), make()], ref, duration=0.01, nthread=nthread)  # compile / load
    models = [compiled.with_userdata(r.model) for r in robots]
    nstep = int(round(duration / 1e-3))
    wall = wall_open = np.inf
    for _ in range(repeats):  # interleaved, minimum of each (the machine is shared)
        rs, w = _timed(lambda: simulate_batch(robots, [make() for _ in robots], ref, duration=duration,
                                              nthread=nthread))
        wall = min(wall, w)
        b = mujoco.batch.Batch(models[0], nsim=count, nthread=nthread, persistent=True)
        b.set_models(models)
        wall_open = min(wall_open, _timed(lambda b=b: b.step(nstep=nstep))[1])
        del b
    steps = sum(int(round(r.time[-1] / 1e-3)) + 1 for r in rs)
    emit(f"closed loop (simulate_batch, records, setup and Results included): {wall:.2f} s for {steps} member steps "
         f"= {steps / wall:.3g} steps/s; open-loop Batch.step of the same models: {wall_open:.2f} s for "
         f"{count * nstep} steps = {count * nstep / wall_open:.3g} steps/s; closed / open throughput = "
         f"{(steps / wall) / (count * nstep / wall_open):.0%} (diverged members: {sum(r.diverged for r in rs)})")
    emit()


class _ContinuousDSC:
    """The single-link DSC closed loop in continuous time for solve_ivp: plant (case a) + x3bar, x4bar, theta-hat,
    the law evaluated by DSCController.compute (the readable reference)."""

    def __init__(self, controller: DSCController, ref: Sinusoid, I=1.0, Mgl=3.0, K=5.0, J=1.0, B=4.0):
        self.c, self.ref, self.p = controller, ref, (I, Mgl, K, J, B)
        self.g = controller.gains

    def rhs(self, t, s):
        I, Mgl, K, J, B = self.p
        q1, v1, q2, v2, x3b, x4b, th = s
        c = self.c
        c.x3bar, c.x4bar, c.theta_hat = np.array([x3b]), np.array([x4b]), th
        out = c.compute(t, Measurement(np.array([q1]), np.array([v1]), np.array([q2]), np.array([v2])), self.ref(t))
        x3s, x4s, lam = c._pending
        u = float(out.u[0])
        return [v1, (-Mgl * np.sin(q1) - K * (q1 - q2)) / I, v2, (u - B * v2 - K * (q2 - q1)) / J,
                (x3s[0] - x3b) / self.g.tau3, (x4s[0] - x4b) / self.g.tau4, lam - self.g.sigma * th]


def _lean_rhs(controller: DSCController, ref: Sinusoid, I=1.0, Mgl=3.0, K=5.0, J=1.0, B=4.0):
    """The same single-link closed loop as _ContinuousDSC with the law written out in plain floats (what a user
    would hand to solve_ivp): no numpy inside the right-hand side."""
    import math
    g, b = controller.gains, controller.bounds
    k1, ku = controller._k_omega1, controller._k_u
    a, w, ph, off = float(ref.amplitude[0]), float(ref.omega[0]), float(ref.phase[0]), float(ref.offset[0])

    def phi(p, q, v):
        s = math.sin(q)
        return p.const + p.q2 * q * q + p.sin2 * s * s + p.v2 * v * v + p.v4 * v ** 4

    def rhs(t, st):
        q1, v1, q2, v2, x3b, x4b, th = st
        arg = w * t + ph
        qd, dqd = off + a * math.sin(arg), a * w * math.cos(arg)
        z1 = q1 - qd
        z2 = (v1 - dqd) + (g.c1 + 1) * z1
        om1 = (phi(b.phi0, q1, v1) + phi(b.phi1, q1, v1)) / g.delta1 + k1
        x3s = -(g.c2 + 0.5 + om1 * th) * z2
        z3 = q2 - x3b
        x4s = -(1.5 + g.c3) * z3 - (x3b - x3s) / g.tau3
        z4 = v2 - x4b
        om2 = (q1 - q2) ** 2 / (2 * g.eps1) + phi(b.phi2, q2, v2) / (2 * g.eps2)
        u = -(ku + om2 * th) * z4
        lam = g.gamma * (om1 * z2 * z2 + om2 * z4 * z4)
        return [v1, (-Mgl * math.sin(q1) - K * (q1 - q2)) / I, v2, (u - B * v2 - K * (q2 - q1)) / J,
                (x3s - x3b) / g.tau3, (x4s - x4b) / g.tau4, lam - g.sigma * th]
    return rhs


def section_paper_ode() -> None:
    from scipy.integrate import solve_ivp
    emit("## 3. The paper's 20 s single-link run (case a, printed gains, initial 'reference') against solve_ivp")
    emit()
    pc = paper_case("a")
    ref = Sinusoid(1)
    make = lambda: DSCController(1, paper_bounds("a"))  # noqa: E731
    simulate(pc.robot, make(), ref, duration=0.01, backend="compiled")
    runs = {}
    for dt in (1e-3, 1e-4):
        rb = pc.robot.with_timestep(dt)
        runs[dt] = _timed(lambda rb=rb: simulate(rb, make(), ref, duration=20.0, backend="compiled",
                                                 record_rate=1000.0))
    r_py, w_py = _timed(lambda: simulate(pc.robot, make(), ref, duration=20.0))
    c0 = make()
    r0 = runs[1e-3][0]
    c0.reset(0.0, Measurement(r0["q1"][0], r0["dq1"][0], r0["q2"][0], r0["dq2"][0]), ref(0.0))
    s0 = [r0["q1"][0, 0], r0["dq1"][0, 0], r0["q2"][0, 0], r0["dq2"][0, 0], c0.x3bar[0], c0.x4bar[0], c0.theta_hat]
    t_eval = r0.time
    sys_ = _ContinuousDSC(make(), ref)
    lsoda, w_lsoda = _timed(lambda: solve_ivp(sys_.rhs, (0.0, 20.0), s0, method="LSODA", rtol=1e-8, atol=1e-10,
                                              t_eval=t_eval))
    tight, w_tight = _timed(lambda: solve_ivp(_ContinuousDSC(make(), ref).rhs, (0.0, 20.0), s0, method="DOP853",
                                              rtol=1e-12, atol=1e-13, t_eval=t_eval))
    lean, w_lean = _timed(lambda: solve_ivp(_lean_rhs(make(), ref), (0.0, 20.0), s0, method="LSODA", rtol=1e-8,
                                            atol=1e-10, t_eval=t_eval))
    truth = tight.y[0]
    emit("| integration | wall [s] | max abs q1 error vs DOP853 rtol 1e-12 [rad] | max abs q1 - LSODA [rad] |")
    emit("|---|---|---|---|")
    for dt, (r, w) in runs.items():
        q = r["q1"][:, 0]
        k = min(len(q), len(truth))
        emit(f"| testbed compiled, dt = {dt:g} s (semi-implicit Euler, zero-order hold) | {w:.3f} | "
             f"{np.max(np.abs(q[:k] - truth[:k])):.3g} | {np.max(np.abs(q[:k] - lsoda.y[0][:k])):.3g} |")
    emit(f"| testbed Python loop, dt = 0.001 s | {w_py:.3f} | "
         f"{np.max(np.abs(r_py['q1'][:, 0] - truth)):.3g} | {np.max(np.abs(r_py['q1'][:, 0] - lsoda.y[0])):.3g} |")
    emit(f"| solve_ivp LSODA rtol 1e-8 (atol 1e-10), right-hand side through DSCController.compute | {w_lsoda:.3f} | "
         f"{np.max(np.abs(lsoda.y[0] - truth)):.3g} | 0 |")
    emit(f"| solve_ivp LSODA rtol 1e-8 (atol 1e-10), the law in plain floats | {w_lean:.3f} | "
         f"{np.max(np.abs(lean.y[0] - truth)):.3g} | {np.max(np.abs(lean.y[0] - lsoda.y[0])):.3g} |")
    emit(f"| solve_ivp DOP853 rtol 1e-12 (reference) | {w_tight:.3f} | 0 | "
         f"{np.max(np.abs(lsoda.y[0] - truth)):.3g} |")
    emit()
    emit(f"Speed-up of the compiled testbed at dt = 1 ms over LSODA (plain-float right-hand side): "
         f"{w_lean / runs[1e-3][1]:.1f}x ({w_lsoda / runs[1e-3][1]:.1f}x over the one through DSCController); at "
         f"dt = 0.1 ms: {w_lean / runs[1e-4][1]:.1f}x. The testbed's error is the zero-order hold and Euler step "
         "(first order in dt: 10x smaller at dt/10), LSODA's its tolerance: at matched accuracy LSODA wins here.")
    emit()


def section_three_link(duration: float) -> None:
    emit(f"## 4. three_link, {duration:g} s with the tuning rule (bounds on the workspace box [-1, 1]^3)")
    emit()
    robot, ctrls, ref, init = _setup("three_link")
    make = ctrls["dsc (tuning rule)"]
    dt = float(robot.model.opt.timestep)
    simulate(robot, make(), ref, duration=10 * dt, initial=init, backend="compiled")
    r, wall = _timed(lambda: simulate(robot, make(), ref, duration=duration, initial=init, backend="compiled"))
    met = metrics(r, t_transient=1.0)
    emit(f"dt = {dt:.3g} s, {int(round(duration / dt))} steps: wall {wall:.1f} s ({wall / (duration / dt) * 1e6:.2f} "
         f"us/step), diverged: {r.diverged}, max abs z1 over [1, {duration:g}] s = {met['max_abs_error']:.3g} rad, "
         f"{r.time.size} rows recorded")
    emit()


def section_memory(duration: float) -> None:
    emit(f"## 5. A {duration:g} s single-link run at dt = 1e-3 s and 1e-6 s, recorded at 1 kHz")
    emit()
    pc = paper_case("a")
    ref = Sinusoid(1)
    make = lambda: DSCController(1, paper_bounds("a"))  # noqa: E731
    simulate(pc.robot, make(), ref, duration=0.01, backend="compiled")
    emit("| dt [s] | steps | wall [s] | peak Python memory during the run [MB] | result.npz [bytes] | rows |")
    emit("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for dt in (1e-3, 1e-6):
            rb = pc.robot.with_timestep(dt)
            tracemalloc.start()
            r, wall = _timed(lambda rb=rb: simulate(rb, make(), ref, duration=duration, backend="compiled",
                                                    record_rate=1000.0))
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            p = r.save(Path(tmp) / f"r{dt}.npz")
            emit(f"| {dt:g} | {int(round(duration / dt))} | {wall:.1f} | {peak / 1e6:.2f} | {p.stat().st_size} | "
                 f"{r.time.size} |")
    emit()


def _malloc_trim() -> None:
    """glibc's malloc_trim(0) where available (Linux): give freed heap pages back to the OS."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _rss_mb() -> float:
    """Resident memory of this process now [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) / 1e3
    return float("nan")


def section_sweep(count: int, batch_size: int, nthread: int) -> None:
    emit(f"## 6. A {count}-sample single-link sweep, 5 s each, in batches of {batch_size} on {nthread} threads")
    emit()
    ref = Sinusoid(1)
    make = lambda: DSCController(1, paper_bounds("a"))  # noqa: E731
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    errs, div = [], 0
    rss_mid = None
    for start in range(0, count, batch_size):
        robots = _sweep_members(min(batch_size, count - start), 100 + start)
        for r in simulate_batch(robots, [make() for _ in robots], ref, duration=5.0, nthread=nthread):
            met = metrics(r, t_transient=2.0)
            errs.append(met["max_abs_error"])
            div += r.diverged
        del robots
        gc.collect()
        _malloc_trim()  # return freed model copies to the OS, so that the resident size shows what is kept
        if start == batch_size:
            rss_mid = _rss_mb()
    wall = time.perf_counter() - t0
    rss1 = _rss_mb()
    emit(f"{count} samples in {wall:.1f} s ({wall / count * 1e3:.1f} ms per sample; extrapolated to 10,000 samples: "
         f"{wall / count * 1e4:.0f} s); diverged {div}; median max abs z1 over [2, 5] s = {np.nanmedian(errs):.3g} "
         "rad; "
         f"resident memory before {rss0:.0f} MB, after the second batch {(rss_mid or rss1):.0f} MB, at the end "
         f"{rss1:.0f} MB (only metrics are kept per sample; each batch makes {batch_size} perturbed model copies of "
         f"{mujoco.mj_sizeModel(paper_case('a').robot.model) / 1e6:.1f} MB each)")
    emit()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000, help="compiled steps per model in section 1")
    ap.add_argument("--py-steps", type=int, default=2000, help="Python-loop steps per model in section 1")
    ap.add_argument("--batch", type=int, default=64, help="members in section 2")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--three-link-duration", type=float, default=10.0)
    ap.add_argument("--memory-duration", type=float, default=20.0)
    ap.add_argument("--sweep", type=int, default=10_000, help="samples in section 6")
    ap.add_argument("--sweep-batch", type=int, default=250)
    ap.add_argument("--repeats", type=int, default=3, help="repetitions in sections 1 and 2 (minimum reported)")
    ap.add_argument("--only", default="123456", help="sections to run, e.g. 13")
    ap.add_argument("--models", default="", help="section 1: only these models (comma-separated)")
    ap.add_argument("--controllers", default="", 
                    help="section 1: only controllers starting with these (comma-separated)")
    ap.add_argument("--out", type=Path, default=OUT, help=f"where to write the tables (default {OUT})")
    a = ap.parse_args(argv)
    emit("# Compiled closed loop: benchmark (benchmarks/fast_path.py)")
    emit()
    emit(f"MuJoCo {mujoco.__version__}, numba {numba.__version__}, Python {platform.python_version()}, "
         f"{platform.machine()}, command `python benchmarks/fast_path.py {' '.join(argv or sys.argv[1:])}`. "
         "Timings are wall times on a shared machine (other jobs running): compare ratios measured back to back.")
    emit()
    if "1" in a.only:
        section_step_cost(a.steps, a.py_steps, a.repeats, models=tuple(filter(None, a.models.split(","))),
                          controllers=tuple(filter(None, a.controllers.split(","))))
    if "2" in a.only:
        section_batch(a.batch, a.threads, 5.0, a.repeats)
    if "3" in a.only:
        section_paper_ode()
    if "4" in a.only:
        section_three_link(a.three_link_duration)
    if "5" in a.only:
        section_memory(a.memory_duration)
    if "6" in a.only:
        section_sweep(a.sweep, a.sweep_batch, a.threads)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(LINES) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
