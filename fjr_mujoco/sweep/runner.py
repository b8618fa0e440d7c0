"""Running a study (Monte Carlo or gain study): reproducible samples, resumable, over an executor.

Each sample is one closed-loop run built by :mod:`fjr_mujoco.run` from the sweep's :class:`~fjr_mujoco.run.RunSpec`:
the controller is designed ONCE on the nominal model (the plan, cached per worker process) and runs on the
sample's perturbed plant. A task's perturbed plants are written into model copies each worker keeps (one per
sample of a task, made once: :class:`ModelPool`) instead of a fresh copy of the whole model per sample.
Reproducibility: sample ``index`` of a sweep with seed ``seed`` draws its parameters, in sorted name order, from
``np.random.default_rng([seed, index])`` and its sensor noise from ``np.random.default_rng([seed, index, 1])``;
nothing else is random.

Output folder (``run_sweep``):

- ``sweep.json``: the resolved spec and settings; a resumed sweep must match it (``samples`` may grow);
- ``records/FIRST-LAST.jsonl``: the records of one task (``batch`` samples, contiguous indices), one JSON line per
  sample, written atomically when the task returns (:mod:`fjr_mujoco.sweep.store`); a restarted sweep skips the
  indices already there, so an interrupted sweep (Ctrl-C, a killed worker or process) loses at most the tasks in
  flight and runs nothing twice; a damaged file is set aside (``.damaged``) with a note and its samples run again;
  an older sweep's ``samples/NNNNNN.json`` (one file per sample) is regrouped into ``records/`` on resume;
- ``table.csv``: one row per sample in index order (index, status, sampled parameters, metrics, diverged),
  regenerated from ``records/`` at the end (streamed: memory does not grow with the sample count); it holds no
  wall time and is byte-identical between an interrupted-and-resumed and an uninterrupted run, and between
  executors;
- ``wall_times.csv``: index, wall time per sample [s] (not deterministic, kept out of ``table.csv``);
- ``summary.json``: success rate, percentiles of max|z1| and peak |u|, worst samples (deterministic);
- ``figures/``: error distribution, the worst cases' trajectories (re-simulated), error against each parameter.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections.abc import Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from fjr_mujoco.atomic import check_dir_target
from fjr_mujoco.errors import ConfigError, OutputError
from fjr_mujoco.result import Result, metrics, write_json
from fjr_mujoco.sweep import store
from fjr_mujoco.sweep.spec import Spec, resolve, sample

BOUND_SOURCES = ("design", "paper")
GAIN_SOURCES = ("printed", "suggested")
#: Files run_sweep writes in its output folder (checked before any work)
OUTPUT_FILES = ("sweep.json", "table.csv", "wall_times.csv", "summary.json")
SCHEDULER_TIMEOUT_S = 10  # [s] a Dask scheduler that does not answer in this time is reported as unreachable


#: The run options a sweep's identity held before the sweep carried a whole RunSpec, in their order there
#: (sweep.json): written as they were, so that older sweep folders still resume. Any other option of the run is
#: added to the identity only when it differs from its default.
_IDENTITY_OPTIONS = ("controller", "duration", "initial", "transient", "theta_bounds", "bounds", "gains")
_LATER_OPTIONS = ("design_box", "dsc_law", "x3_law", "control_rate", "torque_limit", "gain", "link_bandwidth",
                  "bias_rate")
_OMITTED_WHEN_NONE = ("design_box", "dsc_law", "x3_law", "link_bandwidth", "bias_rate")  # sweeps written before
# these options resume unchanged


@dataclass(frozen=True)
class SweepConfig:
    """Everything a sample needs (picklable; workers rebuild the robot from the run's ``model``).

    run: the nominal run every sample perturbs (:class:`fjr_mujoco.run.RunSpec`: model, controller, duration,
    bounds, gains and gain overrides, the loop and drive ...; its defaults are the run builder's, as ``fjr run``).
    spec: the perturbation spec; seed: the sweep's seed; extra: provenance written with the sweep.
    """

    run: object  # fjr_mujoco.run.RunSpec
    spec: Spec
    seed: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        check_seed(self.seed)

    @property
    def model(self) -> str:
        return self.run.model

    @property
    def controller(self) -> str:
        return self.run.controller

    def with_run(self, **options) -> SweepConfig:
        """This sweep with run options replaced (:meth:`fjr_mujoco.run.RunSpec.with_options`)."""
        return replace(self, run=self.run.with_options(**options))

    def identity(self) -> dict:
        """What a resumed sweep must share with the original (JSON-able): the run's options, flat, as sweep.json
        has always written them."""
        from fjr_mujoco.run import RunSpec
        run = self.run
        flat = run.flat()
        given = {**flat, "bounds": run.bounds or "design", "bias_rate": run.dsc.bias_rate}
        d = {"model": run.model, "spec": None, "seed": self.seed, **{k: given[k] for k in _IDENTITY_OPTIONS},
             "extra": self.extra, **{k: given[k] for k in _LATER_OPTIONS}}
        for k in _OMITTED_WHEN_NONE:
            if d[k] is None:
                del d[k]
        if not d["gain"]:
            del d["gain"]
        default = RunSpec(model=run.model, controller=run.controller).flat()
        for k, v in flat.items():  # the options older sweeps could not set: only when set
            if k not in d and k != "bias_rate" and v != default[k]:
                d[k] = v
        d["spec"] = {"description": self.spec.description,
                     "parameters": {k: {"dist": v.kind, **v.args} for k, v in self.spec.parameters.items()}}
        return json.loads(json.dumps(d))


def check_seed(seed) -> int:
    """``seed`` as an int, or ConfigError: numpy's ``default_rng([seed, index])`` takes whole numbers >= 0 only."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"--seed must be a whole number >= 0 (samples draw from numpy's default_rng([seed, index])), "
                          f"got {seed!r}")
    return int(seed)


