"""The simulation loop: owns MjData, gives the controller fresh sensor data, applies torques and disturbances.

Per physics step of length dt (``model.opt.timestep``):
  1. positions, velocities and sensors of the current state are computed (``mj_step1`` for the Euler family,
     ``mj_forward`` before ``mj_step`` for RK4, whose split step would not be RK4);
  2. every ``control_every`` steps the controller computes u from those sensors and integrates its own states
     over the control period (zero-order hold);
  3. u goes to the motors (MuJoCo clamps the applied torque, ``actuator_force``, to the motor's rating when the
     model has one; both are recorded, as ``u`` and ``u_applied``), the disturbances -f1(q1, q1'), -f2(q2, q2')
     to ``qfrc_applied`` (the paper writes f1, f2 on the left-hand side of eqs. 1-2);
  4. the state is integrated (``mj_step2`` / ``mj_step``).
A run stops at the first non-finite or runaway value (or a MuJoCo bad-acceleration warning, after which
MuJoCo would silently reset the state) and keeps everything recorded before it.
"""


from __future__ import annotations

import time as _time
from collections.abc import Callable

import mujoco
import numpy as np

from fjr_mujoco.controllers.base import Controller, Measurement
from fjr_mujoco.errors import ConfigError, SimulationError
from fjr_mujoco.reference import Reference
from fjr_mujoco.result import Result
from fjr_mujoco.robot import RobotModel
from fjr_mujoco.stepping import (  # noqa: F401  (re-exported: the loop's public vocabulary)
    BACKENDS,
    BASE_SIGNALS,
    DEFAULT_MAX_RECORD_RATE,
    INITIAL_MODES,
    Disturbance,
    DisturbanceFn,
    DivergenceLimits,
    InitialState,
    LoopOutcome,
    TorqueTerms,
    build_result,
    check_row,
    consistent_initial_state,
    diagnose_divergence,
    gravity,
    initial_data,
    initial_state,
    loop_settings,
    qacc_divergence,
    resolve_record_every,
    warning_counts,
)


def simulate(
    robot: RobotModel,
    controller: Controller,
    reference: Reference,
    *,
    duration: float,
    initial: InitialState | str = "reference",
    control_every: int = 1,
    record_every: int | None = None,
    record_rate: float | None = None,
    backend: str = "python",
    disturbance: Disturbance | None = None,
    limits: DivergenceLimits | None = None,
    meta: dict | None = None,
    progress: Callable[[float], None] | None = None,
) -> Result:
    """Run the closed loop for ``duration`` seconds; returns a :class:`Result` (partial if it diverged).

    ``control_every``: the controller runs every that many physics steps (zero-order hold in between).
    Records: one row every ``record_every`` physics steps, or at ``record_rate`` [Hz] (``inf``: every step);
    neither given: at the control rate or 1 kHz, whichever is slower (:func:`resolve_record_every`), so the size
    of a record does not grow with 1/dt. The divergence test and the peak |u| still see every step, and the row
    at which a run stops is always recorded.
    ``backend``: ``"python"`` (this module's loop, the readable reference), ``"compiled"`` (the control law and
    its states in compiled code called by MuJoCo, :mod:`fjr_mujoco.compiled`; refuses with ConfigError what it
    cannot compile) or ``"auto"`` (compiled when possible, else python). Both give a Result of the same shape.
    ``progress(t)`` is called every 1000 steps (python) or after each chunk of steps (compiled); a
    KeyboardInterrupt raised there or by Ctrl-C keeps the partial result (``meta['interrupted']``).
    """
    m = robot.model
    dt = float(m.opt.timestep)
    n = robot.n
    if controller.n != n or reference.n != n:
        raise ConfigError(f"{robot.source}: model has {n} flexible joints but the controller has "
                          f"{controller.n} and the reference {reference.n}")
    control_every, record_every = loop_settings(dt, duration, control_every, record_every, record_rate)
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    limits = limits or DivergenceLimits()
    notes = []
    kernel = None
    if backend != "python":
        try:
            from fjr_mujoco import compiled
        except ImportError as exc:  # numba missing or broken: only this module's loop works
            compiled, reason = None, f"the compiled loop cannot be imported ({exc}); install numba"
        if compiled is not None:
            try:
                kernel, reason = compiled.compiled_kernel(robot, controller, reference, disturbance), None
            except ConfigError as exc:
                reason = str(exc)
        if reason is not None and backend == "compiled":
            raise ConfigError(f"backend 'compiled': {reason}; use backend='python'")
        if reason is not None:
            notes.append(f"backend 'auto' fell back to python: {reason}")
        backend = "python" if reason is not None else "compiled"
    x0 = initial_state(robot, reference, initial, controller) if isinstance(initial, str) else initial
    steps = int(round(duration / dt))
    wall0 = _time.perf_counter()
    if backend == "compiled":
        from fjr_mujoco import compiled
        out = compiled.run_loop(robot, controller, reference, x0, steps=steps, control_every=control_every,
                                record_every=record_every, limits=limits, progress=progress, disturbance=disturbance,
                                kernel=kernel)
    else:
        out = _python_loop(robot, controller, reference, x0, steps=steps, control_every=control_every,
                           record_every=record_every, disturbance=disturbance, limits=limits, progress=progress)
    return build_result(robot, controller, reference, out, x0=x0, initial=initial, duration=duration,
                         control_every=control_every, record_every=record_every, disturbance=disturbance,
                         backend=backend, notes=notes, wall0=wall0, meta=meta)



