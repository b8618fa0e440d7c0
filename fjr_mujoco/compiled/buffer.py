"""The sim buffer: one simulation's header, law parameters, controller states, held torque and signals,
reference parameters, peak |u|, the motors' clamp (MuJoCo's applied torque), peak applied torque, saturated
control periods and record array, as the compiled callback reads and writes them; and the
LoopOutcome made from it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from fjr_mujoco.compiled.kernel import Kernel, actuator_clamp
from fjr_mujoco.compiled.layout import MAGIC, LayoutError, counts_by_name
from fjr_mujoco.compiled.reference import ref_params
from fjr_mujoco.controllers.base import Controller, Measurement
from fjr_mujoco.errors import ConfigError, SimulationError
from fjr_mujoco.reference import Reference
from fjr_mujoco.robot import RobotModel
from fjr_mujoco.stepping import BASE_SIGNALS, LoopOutcome, check_row, qacc_divergence

# header words
(H_STATUS, H_K, H_J, H_ROWS, H_REC_EVERY, H_CTRL_EVERY, H_N, H_BADQACC0, H_LAST_T, H_DT_CTRL, H_REC_ADDR, H_WIDTH,
 H_PARAMS, H_STATE, H_IDX, H_REF, H_PEAK, H_U, H_SIG, H_NSIG, H_LIM, H_SCRATCH, H_SIZE, H_JERK, H_STEPS,
 H_DIST, H_WARN, H_CLAMP, H_PEAK_APPLIED, H_SAT, H_PERIODS, H_SAT_ANY, H_STAGES, H_STAGE, H_DT, H_LAW, H_DELAYED,
 H_PREV_ROW, H_PREV_PERIOD, H_RATED) = range(40)
HEADER = 40
#: ``H_DELAYED`` (a motor with MuJoCo's actuator delay): the applied torque of a step is not the clamped command but
#: the clamped command of ``delay`` earlier, which MuJoCo reads from its history buffer. The callback then takes it
#: from ``actuator_force`` in the NEXT step (which MuJoCo has not yet overwritten when the callback runs): the
#: record row of the previous step (``H_PREV_ROW``, -1: none), the peak applied torque and, if the previous step
#: was a control period (``H_PREV_PERIOD``), the saturated count as the Python loop counts it on a delayed motor
#: (|applied| >= the rating, section ``H_RATED``). The last step's is settled after the run (:func:`settle_delayed`).
#: Control-callback calls per physics step: MuJoCo's RK4 calls it at each of its 4 stages (once inside the step's
#: mj_forward, then once per further stage with the stage's time and the sensors of the step's start, which it does
#: not recompute); every other integrator once. ``H_STAGE`` counts the calls within the current step.
RK4_STAGES = 4
NWARNING = len(mujoco.MjData(mujoco.MjModel.from_xml_string("<mujoco/>")).warning)  #: MuJoCo's warning kinds
UNSIZED = 1 << 31  # nominal length of MuJoCo arrays the callback indexes only at validated indices
STATUS_RUNNING, STATUS_DIVERGED, STATUS_STAGE_LOST = 0, 1, 2
#: What STATUS_STAGE_LOST means, for the loops' SimulationError.
STAGE_LOST = ("the control callback was called out of the RK4 integrator's stage order in the step from "
              "t = {t:.9g} s (at a time other than the next stage's, as when mj_forward is called on the running "
              "MjData), so the torque would be held over the wrong stages; the run is stopped")


@dataclass
class SimBuffer:
    """One simulation's sim buffer and record array (kept alive while MuJoCo may use their addresses)."""

    buf: np.ndarray
    rec: np.ndarray
    kernel: Kernel
    n: int

    @property
    def status(self) -> int:
        return int(self.buf[H_STATUS])

    @property
    def rows(self) -> int:
        return int(self.buf[H_J])

    @property
    def steps_done(self) -> int:
        return int(self.buf[H_K])

    @property
    def last_t(self) -> float:
        return float(self.buf[H_LAST_T])

    @property
    def peak_u(self) -> np.ndarray:
        p = int(self.buf[H_PEAK])
        return self.buf[p:p + self.n].copy()

    @property
    def peak_applied(self) -> np.ndarray:
        p = int(self.buf[H_PEAK_APPLIED])
        return self.buf[p:p + self.n].copy()

    @property
    def saturated(self) -> np.ndarray:
        p = int(self.buf[H_SAT])
        return self.buf[p:p + self.n].astype(np.int64)

    @property
    def periods(self) -> int:
        return int(self.buf[H_PERIODS])

    @property
    def saturated_any(self) -> int:
        return int(self.buf[H_SAT_ANY])

    @property
    def stop_warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters (name -> count, those > 0) at the step where the callback found the run
        diverged (after that step's ``mj_step1``, where the Python loop stops): the callback copies them then."""
        if self.status != STATUS_DIVERGED:
            raise SimulationError("stop_warnings: the run did not stop on a divergence")
        w = int(self.buf[H_WARN])
        return counts_by_name(self.buf[w:w + NWARNING].astype(np.int64))

    def attach(self, d: mujoco.MjData) -> None:
        """Point d's userdata at this buffer (the callback then runs this simulation)."""
        ud = d.userdata.view(np.int64)
        ud[1] = self.buf.ctypes.data
        ud[0] = MAGIC


def _dist_params(disturbance, n: int) -> np.ndarray:
    """[present, has_cos, has_bias, has_sin, a (n), c (n), s (n), w (n), ph (n)] for f1 then f2."""
    out = []
    for name in ("f1", "f2"):
        f = getattr(disturbance, name) if disturbance is not None else None
        if f is None:
            out.append(np.zeros(4 + 5 * n))
            continue
        arrs = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in (f.a, f.c, f.s, f.w, f.ph)]
        out.append(np.concatenate([[1.0, float(np.any(f.a)), float(np.any(f.c)), float(np.any(f.s))], *arrs]))
    return np.concatenate(out)