def check_fixed(cfg: SweepConfig, plan) -> None:
    """Refuse, before the first sample, a spec whose fixed (non-varying) values make every sample invalid: each
    fixed gain, non-ideality, model and disturbance value is applied to the nominal plan as a sample would apply it
    (the varying ones at their nominal). Raises ConfigError naming the spec file and the parameter(s)."""
    from fjr_mujoco.controllers.nonideal import NonIdeal
    from fjr_mujoco.errors import GainError
    from fjr_mujoco.perturb import apply_changes, is_model_parameter, make_disturbance
    from fjr_mujoco.run import apply_overrides

    rng = np.random.default_rng(0)  # a non-varying distribution does not use it
    fixed = {k: d.sample(rng) for k, d in cfg.spec.parameters.items() if not d.varies}
    if not fixed:
        return
    def group(keep) -> dict[str, float]:
        return {k: v for k, v in fixed.items() if keep(k)}

    def short(values: dict[str, float]) -> dict[str, float]:
        return {k.partition(".")[2]: v for k, v in values.items()}

    gains = group(lambda k: k.startswith("gain."))
    nonideal = group(lambda k: k.startswith("nonideal."))
    model = group(lambda k: k.split(".")[0] not in ("gain", "nonideal") and is_model_parameter(k))
    if "payload.mass" not in model:  # a payload position alone is checked with the (varying) mass, per sample
        model = {k: v for k, v in model.items() if not k.startswith("payload.")}
    disturbance = group(lambda k: k.split(".")[0] not in ("gain", "nonideal") and not is_model_parameter(k))
    checks = [(gains, lambda: apply_overrides(plan.gains, short(gains), cfg.controller)),
              (nonideal, lambda: NonIdeal(**short(nonideal))),
              (model, lambda: apply_changes(plan.robot, model)),
              (disturbance, lambda: make_disturbance(plan.robot, disturbance))]
    for values, check in checks:
        if not values:
            continue
        try:
            check()
        except (ConfigError, GainError, TypeError) as exc:
            names = ", ".join(f"{k} = {v:g}" for k, v in values.items())
            raise ConfigError(f"{cfg.spec.source}: fixed value(s) {names} make every sample invalid: "
                              f"{' '.join(str(exc).split())}") from None


def nominal_plan(cfg: SweepConfig):
    """The sweep's nominal :class:`~fjr_mujoco.run.RunPlan`: bounds and gains designed once on the nominal model
    (cached per process by :func:`fjr_mujoco.run.plan_run`); the controller never learns the perturbed plant."""
    from fjr_mujoco.run import plan_run
    return plan_run(_with_delay_buffer(cfg))