def _python_loop(robot: RobotModel, controller: Controller, reference: Reference, x0: InitialState, *,
                 steps: int, control_every: int, record_every: int, disturbance: Disturbance | None,
                 limits: DivergenceLimits, progress: Callable[[float], None] | None) -> LoopOutcome:
    """The reference step loop (see the module docstring): Python calls the controller on every control step."""
    m = robot.model
    dt = float(m.opt.timestep)
    n = robot.n
    d = initial_data(robot, x0)
    split = m.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
    sens = d.sensordata
    s1, s2, s3, s4 = robot.sensor_q1, robot.sensor_dq1, robot.sensor_q2, robot.sensor_dq2
    act, ldof, rdof = robot.actuator_id, robot.link_dof, robot.rotor_dof
    f1 = disturbance.f1 if disturbance else None
    f2 = disturbance.f2 if disturbance else None
    ref_order = int(getattr(controller, "reference_order", 2))  # derivatives of q_d the law declares it needs
    badqacc = d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]  # a live view of MuJoCo's counter

    rows = (steps + record_every - 1) // record_every + 1  # + the row at which a run may stop
    time_arr = np.empty(rows)
    base = {k: np.empty((rows, n)) for k in BASE_SIGNALS}
    ctrl_log: dict[str, np.ndarray] = {}
    divergence = None
    u = np.zeros(n)
    signals: dict = {}
    keep = None
    j = 0  # next record row
    peak_u = np.zeros(n)  # max |u| per joint over every step (the record may be thinned by record_every)
    applied = d.actuator_force  # MuJoCo's applied torque of the last step (clamped to the rating): a live view
    peak_applied = np.zeros(n)
    saturated = np.zeros(n, dtype=np.int64)  # control periods in which MuJoCo clamped the torque, per joint
    delayed = bool(np.any(robot.model.actuator_delay[robot.actuator_id] > 0))
    rated = robot.torque_limit
    periods = saturated_any = 0
    lim = np.concatenate([np.full(2 * n, limits.angle), np.full(2 * n, limits.rate), np.full(n, limits.torque)])
    interrupted = False
    try:
        for k in range(steps):
            if split:
                mujoco.mj_step1(m, d)
            else:
                mujoco.mj_forward(m, d)
            t = float(d.time)
            meas = Measurement(sens[s1], sens[s2], sens[s3], sens[s4])  # index arrays: each read is a copy
            ref = reference(t) if ref_order <= 2 else reference.sample(t, ref_order)
            if k == 0:
                controller.reset(t, meas, ref)
            if k % control_every == 0:
                out = controller.compute(t, meas, ref)
                u = np.asarray(out.u, dtype=float)
                signals = out.signals
                controller.advance(control_every * dt)
                if not ctrl_log:
                    ctrl_log = {key: np.empty((rows, *np.shape(v))) for key, v in signals.items()}
            # fast path of the divergence test (a NaN fails the comparison); the detailed test names the signal
            ok = bool((np.abs(np.concatenate((meas.q1, meas.q2, meas.dq1, meas.dq2, u))) <= lim).all())
            divergence = None if ok and np.all(np.isfinite(signals.get("theta_hat", 0.0))) else \
                check_row(t, meas, u, signals, limits, robot)
            if divergence is None:
                np.maximum(peak_u, np.abs(u), out=peak_u)
            recorded = divergence is not None or k % record_every == 0
            if recorded:
                time_arr[j] = t
                for key, v in (("q1", meas.q1), ("dq1", meas.dq1), ("q2", meas.q2), ("dq2", meas.dq2),
                               ("qd", ref.qd), ("dqd", ref.dqd), ("ddqd", ref.ddqd), ("u", u)):
                    base[key][j] = v
                base["u_applied"][j] = np.nan  # filled after the step (none is taken at a divergence)
                for key, v in signals.items():
                    ctrl_log[key][j] = v
                j += 1
            if divergence is not None:
                keep = j if divergence.pop("finite_row") else j - 1  # drop a non-finite row
                break
            d.ctrl[act] = u
            if f1 is not None:
                d.qfrc_applied[ldof] = -np.asarray(f1(t, meas.q1, meas.dq1))
            if f2 is not None:
                d.qfrc_applied[rdof] = -np.asarray(f2(t, meas.q2, meas.dq2))
            before = badqacc.number
            if split:
                mujoco.mj_step2(m, d)
            else:
                mujoco.mj_step(m, d)
            if badqacc.number > before:
                divergence = qacc_divergence(t + dt)
                keep = j
                break
            u_app = applied[act]  # the torque this step applied (mj_step2 computed it from ctrl)
            if recorded:
                base["u_applied"][j - 1] = u_app
            np.maximum(peak_applied, np.abs(u_app), out=peak_applied)
            if k % control_every == 0:
                periods += 1
                # a delayed motor applies an earlier command: clamped = at its limit (else: applied != commanded)
                clamped = np.abs(u_app) >= rated if delayed else u_app != u
                saturated += clamped
                saturated_any += bool(clamped.any())
            if progress is not None and k % 1000 == 0:
                progress(t)
    except KeyboardInterrupt:  # keep what was recorded; the caller decides what to do
        interrupted = True
        keep = j
    return LoopOutcome(time_arr, base, ctrl_log, j if keep is None else keep, divergence, interrupted, peak_u,
                       warning_counts(d), peak_applied, saturated, periods, saturated_any)



