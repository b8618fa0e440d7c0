"""The compiled step loop: Python steps ``mj_step(m, d, nstep=chunk)`` with the callback installed and looks at
the outcome between chunks (divergence, MuJoCo's bad-acceleration counter, Ctrl-C)."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from fjr_mujoco.compiled.buffer import (
    STAGE_LOST,
    STATUS_DIVERGED,
    STATUS_STAGE_LOST,
    SimBuffer,
    make_buffer,
    outcome,
    reset_state,
    settle_delayed,
)
from fjr_mujoco.compiled.codegen import compiled_callback, law_entry
from fjr_mujoco.compiled.kernel import CHUNK, Kernel, chunk_steps, kernel_for
from fjr_mujoco.compiled.layout import (
    badqacc,
    counts_by_name,
    data_layout,
    verify_layout,
    warning_numbers,
    with_userdata,
)
from fjr_mujoco.controllers.base import Controller
from fjr_mujoco.errors import SimulationError
from fjr_mujoco.reference import Reference
from fjr_mujoco.robot import USERDATA_WORDS, RobotModel
from fjr_mujoco.stepping import initial_data


class installed:
    """Context manager: ``callback`` is MuJoCo's control callback inside, the previous one is restored after."""

    def __init__(self, callback):
        self.callback = callback

    def __enter__(self):
        self.previous = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self.callback.ctypes)
        return self

    def __exit__(self, *exc):
        mujoco.set_mjcb_control(self.previous)
        return False



def run_loop(robot: RobotModel, controller: Controller, reference: Reference, x0, *, steps: int,
             control_every: int, record_every: int, limits, progress: Callable[[float], None] | None = None,
             chunk: int = CHUNK, disturbance=None, kernel: Kernel | None = None):
    """The compiled step loop of ``simulate(backend="compiled")``; returns a LoopOutcome. ``kernel``: the
    controller's (:func:`compiled_kernel`), built here if not given."""
    kernel = kernel if kernel is not None else kernel_for(controller)
    m = with_userdata(robot.model)
    layout = data_layout()
    d = initial_data(robot, x0, m)
    verify_layout(layout, d)
    callback = compiled_callback(kernel, layout)
    state = reset_state(robot.with_model(m), controller, reference, kernel, d)
    badqacc0 = int(badqacc(d).number)
    sb = make_buffer(robot, kernel, reference, state, steps=steps, control_every=control_every,
                     record_every=record_every, limits=limits, badqacc0=badqacc0, disturbance=disturbance,
                     law=law_entry(kernel).address)
    sb.attach(d)
    interrupted = False
    saved = mujoco.MjData(m)
    with installed(callback):
        try:
            done = 0
            while done < steps:
                nstep = chunk_steps(done, steps, chunk)
                if kernel.before_chunk is not None:  # before the copy: a replay of this chunk sees the same values
                    kernel.before_chunk(sb.buf, sb.steps_done, nstep)
                mujoco.mj_copyData(saved, m, d)
                buf0, k0 = sb.buf.copy(), sb.steps_done
                mujoco.mj_step(m, d, nstep=nstep)
                done += nstep
                if sb.status == STATUS_STAGE_LOST:
                    raise SimulationError("compiled loop: " + STAGE_LOST.format(t=sb.last_t))
                if sb.status == STATUS_DIVERGED:  # the callback kept the warning counters of the stopping step
                    break
                if badqacc(d).number > badqacc0:
                    replay_to_stop(m, d, saved, sb, buf0, k0, badqacc0)
                    break
                if progress is not None:
                    progress(float(d.time))
        except KeyboardInterrupt:
            interrupted = True
    d.userdata[:USERDATA_WORDS] = 0.0  # detach: the buffer may go away
    qacc = badqacc(d).number > badqacc0
    if not qacc:  # a delayed motor's last applied torque (MuJoCo reset the data after a bad acceleration)
        settle_delayed(sb, d.actuator_force, robot.actuator_id)
    if sb.status == STATUS_DIVERGED:
        return outcome(robot, sb, sb.stop_warnings, limits, interrupted=interrupted, qacc=False)
    return outcome(robot, sb, counts_by_name(warning_numbers(layout, d)), limits, interrupted=interrupted,
                   qacc=qacc)


def replay_to_stop(m, d, saved, sb: SimBuffer, buf0: np.ndarray, k0: int, badqacc0: int) -> None:
    """Re-run the chunk in which the run stopped up to the step where the Python loop stops, so that MuJoCo's
    warning counters (the only state of d the Result reads) are those of the Python loop: the chunk went on
    stepping the plant after the stop. The replay is bit-identical (same data, same buffer). Needed only for a
    bad acceleration in step k (steps k0..k; MuJoCo reset the data, the callback saw no more steps): at a
    divergence the callback copies the counters itself. Diverged at step k: steps k0..k-1, then k's mj_step1
    (the Python loop breaks before mj_step2)."""
    diverged = sb.status == STATUS_DIVERGED
    k = sb.steps_done - 1
    mujoco.mj_copyData(d, m, saved)
    sb.buf[:] = buf0
    if diverged:
        if k > k0:
            mujoco.mj_step(m, d, nstep=k - k0)
        mujoco.mj_step1(m, d)
        ok = sb.status == STATUS_DIVERGED and sb.steps_done - 1 == k
    else:
        mujoco.mj_step(m, d, nstep=k - k0 + 1)
        ok = badqacc(d).number > badqacc0 and sb.steps_done - 1 == k
    if not ok:
        raise SimulationError(f"compiled loop: replaying steps {k0}..{k} did not reproduce the stop")

