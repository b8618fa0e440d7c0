"""Batched closed loops: many (perturbed) plants stepped together by ``mujoco.batch.Batch`` on its thread pool.

Every member runs the compiled law of :mod:`fjr_mujoco.compiled` (the same callback, its own sim buffer through its
own userdata row), on its own model (``Batch.set_models``; the models must share their sizes, as perturbed copies
of one robot do) and from its own initial state. MuJoCo's batch is bit-identical to one MjData per simulation, so
each member's Result is bit-identical to ``simulate(..., backend="compiled")`` of that member alone (tested).

A member that stops is taken out of the following chunks. At a divergence the callback itself keeps MuJoCo's
warning counters of the stopping step (where a lone run stops), so nothing is replayed; after MuJoCo's bad
acceleration (which resets that member's data) the member is replayed alone from its start to the stopping step,
for a lone run's counters. Ctrl-C between chunks ends every member as interrupted with what it has recorded.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence

import mujoco
import mujoco.batch
import numpy as np

from fjr_mujoco.compiled.buffer import (
    STAGE_LOST,
    STATUS_DIVERGED,
    STATUS_RUNNING,
    STATUS_STAGE_LOST,
    make_buffer,
    outcome,
    reset_state,
    settle_delayed,
)
from fjr_mujoco.compiled.codegen import compiled_callback, law_entry
from fjr_mujoco.compiled.kernel import Kernel, compiled_kernel
from fjr_mujoco.compiled.layout import counts_by_name, data_layout, verify_layout, warning_numbers, with_userdata
from fjr_mujoco.compiled.loop import installed, replay_to_stop
from fjr_mujoco.controllers.base import Controller
from fjr_mujoco.errors import ConfigError, SimulationError
from fjr_mujoco.reference import Reference
from fjr_mujoco.result import Result
from fjr_mujoco.robot import RobotModel
from fjr_mujoco.stepping import (
    Disturbance,
    DivergenceLimits,
    InitialState,
    build_result,
    initial_data,
    initial_state,
    loop_settings,
    warning_counts,
)


def simulate_batch(
    robots: Sequence[RobotModel],
    controllers: Sequence[Controller],
    reference: Reference,
    *,
    duration: float,
    initial: InitialState | str | Sequence[InitialState | str] = "reference",
    control_every: int = 1,
    record_every: int | None = None,
    record_rate: float | None = None,
    limits: DivergenceLimits | None = None,
    disturbances: Sequence[Disturbance | None] | None = None,
    nthread: int = 0,
    metas: Sequence[dict] | None = None,
    chunk: int = 500,
    progress: Callable[[float], None] | None = None,
    kernels: Sequence[Kernel] | None = None,
) -> list[Result]:
    """One :class:`Result` per member (robots[i], controllers[i]), as ``simulate(robots[i], controllers[i],
    reference, ..., backend="compiled")`` would return it.

    ``robots``: same structure (perturbed copies of one model), each with its own time step only if all are equal
    (one batch steps one dt). ``initial``: a mode or state for all, or one per member. ``disturbances``: None or
    one per member (:class:`~fjr_mujoco.simulate.TorqueTerms` only, as the compiled backend). ``nthread``: the batch's
    threads (0: all CPUs). ``metas``: extra meta per member (e.g. the sweep's sample index). ``chunk``: steps
    between looks from Python; a member that stops is replayed alone over at most that many steps and the others go
    on without it (short chunks waste less on diverged members; each look copies each running member's MjData).
    Controllers that have no compiled form and Python-function disturbances are refused (ConfigError), as by
    ``backend="compiled"``. ``kernels``: the members' Kernels where the caller already built them
    (``compiled_kernel(robots[i], controllers[i], reference, disturbances[i])`` each), so they are not built twice.
    """
    N = len(robots)
    if N == 0 or len(controllers) != N:
        raise ConfigError(f"simulate_batch: {N} robots and {len(controllers)} controllers (need one each, >= 1)")
    inits = list(initial) if isinstance(initial, (list, tuple)) else [initial] * N
    metas = list(metas) if metas is not None else [{}] * N
    dists = list(disturbances) if disturbances is not None else [None] * N
    if len(inits) != N or len(metas) != N or len(dists) != N or (kernels is not None and len(kernels) != N):
        raise ConfigError(f"simulate_batch: initial, metas, disturbances and kernels need one entry per member "
                          f"({N})")
    dt = float(robots[0].model.opt.timestep)
    built: list[Kernel] = []
    for i, (rb, c) in enumerate(zip(robots, controllers, strict=True)):
        if float(rb.model.opt.timestep) != dt:
            raise ConfigError(f"simulate_batch: member {i} has dt = {rb.model.opt.timestep} s, member 0 {dt} s")
        if c.n != rb.n or reference.n != rb.n:
            raise ConfigError(f"simulate_batch: member {i}: model has {rb.n} joints, controller {c.n}, reference "
                              f"{reference.n}")
        try:
            built.append(compiled_kernel(rb, c, reference, dists[i]) if kernels is None else kernels[i])
        except ConfigError as exc:
            raise ConfigError(f"simulate_batch: member {i}: {exc}") from None
    control_every, record_every = loop_settings(dt, duration, control_every, record_every, record_rate)
    limits = limits or DivergenceLimits()
    steps = int(round(duration / dt))
    wall0 = _time.perf_counter()

    layout = data_layout()
    models = [with_userdata(rb.model) for rb in robots]
    scratch = mujoco.MjData(models[0])  # reused: each MjData holds MuJoCo's arena (sizes are the members')
    x0s = [initial_state(rb, reference, mode, c, data=scratch) if isinstance(mode, str) else mode
           for rb, c, mode in zip(robots, controllers, inits, strict=True)]
    callback = compiled_callback(None, layout)  # one callback; each member's buffer names its own law's entry

    batch = mujoco.batch.Batch(models[0], nsim=N, nthread=nthread, persistent=True)
    batch.set_models(models)
    fields = _state_fields(batch, models[0])
    d = mujoco.MjData(models[0])
    verify_layout(layout, d)  # one struct type: the members' MjData (in the batch) share the offsets
    buffers = []
    for i, (rb, c, k, m, x0) in enumerate(zip(robots, controllers, built, models, x0s, strict=True)):
        initial_data(rb, x0, m, data=d)
        state = reset_state(rb.with_model(m), c, reference, k, d, scratch)
        sb = make_buffer(rb, k, reference, state, steps=steps, control_every=control_every,
                         record_every=record_every, limits=limits, badqacc0=0, disturbance=dists[i],
                         law=law_entry(k).address)
        sb.attach(d)
        for name, arr in fields.items():
            arr[i] = np.reshape(getattr(d, name), arr[i].shape)
        buffers.append(sb)
    start = [sb.buf.copy() for sb in buffers]  # for a bad-acceleration replay from the start
    # members whose kernel draws between chunks (the non-ideal wrapper's noise, into its buffer's noise block, as the
    # lone loop does before each chunk): a replay from the start would meet only the last chunk's noise, so their
    # data and buffer at each chunk's start are kept (as the lone loop keeps them) and a replay covers that chunk
    drawn = {i: (mujoco.MjData(models[i]), np.empty_like(buffers[i].buf), [0]) for i, k in enumerate(built)
             if k.before_chunk is not None}  # (data, buffer, first step) at the chunk's start, written in place

    running = list(range(N))
    ended: dict[int, tuple[dict, bool]] = {}  # member -> (warning counts, bad acceleration)
    interrupted = False
    done = 0
    with installed(callback):
        try:
            while done < steps and running:
                nstep = min(chunk, steps - done)
                for i in running:
                    if i in drawn:  # the lone loop's order: draw, then keep the chunk's start for a replay
                        saved, buf0, k0 = drawn[i]
                        built[i].before_chunk(buffers[i].buf, buffers[i].steps_done, nstep)
                        batch.get_data(i, saved)
                        np.copyto(buf0, buffers[i].buf)
                        k0[0] = buffers[i].steps_done
                batch.step(ids=np.asarray(running), nstep=nstep)
                done += nstep
                still = []
                for i in running:
                    sb = buffers[i]
                    if sb.status == STATUS_RUNNING and sb.steps_done == done:
                        still.append(i)
                    elif sb.status == STATUS_STAGE_LOST:
                        raise SimulationError(f"simulate_batch: member {i}: " + STAGE_LOST.format(t=sb.last_t))
                    elif sb.status == STATUS_DIVERGED:  # the callback kept the stopping step's counters
                        ended[i] = (sb.stop_warnings, False)
                    elif i in drawn:  # bad acceleration of a member that draws: replay its last chunk alone
                        saved, buf0, k0 = drawn[i]
                        replay = mujoco.MjData(models[i])
                        replay_to_stop(models[i], replay, saved, sb, buf0, k0[0], 0)
                        ended[i] = (warning_counts(replay), True)
                    else:
                        # MuJoCo's bad acceleration (it reset the data; the callback saw no more steps): replay the
                        # member alone from its start to the stopping step, for a lone run's warning counters
                        saved, replay = mujoco.MjData(models[i]), mujoco.MjData(models[i])
                        initial_data(robots[i], x0s[i], models[i], data=saved)
                        sb.attach(saved)
                        replay_to_stop(models[i], replay, saved, sb, start[i], 0, 0)
                        ended[i] = (warning_counts(replay), True)
                running = still
                if progress is not None:
                    progress(done * dt)
        except KeyboardInterrupt:
            interrupted = True
    results = []
    for i in range(N):
        stopped = i in ended
        if stopped:
            w, qacc = ended[i]
        else:  # ran to the end, or was running at Ctrl-C: its counters are the batch's
            batch.get_data(i, scratch)
            w, qacc = counts_by_name(warning_numbers(layout, scratch)), False
            settle_delayed(buffers[i], scratch.actuator_force, robots[i].actuator_id)
        out = outcome(robots[i], buffers[i], w, limits, interrupted=interrupted and not stopped, qacc=qacc)
        results.append(build_result(robots[i], controllers[i], reference, out, x0=x0s[i], initial=inits[i],
                                     duration=duration, control_every=control_every, record_every=record_every,
                                     disturbance=dists[i], backend="compiled", notes=[f"batch of {N}"], wall0=wall0,
                                     meta=metas[i]))
    return results


#: MjData fields that make up mjSTATE_INTEGRATION (checked against mj_stateSize at run time).
_INTEGRATION_FIELDS = ("time", "qpos", "qvel", "act", "history", "plastic", "qacc_warmstart", "plugin_state", "ctrl",
                       "qfrc_applied", "xfrc_applied", "eq_active", "mocap_pos", "mocap_quat", "userdata")


def _state_fields(batch, model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """The batch's live state rows by field, every field of the integration state that has values; refuses when
    they do not add up to MuJoCo's integration state (a field this list does not know would break the replay)."""
    d = mujoco.MjData(model)
    fields = {name: batch.bind(name) for name in _INTEGRATION_FIELDS
              if name in mujoco.batch.DATA_FIELDS and hasattr(d, name) and np.size(getattr(d, name)) > 0}
    total = sum(np.size(getattr(d, name)) for name in fields)
    want = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION)
    if total != want:
        raise ConfigError(f"simulate_batch: the state fields {sorted(fields)} hold {total} values, MuJoCo's "
                          f"integration state {want}")
    return fields