def _with_delay_buffer(cfg: SweepConfig):
    """The sweep's run, its motors' history buffer sized for the largest ``<joint>.actuator_delay`` the spec can
    draw (:class:`fjr_mujoco.run.DriveSpec` ``delay_buffer``; the plan is otherwise the run's: a zero delay is
    applied at once). ConfigError for an unbounded delay distribution."""
    run = cfg.run
    need = 0.0
    for name, dist in cfg.spec.parameters.items():
        if not name.endswith(".actuator_delay"):
            continue
        a = dist.args
        nominal = float(a.get("nominal", run.drive.actuator_delay))
        if dist.kind == "fixed":
            top = float(a["value"])
        elif dist.kind == "uniform" and "of" not in a:
            top = float(a["high"])
        elif dist.kind == "choice":
            top = max(float(v) for v in a["values"])
        elif dist.kind == "uniform_rel":
            top = nominal * (1 + abs(float(a["range"])))
        else:
            raise ConfigError(f"{cfg.spec.source}: '{name}' draws from {dist.kind!r}, which has no largest value; an "
                              "actuator delay needs fixed, uniform (without 'of'), uniform_rel or choice (its history "
                              "buffer is sized for the largest)")
        need = max(need, top)
    if need <= max(run.drive.delay_buffer, run.drive.actuator_delay):
        return run
    return run.with_options(delay_buffer=need)


class ModelPool:
    """Copies of a robot's model on a time step, made once per worker and reused by its tasks: slot ``k`` holds
    the perturbed plant of a task's k-th sample (:func:`fjr_mujoco.perturb.apply_changes` ``into=``), so a task's
    plants are distinct models (a ``mujoco.batch`` runs each on its own) and no sample copies the whole model."""

    def __init__(self, robot, dt: float):
        self.robot, self.dt = robot, float(dt)
        self._models: list = []

    def model(self, k: int):
        """The k-th reusable model (made on first use: a copy of the nominal on the pool's time step)."""
        while len(self._models) <= k:
            self._models.append(self.robot.with_timestep(self.dt).model)
        return self._models[k]


_POOLS = threading.local()  # per thread (threads of one process run tasks side by side): (model, dt) -> pool


def model_pool(cfg: SweepConfig) -> ModelPool:
    """This thread's :class:`ModelPool` for ``cfg``'s nominal plan."""
    plan = nominal_plan(cfg)
    pools = _POOLS.__dict__.setdefault("pools", {})
    key = (id(plan.robot.model), float(plan.dt))
    pool = pools.get(key)
    if pool is None or pool.robot.model is not plan.robot.model:
        if len(pools) > 8:  # a process that runs many different sweeps (tests): keep the newest few
            pools.clear()
        pool = pools[key] = ModelPool(plan.robot, plan.dt)
    return pool


def build_sample(cfg: SweepConfig, values: Mapping[str, float], index: int, *, slot: int | None = None):
    """The :class:`~fjr_mujoco.run.Run` of one sample; raises ConfigError/GainError if its values are invalid.

    ``slot``: write the perturbed plant into this process's reusable model ``slot`` (:class:`ModelPool`; the run
    is valid until that slot is used again) instead of a fresh copy: the same run either way."""
    from fjr_mujoco.controllers.nonideal import NonIdeal
    from fjr_mujoco.perturb import apply_changes, is_model_parameter, make_disturbance
    from fjr_mujoco.run import apply_overrides, build_run

    plan = nominal_plan(cfg)
    base = plan.robot
    plant_vals = {k: v for k, v in values.items() if k.split(".")[0] not in ("gain", "nonideal")}
    model_vals = {k: v for k, v in plant_vals.items() if is_model_parameter(k)}
    dist_vals = {k: v for k, v in plant_vals.items() if not is_model_parameter(k)}
    gains = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("gain.")}
    ni_vals = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("nonideal.")}
    if gains:
        plan = replace(plan, gains=apply_overrides(plan.gains, gains, cfg.controller))
    if not model_vals:
        plant = None
    elif slot is None:
        plant = apply_changes(base, model_vals)
    else:
        plant = apply_changes(base, model_vals, into=model_pool(cfg).model(slot))
    return build_run(plan, plant=plant, disturbance=make_disturbance(base, dist_vals), nonideal=NonIdeal(**ni_vals),
                     rng=np.random.default_rng([int(cfg.seed), int(index), 1]))


def simulate_sample(cfg: SweepConfig, index: int) -> Result:
    """Re-simulate sample ``index`` (the same trajectory as in the sweep)."""
    values = sample(cfg.spec, cfg.seed, index)
    return build_sample(cfg, values, index).simulate(meta={"sample": index, "values": values})