def check_timestep(robot: RobotModel, *, max_ratio: float = 0.2) -> float:
    """Refuse a time step too large for the fastest spring mode: requires dt * omega_max <= max_ratio.

    Explicit integration of the spring (MuJoCo integrates position stiffness explicitly even with the
    implicit integrators) needs dt * omega well below 2; 0.2 keeps the per-step phase error small.
    Returns dt * omega.
    """
    omega = robot.fastest_mode()
    ratio = float(robot.model.opt.timestep) * omega
    if ratio > max_ratio:
        raise SimulationError(
            f"{robot.source}: time step {robot.model.opt.timestep:g} s is too large for the fastest spring mode "
            f"omega = {omega:.3g} rad/s (dt*omega = {ratio:.3g} > {max_ratio}); use dt <= {max_ratio / omega:.3g} s"
        )
    return ratio


def estimate_step_cost(robot: RobotModel, controller: Controller, reference: Reference, *, steps: int = 2000,
                       backend: str = "auto", initial="reference", repeats: int = 3) -> float:
    """Measured wall time per physics step [s] of this closed loop on this machine, for wall-time estimates such as
    ``fjr run --max-steps``: the marginal cost (the fastest of ``repeats`` runs of ``steps`` + 200 steps minus the
    fastest of ``repeats`` runs of 200, after a warm-up that compiles or loads the kernel), so the fixed cost of a
    run is left out; where timing noise swamps that difference (few steps on a busy machine), the longer run's
    wall time per step, an upper bound, instead. The controller is reset by each run; NaN when the loop diverges
    within the measurement."""
    dt = float(robot.model.opt.timestep)
    kw = dict(backend=backend, initial=initial, record_every=max(1, steps))
    simulate(robot, controller, reference, duration=10 * dt, **kw)
    best = {}
    for n in (200, steps + 200):
        for _ in range(max(1, repeats)):
            t0 = _time.perf_counter()
            r = simulate(robot, controller, reference, duration=n * dt, **kw)
            best[n] = min(best.get(n, np.inf), _time.perf_counter() - t0)
            if r.diverged:
                return float("nan")
    marginal = (best[steps + 200] - best[200]) / steps
    return marginal if marginal > 0 else best[steps + 200] / (steps + 200)