def make_buffer(robot: RobotModel, kernel: Kernel, reference: Reference, state: np.ndarray, *, steps: int,
                control_every: int, record_every: int, limits, badqacc0: int, law: int,
                disturbance=None) -> SimBuffer:
    """The sim buffer of one run, with room for every record row (steps / record_every + 1); ``law``: the address
    of the kernel's compiled law entry (:func:`fjr_mujoco.compiled.codegen.law_entry`), which the callback calls."""
    n = robot.n
    dt = float(robot.model.opt.timestep)
    rp = ref_params(reference)
    idx = np.concatenate([robot.sensor_q1, robot.sensor_dq1, robot.sensor_q2, robot.sensor_dq2,
                          robot.actuator_id, robot.link_dof, robot.rotor_dof]).astype(float)
    names = [nm for nm, _ in kernel.signals]
    th_at = -1.0
    if "theta_hat" in names:
        th_at = float(sum(math.prod(s) for nm, s in kernel.signals[:names.index("theta_hat")]))
    stages = RK4_STAGES if robot.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 else 1
    params = kernel.params if kernel.at_period is None else kernel.at_period(kernel.params, control_every * dt)
    sections = [("params", params), ("state", state), ("idx", idx), ("ref", rp), ("peak", np.zeros(n)),
                ("u", np.zeros(n)), ("sig", np.zeros(kernel.nsig)),
                ("lim", np.array([limits.angle, limits.rate, limits.torque, th_at])), ("scratch", np.zeros(9 * n)),
                ("dist", _dist_params(disturbance, n)), ("warn", np.zeros(NWARNING)),
                ("clamp", actuator_clamp(robot).ravel()), ("peak_applied", np.zeros(n)), ("sat", np.zeros(n)),
                ("rated", np.asarray(robot.torque_limit, dtype=float))]
    size = HEADER + sum(len(a) for _, a in sections)
    buf = np.zeros(size)
    at = HEADER
    for (_name, a), h in zip(sections, (H_PARAMS, H_STATE, H_IDX, H_REF, H_PEAK, H_U, H_SIG, H_LIM, H_SCRATCH,
                                         H_DIST, H_WARN, H_CLAMP, H_PEAK_APPLIED, H_SAT, H_RATED), strict=True):
        buf[h] = at
        buf[at:at + len(a)] = a
        at += len(a)
    if kernel.nstate != len(state):
        raise ConfigError(f"kernel {kernel.key}: state has {len(state)} values, expected {kernel.nstate}")
    rows = (steps + record_every - 1) // record_every + 1
    width = 1 + len(BASE_SIGNALS) * n + kernel.nsig
    rec = np.empty((rows, width))  # rows are read only once written (outcome keeps the first H_J of them)
    buf[[H_STATUS, H_K, H_J, H_ROWS, H_REC_EVERY, H_CTRL_EVERY, H_N, H_BADQACC0, H_LAST_T, H_DT_CTRL, H_WIDTH,
         H_NSIG, H_SIZE, H_JERK, H_STEPS, H_STAGES, H_STAGE, H_DT]] = [
        STATUS_RUNNING, 0, 0, rows, record_every, control_every, n, badqacc0, np.nan, control_every * dt, width,
        kernel.nsig, size, 2.0 if kernel.needs_snap else float(kernel.needs_jerk), steps, stages, 0, dt]
    buf[H_REC_ADDR] = float(rec.ctypes.data)
    buf[H_LAW] = float(law)
    buf[H_DELAYED] = float(delayed(robot))
    buf[H_PREV_ROW] = -1.0
    if int(buf[H_REC_ADDR]) != rec.ctypes.data or int(buf[H_SIZE]) != size or int(buf[H_LAW]) != law or not law:
        raise LayoutError("record or law address not representable in the sim buffer")
    return SimBuffer(buf, rec, kernel, n)


def delayed(robot: RobotModel) -> bool:
    """Whether any of the robot's motors has MuJoCo's actuator delay (its applied torque is an earlier command's)."""
    return bool(np.any(np.asarray(robot.model.actuator_delay)[robot.actuator_id] > 0))