def _record(cfg: SweepConfig, index: int, values: dict, r: Result | None, error: str | None, wall: float) -> dict:
    """The record of one sample (one line of a ``records/`` file): its values, status, metrics and wall time."""
    rec: dict = {"index": int(index), "values": values}
    if r is None:
        rec.update(status="invalid", error=error, metrics=None, diverged=None)
    else:
        met = metrics(r, t_transient=nominal_plan(cfg).transient)
        e = np.abs(r["q1"] - r["qd"])
        met["max_abs_error_total"] = float(np.max(e)) if e.size else float("nan")
        met["joint_names"] = list(r.joint_names)
        rec.update(status="diverged" if r.diverged else "ok", error=None, metrics=met, diverged=r.diverged)
    rec["wall_time_s"] = wall
    return rec


def run_sample(cfg: SweepConfig, index: int) -> dict:
    """Simulate one sample, the plain way (a fresh model copy; :func:`run_samples` is the sweep's path and
    gives the same record); the record stored for it in ``records/``."""
    from fjr_mujoco.errors import GainError
    t0 = time.perf_counter()
    values = sample(cfg.spec, cfg.seed, index)
    try:
        r = simulate_sample(cfg, index)
    except (ConfigError, GainError) as exc:
        return _record(cfg, index, values, None, str(exc), time.perf_counter() - t0)
    return _record(cfg, index, values, r, None, time.perf_counter() - t0)


_MALLOC_FIXED = False


def fix_mmap_threshold() -> None:
    """Hold glibc's mmap threshold at its default 128 KiB in this process (once; a no-op elsewhere). glibc raises the
    threshold to the size of each large block freed, so the next sample's record and MjData arrays come from the heap
    and fragment it: a sweep worker's resident memory grew by ~100 MiB over 35,000 samples. A fixed threshold (set
    by ``mallopt``) stops that adjustment: large arrays are mapped and unmapped whole, as the first ones were."""
    global _MALLOC_FIXED
    if _MALLOC_FIXED or not sys.platform.startswith("linux"):
        return
    _MALLOC_FIXED = True
    try:
        import ctypes
        libc = ctypes.CDLL(None)
        libc.mallopt(-3, 128 * 1024)  # -3 = M_MMAP_THRESHOLD
    except (OSError, AttributeError):  # not glibc: its allocator is left as it is
        pass


def run_samples(cfg: SweepConfig, indices: list[int]) -> list[dict]:
    """Simulate several samples together (one executor task): each is built once, into this worker's reusable
    models (:class:`ModelPool`); those whose run compiles (:func:`fjr_mujoco.compiled.compiled_kernel`, the
    non-ideal wrapper too: each sample's noise comes from its own seeded stream) and share a control period are
    stepped as one ``mujoco.batch`` (:func:`fjr_mujoco.compiled.batch.simulate_batch`, one thread: parallelism comes
    from the executor's workers), the others one at a time. Each record equals :func:`run_sample`'s (the batch is
    bit-identical to lone compiled runs, the reused models to fresh copies), except its wall time, which for a
    batch is the batch's divided by its members."""
    from fjr_mujoco import compiled
    from fjr_mujoco.compiled import batch
    from fjr_mujoco.errors import GainError

    fix_mmap_threshold()
    recs: dict[int, dict] = {}
    runs: dict[int, tuple[dict, object, float]] = {}  # index -> (values, run, build time [s])
    kernels: dict[int, object] = {}  # index -> its compiled Kernel, for the batch (built once)
    groups: dict[int | None, list[int]] = {}
    for slot, i in enumerate(indices):
        t0 = time.perf_counter()
        values = sample(cfg.spec, cfg.seed, i)
        try:
            run = build_sample(cfg, values, i, slot=slot)
        except (ConfigError, GainError) as exc:
            recs[i] = _record(cfg, i, values, None, str(exc), time.perf_counter() - t0)
            continue
        fits = run.plan.spec.loop.backend != "python"
        if fits:  # compiles, and may share a batch
            try:
                kernels[i] = compiled.compiled_kernel(run.robot, run.controller, run.reference, run.disturbance)
            except ConfigError:
                fits = False
        runs[i] = (values, run, time.perf_counter() - t0)
        groups.setdefault(run.control_every if fits else None, []).append(i)

    def alone(i: int) -> None:  # the run already built, simulated as simulate_sample would
        values, run, t_build = runs[i]
        t0 = time.perf_counter()
        try:
            r = run.simulate(meta={"sample": i, "values": values})
        except (ConfigError, GainError) as exc:
            recs[i] = _record(cfg, i, values, None, str(exc), t_build + time.perf_counter() - t0)
            return
        recs[i] = _record(cfg, i, values, r, None, t_build + time.perf_counter() - t0)

    for key, idx in groups.items():
        if key is None or len(idx) == 1:
            for i in idx:
                alone(i)
            continue
        t0 = time.perf_counter()
        members = [runs[i][1] for i in idx]
        plan = members[0].plan
        try:
            results = batch.simulate_batch([m.robot for m in members], [m.controller for m in members],
                                           plan.reference, duration=plan.spec.duration, initial=plan.initial,
                                           control_every=key, record_every=plan.record_every,
                                           disturbances=[m.disturbance for m in members], nthread=1,
                                           kernels=[kernels[i] for i in idx])
        except (ConfigError, GainError):  # e.g. an initial state that cannot be found for one member: one by one
            for i in idx:
                alone(i)
            continue
        wall = (time.perf_counter() - t0 + sum(runs[i][2] for i in idx)) / len(idx)
        for i, r in zip(idx, results, strict=True):
            recs[i] = _record(cfg, i, runs[i][0], r, None, wall)
    return [recs[i] for i in indices]


