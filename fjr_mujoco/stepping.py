"""What both step loops share: the plant-side data of a run and the one place its Result is made.

The Python loop (:mod:`fjr_mujoco.simulate`) and the compiled one (:mod:`fjr_mujoco.compiled`) both read these:
disturbances as torque terms, divergence limits and the divergence test of one record row, the initial plant
state, the loop settings (control and record periods), MuJoCo's warning counters, the loop's outcome and the
Result built from it. Nothing here steps MuJoCo.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from fjr_mujoco.controllers.base import Controller, Measurement
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.reference import Reference
from fjr_mujoco.result import Result
from fjr_mujoco.robot import RobotModel

DisturbanceFn = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
INITIAL_MODES = ("rest", "reference", "consistent")
#: Signals every record holds, each (rows, n), in this order; the controller's own signals follow. ``u`` is the
#: commanded torque (what the law asks, written to ``ctrl``), ``u_applied`` MuJoCo's ``actuator_force`` (the
#: torque the motor applied, clamped to the rating; NaN in the row a run stopped at, where no step was taken).
BASE_SIGNALS = ("q1", "dq1", "q2", "dq2", "qd", "dqd", "ddqd", "u", "u_applied")


@dataclass(frozen=True, eq=False)
class TorqueTerms:
    """f(t, q, q') = a cos q + c + s sin(w t + ph), per joint (each (n,)), terms whose coefficients are all zero left
    out: the disturbance family of :func:`fjr_mujoco.perturb.make_disturbance` and the paper's case b, as data, so
    that the compiled backend (:mod:`fjr_mujoco.compiled`) can evaluate it. Units: a, c, s [N m], w [rad/s],
    ph [rad]."""

    a: np.ndarray
    c: np.ndarray
    s: np.ndarray
    w: np.ndarray
    ph: np.ndarray

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        vals = []
        if np.any(self.a):
            vals.append(self.a * np.cos(q))
        if np.any(self.c):
            vals.append(self.c)
        if np.any(self.s):
            vals.append(self.s * np.sin(self.w * t + self.ph))
        if not vals:
            return np.zeros_like(np.asarray(q, dtype=float))
        return vals[0] if len(vals) == 1 else sum(vals)

    @classmethod
    def cosine(cls, a) -> TorqueTerms:
        a = np.atleast_1d(np.asarray(a, dtype=float))
        z = np.zeros_like(a)
        return cls(a, z, z.copy(), z.copy(), z.copy())


@dataclass(frozen=True)
class Disturbance:
    """External torques of eqs. (1)-(2): f1(t, q1, q1') on the links, f2(t, q2, q2') on the rotors, (n,) each.

    They enter as in the paper, on the left-hand side: M q1'' + ... + f1 = 0, B q2'' + ... + f2 = u.
    """

    f1: DisturbanceFn | None = None
    f2: DisturbanceFn | None = None
    description: str = ""


@dataclass(frozen=True)
class DivergenceLimits:
    """A run is stopped as diverged when any |q| [rad], |q'| [rad/s] or |u| [N m] exceeds these."""

    angle: float = 1e3
    rate: float = 1e5
    torque: float = 1e8


@dataclass(frozen=True)
class InitialState:
    """Plant state at t = 0, each (n,)."""

    q1: np.ndarray
    dq1: np.ndarray
    q2: np.ndarray
    dq2: np.ndarray

    def as_dict(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in asdict(self).items()}


def gravity(robot: RobotModel, q1: np.ndarray, data: mujoco.MjData | None = None) -> np.ndarray:
    """(n,) gravity torque on the links at q1 (rotors at q2 = q1, all at rest); ``data``: a scratch MjData."""
    d = mujoco.MjData(robot.model) if data is None else data
    if data is not None:
        mujoco.mj_resetData(robot.model, d)
    d.qpos[robot.link_qpos] = q1
    d.qpos[robot.rotor_qpos] = q1
    mujoco.mj_forward(robot.model, d)
    return d.qfrc_bias[robot.link_dof].copy()


def consistent_initial_state(robot: RobotModel, reference: Reference, controller: Controller) -> InitialState:
    """Rest state that the controller itself holds at t = 0 (mode ``"consistent"``).

    Link and rotor at rest, the rotor at the static deflection q2 = q1 + K^-1 g(q1), and q1 solved so that
    the controller's torque right after ``reset`` is the torque that holds the rotor there, u(0) = K (q2 - q1).
    Physically: the robot was held still by this controller before t = 0. For a law without feed-forward
    (the DSC law's x3*) q1(0) sits off qd(0) by the law's static error; z3(0), z4(0) are then small instead of
    the whole static rotor angle. Uses a copy of nothing: the controller is reset again by ``simulate``. For a
    :class:`~fjr_mujoco.controllers.nonideal.NonIdealController` the state is the one its ideal inner law holds.
    """
    from scipy.optimize import root

    # a non-ideal wrapper (noise, quantisation, delay) acts from t = 0 on: the state before it is the one the ideal
    # law holds, so the solve uses the wrapped controller (noise draws would make the residual random)
    controller = getattr(controller, "inner", controller)
    ref = reference.sample(0.0, int(getattr(controller, "reference_order", 2)))
    K = robot.stiffness
    z = np.zeros(robot.n)

    def residual(q1):
        q2 = q1 + gravity(robot, q1) / K
        meas = Measurement(q1, z, q2, z)
        controller.reset(0.0, meas, ref)
        return (np.asarray(controller.compute(0.0, meas, ref).u) - K * (q2 - q1)) / K

    # Powell's hybrid method first (fast, the default); on very stiff high-gain loops (panda_flex with the
    # tuning rule: residual ~ 1e4 rad at q1 = qd(0)) it stalls, and the Newton-Krylov solver is tried.
    msgs = []
    for method, kw in (("hybr", {"tol": 1e-12}), ("krylov", {})):
        sol = root(residual, ref.qd.copy(), method=method, **kw)
        q1 = sol.x
        if np.all(np.isfinite(q1)) and np.max(np.abs(residual(q1))) <= 1e-8:
            return InitialState(q1, z.copy(), q1 + gravity(robot, q1) / K, z.copy())
        msgs.append(f"{method}: {' '.join(str(sol.message).split())}")
    raise ConfigError(f"{robot.source}: no consistent initial state found for this controller ({'; '.join(msgs)})")


def initial_state(robot: RobotModel, reference: Reference, mode: str = "reference",
                  controller: Controller | None = None, *, data: mujoco.MjData | None = None) -> InitialState:
    """A documented initial state (the paper does not give one).

    ``"rest"``: every rate zero, link and rotor aligned at q1 = q2 = 0, or at the nearest end of a link joint's
    range where 0 lies outside it (Panda joint 4 is in [-3.07, -0.07] rad: it starts at -0.07 rad, on its range,
    not against its limit); no spring deflection, so the link is not held against gravity.
    ``"reference"``: the link on the reference, q1 = qd(0), q1' = qd'(0); the rotor at the spring deflection
    that holds the link statically, q2 = q1 + K^-1 g(q1) (g: MuJoCo's gravity torque), and at rest, q2' = 0.
    ``"consistent"``: see :func:`consistent_initial_state` (needs ``controller``).
    ``data``: a scratch MjData of the robot's model for the gravity torque (saves allocating one).
    """
    n = robot.n
    if mode == "rest":
        z = np.zeros(n)
        lo, hi = robot.ranges().T
        q = np.clip(z, lo, hi)
        return InitialState(q, z.copy(), q.copy(), z.copy())
    if mode == "consistent":
        if controller is None:
            raise ConfigError("initial state 'consistent' needs the controller")
        return consistent_initial_state(robot, reference, controller)
    if mode != "reference":
        raise ConfigError(f"initial state '{mode}' is unknown; choose one of {INITIAL_MODES}")
    ref = reference(0.0)
    grav = gravity(robot, ref.qd, data)
    q2 = ref.qd + grav / robot.stiffness
    return InitialState(ref.qd.copy(), ref.dqd.copy(), q2, np.zeros(n))


BACKENDS = ("python", "compiled", "auto")
DEFAULT_MAX_RECORD_RATE = 1000.0  # [Hz]: the default record rate is the control rate or this, whichever is slower


def loop_settings(dt: float, duration: float, control_every, record_every, record_rate) -> tuple[int, int]:
    """(control_every, record_every) of a step loop, checked: duration > 0 s, control_every a whole number >= 1,
    the record spacing of :func:`resolve_record_every`. Shared by :func:`simulate` and
    :func:`fjr_mujoco.compiled.simulate_batch`."""
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be > 0 s, got {duration}")
    if int(control_every) != control_every or control_every < 1:
        raise ConfigError(f"control_every must be a whole number >= 1 of physics steps, got {control_every}")
    control_every = int(control_every)
    return control_every, resolve_record_every(dt, control_every, record_every, record_rate)


def resolve_record_every(dt: float, control_every: int, record_every: int | None,
                         record_rate: float | None) -> int:
    """Physics steps between records: ``record_every`` if given, else round(1 / (record_rate dt)) (at least 1;
    ``record_rate = inf`` records every step); neither: the control rate 1/(control_every dt) or 1 kHz, whichever
    is slower. Giving both is refused."""
    if record_every is not None and record_rate is not None:
        raise ConfigError(f"give record_every or record_rate, not both (got {record_every} and {record_rate})")
    if record_every is not None:
        if int(record_every) != record_every or record_every < 1:
            raise ConfigError(f"record_every must be a whole number >= 1 of physics steps, got {record_every}")
        return int(record_every)
    if record_rate is None:
        record_rate = min(1.0 / (control_every * dt), DEFAULT_MAX_RECORD_RATE)
    if not (record_rate > 0):  # NaN fails too
        raise ConfigError(f"record_rate must be > 0 Hz (inf: every step), got {record_rate}")
    return max(1, int(round(1.0 / (record_rate * dt)))) if np.isfinite(record_rate) else 1


@dataclass
class LoopOutcome:
    """What a step loop (the Python one of :mod:`fjr_mujoco.simulate` or the compiled one in
    :mod:`fjr_mujoco.compiled`) hands back to the
    one place that builds the :class:`Result`: the record rows (``keep`` of them are valid), how it ended, the
    per-step peak |u| and MuJoCo's warning counters (name -> count, those > 0); ``peak_applied``: the per-step peak
    |applied torque| (n,) [N m]; ``saturated``: per joint, the number of control periods whose applied torque
    differed from the commanded one (MuJoCo clamped it); ``periods``: the number of control periods run."""

    time: np.ndarray
    base: dict[str, np.ndarray]
    ctrl_log: dict[str, np.ndarray]
    keep: int
    divergence: dict | None
    interrupted: bool
    peak_u: np.ndarray
    warnings: dict[str, int]
    peak_applied: np.ndarray | None = None
    saturated: np.ndarray | None = None
    periods: int = 0
    saturated_any: int = 0  # control periods in which at least one motor was clamped


def warning_counts(d: mujoco.MjData) -> dict[str, int]:
    """MuJoCo's warning counters of d that are > 0, by name."""
    return {mujoco.mjtWarning(i).name: int(d.warning[i].number) for i in range(len(d.warning))
            if d.warning[i].number > 0}



def initial_data(robot: RobotModel, x0: InitialState, model: mujoco.MjModel | None = None,
                  data: mujoco.MjData | None = None) -> mujoco.MjData:
    """A fresh MjData of ``model`` (default the robot's) at the plant state x0 (``data``: reset and reused)."""
    model = robot.model if model is None else model
    if data is None:
        d = mujoco.MjData(model)
    else:
        d = data
        mujoco.mj_resetData(model, d)
    d.qpos[robot.link_qpos] = x0.q1
    d.qvel[robot.link_dof] = x0.dq1
    d.qpos[robot.rotor_qpos] = x0.q2
    d.qvel[robot.rotor_dof] = x0.dq2
    return d


def qacc_divergence(t: float) -> dict:
    """The divergence record of a step after which MuJoCo reported a bad acceleration (at time t [s])."""
    return {"time": t, "signal": "qacc",
            "reason": "MuJoCo reported a bad (non-finite or huge) acceleration and would reset the state",
            "value": None}


def build_result(robot: RobotModel, controller: Controller, reference: Reference, out: LoopOutcome, *,
                  x0: InitialState, initial, duration: float, control_every: int, record_every: int,
                  disturbance: Disturbance | None, backend: str, notes: list[str], wall0: float,
                  meta: dict | None) -> Result:
    """The one place a Result is made from a step loop's outcome (both backends)."""
    m = robot.model
    dt = float(m.opt.timestep)
    warnings = out.warnings
    divergence = out.divergence
    result_meta = {
        "model": robot.source, "n": robot.n,
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_"),
        "control_every": control_every, "record_every": record_every, "peak_abs_u": out.peak_u.tolist(),
        "control_period": control_every * dt, "duration": duration,
        "torque_limit": [float(v) if np.isfinite(v) else None for v in robot.torque_limit],
        "peak_abs_u_applied": None if out.peak_applied is None else out.peak_applied.tolist(),
        "saturated_periods": None if out.saturated is None else [int(v) for v in out.saturated],
        "saturated_periods_any": int(out.saturated_any), "control_periods": int(out.periods),
        "controller": controller.describe(), "reference": reference.describe(),
        "initial_state": x0.as_dict() | ({"mode": initial} if isinstance(initial, str) else {}),
        "disturbance": disturbance.description if disturbance else "none",
        "mujoco_warnings": warnings,
        "mujoco_version": mujoco.__version__, "backend": backend, "backend_notes": notes,
        "wall_time_s": _time.perf_counter() - wall0,
        **(meta or {}),
    }
    keep = out.keep
    sig = {key: v[:keep] for key, v in out.base.items()}
    sig.update({key: v[:keep] for key, v in out.ctrl_log.items()})
    if divergence is not None:
        divergence["likely_cause"] = diagnose_divergence(out.time[:keep], sig, dt * control_every)
    return Result.from_run(out.time[:keep], sig, dt=dt, joint_names=robot.joint_names, divergence=divergence,
                           interrupted=out.interrupted, meta=result_meta)


def diagnose_divergence(t: np.ndarray, sig: dict[str, np.ndarray], control_period: float) -> str:
    """A heuristic reading of the last recorded samples before a divergence (a hint, not a proof).

    - torque that alternates in sign from one control period to the next: the loop gain is too high for the
      sampling (time step / control period);
    - theta-hat grown by more than a factor 10: the adaptation drove the gains up (adaptive finite escape);
    - otherwise the gains or the initial state (a large initial error through high-gain stages).
    """
    u = sig.get("u")
    if u is None or len(u) < 2:
        return "diverged at the first step: initial state or gains (a torque burst from a large initial error)"
    tail = u[-min(len(u), 12):]
    du = np.sign(tail[1:]) * np.sign(tail[:-1])
    th = sig.get("theta_hat")
    parts = []
    if len(tail) >= 6 and np.mean(du < 0) > 0.8:
        parts.append(f"time step / control period ({control_period:g} s) too large for the loop gain: the torque "
                     "alternates in sign every period")
    if th is not None and len(th) and th[0] > 0 and th[-1] / th[0] > 10:
        parts.append(f"adaptation: theta-hat grew from {th[0]:.3g} to {th[-1]:.3g} in {t[-1] - t[0]:.3g} s")
    if not parts:
        parts.append("gains or initial state: the error grew through the high-gain stages")
    return "; ".join(parts)


def check_row(t, meas: Measurement, u, signals, limits: DivergenceLimits, robot: RobotModel) -> dict | None:
    """Divergence test on the current row; None when everything is finite and within limits."""
    for name, v, lim in (("q1", meas.q1, limits.angle), ("q2", meas.q2, limits.angle),
                         ("dq1", meas.dq1, limits.rate), ("dq2", meas.dq2, limits.rate), ("u", u, limits.torque)):
        bad = ~np.isfinite(v) | (np.abs(v) > lim)
        if np.any(bad):
            j = int(np.argmax(bad))
            finite = bool(np.all(np.isfinite(v)))
            what = "non-finite" if not np.isfinite(v[j]) else f"|{name}| = {abs(v[j]):.3g} > {lim:.3g}"
            return {"time": t, "signal": name, "joint": robot.joint_names[j], "value": float(v[j]),
                    "reason": what, "finite_row": finite and all(
                        np.all(np.isfinite(s)) for s in signals.values())}
    th = signals.get("theta_hat")
    if th is not None and not np.isfinite(th):
        return {"time": t, "signal": "theta_hat", "joint": None, "value": float(th), "reason": "non-finite",
                "finite_row": False}
    return None