def settle_delayed(sb: SimBuffer, actuator_force: np.ndarray, actuator_id: np.ndarray) -> None:
    """After the last step of a run on a delayed motor (``H_DELAYED``) that stopped neither on a divergence nor on a
    bad acceleration: what the callback would have done with that step's applied torque (``actuator_force`` of the
    MjData after the step) at the start of the next one, with the same arithmetic."""
    b = sb.buf
    if b[H_DELAYED] == 0.0 or sb.status != STATUS_RUNNING or sb.steps_done == 0:
        return
    n = sb.n
    x = np.asarray(actuator_force, dtype=float)[actuator_id]
    row, pa0, st0, ra0 = int(b[H_PREV_ROW]), int(b[H_PEAK_APPLIED]), int(b[H_SAT]), int(b[H_RATED])
    if row >= 0:
        sb.rec[row, 1 + 8 * n:1 + 9 * n] = x
    for i in range(n):
        if abs(x[i]) > b[pa0 + i]:
            b[pa0 + i] = abs(x[i])
    if b[H_PREV_PERIOD] != 0.0:
        clamped = np.abs(x) >= b[ra0:ra0 + n]
        b[st0:st0 + n] += clamped
        b[H_SAT_ANY] += float(clamped.any())
    b[H_PREV_ROW], b[H_PREV_PERIOD] = -1.0, 0.0


def reset_state(robot: RobotModel, controller: Controller, reference: Reference, kernel: Kernel,
                d: mujoco.MjData, scratch: mujoco.MjData | None = None) -> np.ndarray:
    """The controller's states after its own (Python) ``reset`` at d's initial state: the sensors are computed on a
    copy of d (into ``scratch`` if given), as ``mj_step1`` would, so the compiled run starts where the Python one
    does."""
    d0 = mujoco.MjData(robot.model) if scratch is None else scratch
    mujoco.mj_copyData(d0, robot.model, d)
    d0.userdata[:] = 0.0  # never run the fast callback on the probe
    mujoco.mj_forward(robot.model, d0)
    s = d0.sensordata
    meas = Measurement(s[robot.sensor_q1], s[robot.sensor_dq1], s[robot.sensor_q2], s[robot.sensor_dq2])
    t = float(d.time)
    order = int(getattr(controller, "reference_order", 2))  # what the Python loop hands the controller
    controller.reset(t, meas, reference(t) if order <= 2 else reference.sample(t, order))
    return np.asarray(kernel.pack_state(controller), dtype=float)


def split_record(sb: SimBuffer, keep: int) -> tuple[np.ndarray, dict, dict]:
    """(time, base signals, controller signals) of the first ``keep`` rows, shaped as the Python loop's."""
    n, rec = sb.n, sb.rec
    time = rec[:, 0]
    base = {key: rec[:, 1 + r * n:1 + (r + 1) * n] for r, key in enumerate(BASE_SIGNALS)}
    ctrl, at = {}, 1 + len(BASE_SIGNALS) * n
    for name, shape in sb.kernel.signals:
        size = math.prod(shape)
        ctrl[name] = rec[:, at:at + size].reshape((rec.shape[0], *shape))
        at += size
    return time, base, ctrl


def outcome(robot: RobotModel, sb: SimBuffer, warnings: dict[str, int], limits, *, interrupted: bool,
            qacc: bool):
    """The LoopOutcome of a compiled run, with the divergence record rebuilt from the row the callback stopped at;
    ``qacc``: MuJoCo flagged a bad acceleration in the step after the last one the callback saw."""
    time, base, ctrl = split_record(sb, sb.rows)
    keep, divergence = sb.rows, None
    if sb.status == STATUS_DIVERGED:
        j = sb.rows - 1
        meas = Measurement(base["q1"][j], base["dq1"][j], base["q2"][j], base["dq2"][j])
        signals = {k: (float(v[j]) if v.ndim == 1 else v[j]) for k, v in ctrl.items()}
        divergence = check_row(float(time[j]), meas, base["u"][j], signals, limits, robot)
        if divergence is None:
            raise SimulationError("compiled loop stopped on a row that the divergence test accepts")
        keep = j + 1 if divergence.pop("finite_row") else j
    elif qacc:
        divergence = qacc_divergence(sb.last_t + float(robot.model.opt.timestep))
        if keep and time[keep - 1] == sb.last_t and "u_applied" in base:  # the failed step applied nothing that
            base["u_applied"][keep - 1] = np.nan  # MuJoCo kept (it reset the data): as the Python loop records it
    # a run that stopped early is copied out (the result must not keep the whole preallocated record alive); one
    # that used its record (all rows but the spare stop row) keeps views of it
    cut = (lambda v: v[:keep].copy()) if keep < sb.rec.shape[0] - 1 else (lambda v: v[:keep])
    time = cut(time)
    base = {k: cut(v) for k, v in base.items()}
    ctrl = {k: cut(v) for k, v in ctrl.items()}
    return LoopOutcome(time, base, ctrl, keep, divergence, interrupted, sb.peak_u, warnings, sb.peak_applied,
                       sb.saturated, sb.periods, sb.saturated_any)