def _make_executor(workers: int | None, scheduler: str | None):
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler needs Dask distributed: pip install 'fjr_mujoco[cluster]'") from None
        try:
            client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: no Dask scheduler answered at that address within "
                              f"{SCHEDULER_TIMEOUT_S} s ({' '.join(str(exc).split())[:160]})") from None
        return client.get_executor(), client
    return ProcessPoolExecutor(max_workers=workers or os.cpu_count(), initializer=die_with_parent,
                               initargs=(os.getpid(),)), None


#: [s] how often a pool worker checks that the process that made its pool is still there
PARENT_POLL_S = 0.2


def die_with_parent(parent: int) -> None:
    """Pool initializer: end this worker process when its parent ``parent`` (the pid that made the pool) is gone.

    A SIGKILL of the parent gives it no time to shut its pool down, and its workers would wait on their task pipe
    forever (orphans, parent PID 1). On Linux the kernel sends them SIGKILL when the parent dies
    (``prctl(PR_SET_PDEATHSIG)``); everywhere a daemon thread also polls ``os.getppid()`` every
    :data:`PARENT_POLL_S` seconds and exits the worker once it changed."""
    import threading
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # no libc prctl: the polling thread below still ends the worker
            pass
    start = os.getppid()
    if start != parent:  # the parent died before this worker started (or a fork server stands between them)
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:
            pass

    def watch() -> None:
        while os.getppid() == start:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="fjr-die-with-parent", daemon=True).start()


def run_sweep(cfg: SweepConfig, samples: int, out: str | os.PathLike[str], *, workers: int | None = None,
              scheduler: str | None = None, executor: Executor | None = None, progress: bool = True,
              figures: bool = True, batch: int = 1, info: dict | None = None) -> dict:
    """Run (or resume) ``samples`` samples into ``out``; returns the summary. See the module docstring.

    ``batch``: samples per executor task (one records file each), stepped together by :func:`run_samples`
    where their runs compile; the records, and so table.csv and summary.json, are the same for any batch.
    At most :data:`TASKS_PER_WORKER` tasks per worker are in flight, so memory does not grow with ``samples``.
    ``info``: if given, filled with this call's counts and timing (not deterministic, so not in the summary):
    ``ran`` (samples run now), ``reused`` (found done), ``wall_s`` (from start to the last record written, [s]),
    ``rate`` (samples run per second of ``wall_s``)."""
    t_start = time.perf_counter()
    if samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {samples}")
    if int(batch) != batch or batch < 1:
        raise ConfigError(f"--batch must be a whole number >= 1, got {batch}")
    out = Path(out)
    check_dir_target(out, what="sweep output folder", files=OUTPUT_FILES)  # before any work
    for sub in ("figures", store.RECORDS_DIR):
        if (out / sub).exists() and not (out / sub).is_dir():
            raise OutputError(f"sweep output folder {out}: '{out / sub}' is a file where the {sub} folder goes")
    plan = nominal_plan(cfg)  # bad settings are refused here, before anything is written
    cfg = replace(cfg, spec=resolve(cfg.spec, plan.robot, plan.gains, cfg.controller))
    check_fixed(cfg, plan)
    ident = cfg.identity()
    cfg_file = out / "sweep.json"
    if cfg_file.exists():
        old = json.loads(cfg_file.read_text())
        if old != ident:
            diff = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
            raise ConfigError(f"{out}: holds a sweep with different settings ({', '.join(diff)}); use another --out "
                              f"or delete it")
    else:
        write_json(cfg_file, ident)
    rdir = out / store.RECORDS_DIR
    rdir.mkdir(parents=True, exist_ok=True)
    store.migrate_legacy(out)
    stored = store.scan(out)
    todo = [i for i in range(samples) if i not in stored.done]
    tasks = store.chunks(todo, int(batch))

    from tqdm import tqdm
    bar = tqdm(total=samples, initial=samples - len(todo), disable=not progress, desc="fjr sweep", unit="sample",
               file=sys.stderr)
    own, client = (None, None) if executor is not None or not todo else _make_executor(workers, scheduler)
    ex = executor if executor is not None else own
    pending: set = set()
    try:
        if tasks:
            window = TASKS_PER_WORKER * _worker_count(ex, client, workers)
            queue = iter(tasks)
            for task in queue:
                pending.add(ex.submit(run_samples, cfg, task))
                if len(pending) >= window:
                    break
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    recs = fut.result()
                    store.write_task(rdir, recs)
                    bar.update(len(recs))
                for task in queue:  # refill the window
                    pending.add(ex.submit(run_samples, cfg, task))
                    if len(pending) >= window:
                        break
    finally:
        bar.close()
        for f in pending:
            f.cancel()
        if own is not None:
            own.shutdown(wait=True, **({"cancel_futures": True} if isinstance(own, ProcessPoolExecutor) else {}))
        if client is not None:
            client.close()
    wall = time.perf_counter() - t_start
    if info is not None:
        info.update(ran=len(todo), reused=samples - len(todo), wall_s=wall, rate=len(todo) / wall if wall > 0 else 0.0)
    return finish(cfg, samples, out, figures=figures)


#: tasks kept in flight per worker: enough that no worker waits while the parent writes a finished task's file
TASKS_PER_WORKER = 2


def _worker_count(ex, client, workers: int | None) -> int:
    """How many tasks ``ex`` runs at once: a Dask client's threads, a pool's workers, else the CPU count."""
    if client is not None:
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception:  # noqa: BLE001 (a scheduler that does not say: the local guess)
            pass
    return int(getattr(ex, "_max_workers", None) or workers or os.cpu_count() or 1)


def finish(cfg: SweepConfig, samples: int, out: Path, *, figures: bool = True) -> dict:
    """Regenerate table.csv, wall_times.csv, summary.json and the figures from ``out/records`` (streamed: one
    records file in memory at a time, a few floats per sample kept for the percentiles and figures)."""
    from fjr_mujoco.atomic import atomic_path
    from fjr_mujoco.sweep.figures import FigureColumns
    from fjr_mujoco.sweep.tables import Summary, table_joints, table_rows

    out = Path(out)
    stored = store.scan(out, check=False)
    names = sorted(cfg.spec.parameters)
    joints = table_joints(store.iter_records(out, samples, stored))  # reads up to the first record with metrics
    summary = Summary()
    cols = FigureColumns(cfg) if figures else None
    with atomic_path(out / "table.csv") as t_tmp, atomic_path(out / "wall_times.csv") as w_tmp, \
            open(t_tmp, "w", encoding="utf-8", newline="") as ft, open(w_tmp, "w", encoding="utf-8", newline="") as fw:
        fw.write("index,wall_time_s\n")

        def feed():
            for r in store.iter_records(out, samples, stored):
                summary.add(r)
                if cols is not None:
                    cols.add(r)
                fw.write(f"{r['index']},{r['wall_time_s']!r}\n")
                yield r

        ft.writelines(table_rows(feed(), names, joints))
    result = summary.result()
    write_json(out / "summary.json", result)
    if figures:
        from fjr_mujoco.sweep.figures import plot_sweep
        plot_sweep(cfg, cols, out / "figures", resimulate=simulate_sample, worst_records=summary.worst())
    return result
