"""Equal-budget gain tuning: every controller's gains searched by the same optimiser, budget and objective.

A comparison is only fair when no controller is favoured by the effort spent on its gains. ``fjr tune`` gives
each controller the same treatment, on the NOMINAL model, through the run builder (:class:`~fjr_mujoco.run.RunSpec`
+ :meth:`~fjr_mujoco.run.RunSpec.with_gains`), at whatever settings the spec carries (time step, control period,
and any field added to ``RunSpec`` later: ``fjr tune --set NAME=VALUE``):

Search space (:func:`search_space`), the same rule for every controller
    every positive float field of the controller's gains dataclass, log-uniform on [x / spread, x * spread]
    about its default x (spread 10 by default); bool, int and non-positive fields are left out (none of the
    shipped gains has one). A per-joint tuple field (the baselines' kp, kd, kv) is ONE scalar applied to every
    joint, on [min x / spread, max x * spread]: ``with_gains`` takes numbers, and one number per gain keeps the
    dimension the same for one and seven joints. ``params`` restricts the space to named fields (documented in
    the output's ``search_space``); the shipped controllers are all tuned on their full space.
Objective (:data:`OBJECTIVE`, written into every output)
    max |z1| [rad] after the transient (``metrics(...)['max_abs_error']``, t >= the run's transient: RunSpec's
    default min(5 s, duration / 4)); a diverged run scores 10 rad + 10 rad (1 - t_diverged / duration), so a
    later divergence is less bad and every divergence is worse than any run that survives with |z1| < 10 rad;
    a gain set the builder refuses (GainError, ConfigError, SimulationError) or a run without samples in the
    window scores 30 rad; when the metrics carry ``saturation_fraction`` (the fraction of steps at the torque
    limit) it adds 1 rad times that fraction.
Optimiser
    Optuna: TPE (default), CMA-ES (``cmaes``, started at the default gains) or random search. The first trial
    of a new study is the default gains (tuples as their geometric mean), so the budget's best is never worse
    than that point.
Storage and resumption
    SQLite (``--storage FILE.db``). A study is named by its settings (model, controller, sampler, seed, spec,
    space; not the budget, so a rerun with a larger budget extends it) and reopened with ``load_if_exists``; the
    budget counts COMPLETE trials. A trial left RUNNING by a worker that died (kill -9: its process id on this
    host no longer exists) is marked FAIL when a worker starts, and is redone.
Reproducibility
    the sampler is re-created for every trial, seeded from (seed, number of COMPLETE trials before it, number of
    RUNNING trials before it) (:class:`TrialSeededSampler`): a trial's parameters depend on the history of
    finished trials only, not on how many processes or restarts produced it, so one worker that is killed and
    resumed gives the trial sequence, and the best gains, of an uninterrupted study (tested). Several workers
    (``workers > 1``) share the storage; their order of completion varies between runs, so their result is
    reproducible only in distribution, and the budget may be exceeded by up to workers - 1 trials.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import os
import socket
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from fjr_mujoco.errors import ConfigError, FjrError
from fjr_mujoco.result import jsonable

DIVERGENCE_PENALTY = 10.0  # [rad] added to a diverged run's score
SURVIVAL_WEIGHT = 10.0  # [rad] times the fraction of the run NOT survived
REFUSED_SCORE = 30.0  # [rad] a refused gain set, or a run with no samples in the metrics window
SATURATION_WEIGHT = 1.0  # [rad] times the fraction of steps at the torque limit, when the metrics carry it
SATURATION_KEY = "saturation_fraction"
SAMPLERS = ("tpe", "cmaes", "random")
DEFAULT_DURATION = 3.0  # [s] simulated time of each objective run (short: the tuning budget is runs)
DEFAULT_SPREAD = 10.0
OBJECTIVE = (f"max |z1| [rad] over t >= the transient (metrics max_abs_error); diverged: {DIVERGENCE_PENALTY:g} rad "
             f"+ {SURVIVAL_WEIGHT:g} rad * (1 - t_diverged / duration); refused gains or no samples in the window: "
             f"{REFUSED_SCORE:g} rad; + {SATURATION_WEIGHT:g} rad * {SATURATION_KEY} when the metrics carry it; "
             "minimised, on the nominal model")
GAINS_FILE_KEYS = ("model", "controller", "objective", "budget", "seed", "command", "gains", "value")


# ---- search space -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SearchParam:
    """One searched gain: log-uniform on [low, high]; ``default`` the controller's default (a per-joint tuple's
    geometric mean, ``per_joint`` True)."""

    name: str
    low: float
    high: float
    default: float
    per_joint: bool = False


def _positive_float(v) -> bool:
    return isinstance(v, float) and math.isfinite(v) and v > 0


def search_space(gains, *, spread: float = DEFAULT_SPREAD, params: tuple[str, ...] | None = None
                 ) -> tuple[SearchParam, ...]:
    """The searched gains of the dataclass instance ``gains`` (see the module docstring)."""
    if not (math.isfinite(spread) and spread > 1):
        raise ConfigError(f"spread must be > 1 (the range is x / spread .. x * spread), got {spread}")
    names = [f.name for f in fields(gains)]
    if params is not None:
        unknown = [p for p in params if p not in names]
        if unknown:
            raise ConfigError(f"unknown gain(s) {', '.join(unknown)} in params; gains of {type(gains).__name__}: "
                              f"{', '.join(names)}")
    out = []
    for name in names:
        if params is not None and name not in params:
            continue
        v = getattr(gains, name)
        if _positive_float(v):
            out.append(SearchParam(name, v / spread, v * spread, v))
        elif isinstance(v, tuple) and v and all(_positive_float(float(x)) and not isinstance(x, bool) for x in v):
            a = np.asarray(v, dtype=float)
            out.append(SearchParam(name, float(a.min()) / spread, float(a.max()) * spread,
                                   float(np.exp(np.mean(np.log(a)))), per_joint=True))
        elif params is not None:
            raise ConfigError(f"gain '{name}' = {v!r} cannot be searched (only positive numbers and tuples of them)")
    if not out:
        raise ConfigError(f"{type(gains).__name__} has no positive gain to search")
    return tuple(out)


# ---- the objective ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Score:
    """The objective's value [rad] for one run and what it came from."""

    value: float
    max_abs_error: float | None
    diverged: bool
    t_end: float | None
    reason: str
    saturation: float | None = None

    def as_attrs(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def score_result(result, *, transient: float, duration: float) -> Score:
    """:data:`OBJECTIVE` of a simulated result (pure function)."""
    from fjr_mujoco.result import metrics
    m = metrics(result, t_transient=transient)
    sat = m.get(SATURATION_KEY)
    extra = SATURATION_WEIGHT * float(sat) if sat is not None and math.isfinite(float(sat)) else 0.0
    err = m["max_abs_error"]
    if result.diverged:
        t_div = float(result.divergence.time)
        value = DIVERGENCE_PENALTY + SURVIVAL_WEIGHT * (1.0 - min(max(t_div / duration, 0.0), 1.0))
        return Score(value + extra, err, True, t_div, f"diverged at t = {t_div:.4g} s "
                     f"({result.divergence.signal} {result.divergence.reason})", sat)
    if err is None or not math.isfinite(err):
        return Score(REFUSED_SCORE + extra, None, False, m["t_end"], "no samples in the metrics window", sat)
    return Score(float(err) + extra, float(err), False, m["t_end"], "ok", sat)


def plan_with_gains(base_plan, overrides: dict[str, float]):
    """The plan of ``base_plan.spec.with_gains(overrides)`` without redesigning the nominal bounds.

    :func:`fjr_mujoco.run.plan_run` decides everything before it applies the gain overrides (robot, bounds,
    rule, dt, reference, initial state, metrics window), so only ``spec`` and ``gains`` change; equal to
    ``plan_run(spec.with_gains(overrides))`` (tested), and a tuning trial costs one simulation, not one bound
    design."""
    from fjr_mujoco.run import apply_overrides
    spec = base_plan.spec.with_gains(overrides)
    gains = apply_overrides(base_plan.gains, {str(k): float(v) for k, v in overrides.items()}, spec.controller)
    return replace(base_plan, spec=spec, gains=gains)


def evaluate(base_plan, overrides: dict[str, float]) -> Score:
    """Simulate ``base_plan`` with the gain ``overrides`` on its nominal plant and score it (:data:`OBJECTIVE`)."""
    from fjr_mujoco.errors import GainError, SimulationError
    from fjr_mujoco.run import build_run
    try:
        plan = plan_with_gains(base_plan, overrides)
        result = build_run(plan).simulate()
    except (GainError, ConfigError, SimulationError) as exc:
        return Score(REFUSED_SCORE, None, False, None, f"refused: {exc}")
    return score_result(result, transient=plan.transient, duration=plan.spec.duration)


# ---- configuration ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TuneConfig:
    """One tuning study. spec: the nominal run (its ``gain`` overrides stay fixed; ``duration`` is the objective's
    run length, :data:`DEFAULT_DURATION` from the CLI); budget: COMPLETE trials; sampler: one of
    :data:`SAMPLERS`; spread, params: the search space (:func:`search_space`)."""

    spec: object  # RunSpec
    budget: int
    seed: int = 0
    sampler: str = "tpe"
    spread: float = DEFAULT_SPREAD
    params: tuple[str, ...] | None = None
    n_startup_trials: int = 10  # TPE's random start (Optuna's default)

    def __post_init__(self):
        if int(self.budget) != self.budget or self.budget < 1:
            raise ConfigError(f"budget (--budget) must be a whole number >= 1 of trials, got {self.budget}")
        if self.sampler not in SAMPLERS:
            raise ConfigError(f"sampler '{self.sampler}' (--sampler) is unknown; choose one of {', '.join(SAMPLERS)}")
        if int(self.seed) != self.seed:
            raise ConfigError(f"seed (--seed) must be a whole number, got {self.seed}")

    def identity(self) -> dict:
        """What names the study (everything but the budget), JSON-able."""
        return {"spec": jsonable(self.spec.flat()), "seed": int(self.seed), "sampler": self.sampler,
                "spread": float(self.spread), "params": list(self.params) if self.params else None,
                "n_startup_trials": int(self.n_startup_trials), "objective": OBJECTIVE}

    def study_name(self) -> str:
        digest = hashlib.sha256(json.dumps(self.identity(), sort_keys=True).encode()).hexdigest()[:12]
        return f"fjr-tune:{self.spec.model}:{self.spec.controller}:{self.sampler}:seed={self.seed}:{digest}"


def storage_url(path: str | os.PathLike[str]) -> str:
    p = Path(path)
    if p.suffix not in (".db", ".sqlite", ".sqlite3"):
        raise ConfigError(f"--storage {p}: expected an SQLite file name ending in .db")
    p.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{p.resolve()}"


def _storage(path):
    import optuna
    return optuna.storages.RDBStorage(storage_url(path), engine_kwargs={"connect_args": {"timeout": 120}})


# ---- the sampler ------------------------------------------------------------------------------------------
_WORKER_ATTR = "fjr:worker"


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


@functools.lru_cache(maxsize=1)
def _sampler_class():
    """:class:`TrialSeededSampler`'s class, defined on first use (Optuna is imported only by a study)."""
    import optuna
    from optuna.trial import TrialState

    class TrialSeededSampler(optuna.samplers.BaseSampler):
        """See :func:`TrialSeededSampler`."""

        def __init__(self, make, seed: int):
            self._make, self._seed, self._inner = make, int(seed), {}

        def _for(self, study, trial):
            s = self._inner.get(trial.number)
            if s is None:
                before = [t for t in study.get_trials(deepcopy=False) if t.number < trial.number]
                done = sum(t.state == TrialState.COMPLETE for t in before)
                running = sum(t.state == TrialState.RUNNING for t in before)
                key = int(np.random.SeedSequence([self._seed, done, running]).generate_state(1)[0] % (2**31 - 1))
                s = (self._make(key), done)
                self._inner[trial.number] = s
            return s

        def _view(self, study, trial):
            """The trial as the inner sampler sees it: CMA-ES adds trial.number to its seed, so it gets the logical
            number (the finished trials before it) instead."""
            inner, done = self._for(study, trial)
            if isinstance(inner, optuna.samplers.CmaEsSampler) and trial.number != done:
                trial = copy.copy(trial)
                trial.number = done
            return inner, trial

        def infer_relative_search_space(self, study, trial):
            return self._for(study, trial)[0].infer_relative_search_space(study, trial)

        def sample_relative(self, study, trial, search_space):
            inner, view = self._view(study, trial)
            return inner.sample_relative(study, view, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            return self._for(study, trial)[0].sample_independent(study, trial, param_name, param_distribution)

        def before_trial(self, study, trial):
            study._storage.set_trial_system_attr(trial._trial_id, _WORKER_ATTR, _worker_id())
            self._for(study, trial)[0].before_trial(study, trial)

        def after_trial(self, study, trial, state, values):
            self._for(study, trial)[0].after_trial(study, trial, state, values)
            self._inner.pop(trial.number, None)

        def reseed_rng(self):  # the seed is derived per trial; nothing to reseed
            pass

    return TrialSeededSampler


def TrialSeededSampler(make, seed: int):  # noqa: N802 (a class, made on first use)
    """An Optuna sampler that re-creates ``make(seed)`` for every trial, seeded from (seed, COMPLETE trials
    before it, RUNNING trials before it): a trial's parameters depend only on the finished history (see the
    module docstring). It also records which process runs the trial (``fjr:worker`` = host:pid), so that a
    trial of a killed worker can be recognised as stale."""
    return _sampler_class()(make, seed)


def make_sampler(cfg: TuneConfig, space: tuple[SearchParam, ...]):
    import optuna
    if cfg.sampler == "tpe":
        def make(seed):
            return optuna.samplers.TPESampler(seed=seed, n_startup_trials=cfg.n_startup_trials)
    elif cfg.sampler == "cmaes":
        x0 = {p.name: min(max(p.default, p.low), p.high) for p in space}

        def make(seed):
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # ExperimentalWarning and the 1-D fallback note
                return optuna.samplers.CmaEsSampler(x0=x0, seed=seed, warn_independent_sampling=False,
                                                    independent_sampler=optuna.samplers.RandomSampler(seed=seed))
    else:
        def make(seed):
            return optuna.samplers.RandomSampler(seed=seed)
    return TrialSeededSampler(make, cfg.seed)


def fail_stale_trials(study, *, orphaned_before=None) -> list[int]:
    """Mark FAIL the RUNNING trials whose worker process (host:pid, recorded when the trial started) is gone:
    on this host, a pid that no longer exists; a trial that never recorded its worker (its process killed between
    Optuna creating it and the sampler's ``before_trial``, a window of milliseconds) and started over 60 s ago, or
    before ``orphaned_before`` (a time the caller knows every live worker has long passed that window: the start
    of a worker that has since run trials); an enqueued one (the default gains) is enqueued again. Returns their
    numbers. Trials of live workers (this host) and of other hosts are left alone."""
    import datetime

    from optuna.trial import TrialState
    host = socket.gethostname()
    stale = []
    now = datetime.datetime.now()
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        who = t.system_attrs.get(_WORKER_ATTR)
        if who is None:
            dead = t.datetime_start is not None and ((now - t.datetime_start).total_seconds() > 60 or (
                orphaned_before is not None and t.datetime_start < orphaned_before))
        else:
            h, _, pid = who.rpartition(":")
            dead = h == host and not _pid_alive(int(pid))
        if dead:
            study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
            stale.append(t.number)
            fixed = t.system_attrs.get("fixed_params")
            if fixed:  # an enqueued trial (the default gains): enqueued again, so that it is not lost
                study.enqueue_trial(dict(fixed), user_attrs={k: v for k, v in t.user_attrs.items()
                                                             if k.startswith("fjr:")})
    return stale


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ---- the study --------------------------------------------------------------------------------------------
def open_study(cfg: TuneConfig, storage, space: tuple[SearchParam, ...]):
    """Create or reopen the study of ``cfg`` in ``storage`` (an RDBStorage or a URL); a new study gets the
    default gains as its first trial."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=cfg.study_name(), storage=storage, direction="minimize",
                                sampler=make_sampler(cfg, space), load_if_exists=True)
    if not study.user_attrs.get("fjr:config"):
        study.set_user_attr("fjr:config", cfg.identity())
        study.set_user_attr("fjr:search_space", [asdict(p) for p in space])
        if not study.get_trials(deepcopy=False):
            study.enqueue_trial({p.name: min(max(p.default, p.low), p.high) for p in space},
                                user_attrs={"fjr:default": True})
    return study


def _complete(study) -> int:
    from optuna.trial import TrialState
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def run_worker(cfg: TuneConfig, storage_path: str, *, stop_after: int | None = None) -> int:
    """One worker: reopen the study, fail stale trials, run trials until the study has ``cfg.budget`` COMPLETE
    ones (or this worker has run ``stop_after``, for tests and experiments). Returns the trials it ran."""
    from fjr_mujoco.run import plan_run
    base = plan_run(cfg.spec)
    space = search_space(base.gains, spread=cfg.spread, params=cfg.params)
    storage = _storage(storage_path)
    study = open_study(cfg, storage, space)
    import datetime
    started = datetime.datetime.now()
    fail_stale_trials(study)

    def objective(trial):
        overrides = {p.name: trial.suggest_float(p.name, p.low, p.high, log=True) for p in space}
        s = evaluate(base, overrides)
        for k, v in s.as_attrs().items():
            trial.set_user_attr(k, v)
        return s.value

    ran = 0
    while _complete(study) < cfg.budget and (stop_after is None or ran < stop_after):
        study.optimize(objective, n_trials=1)
        ran += 1
    if ran:  # a trial left without its worker before this one started (a kill in Optuna's window): not live
        fail_stale_trials(study, orphaned_before=started)
    return ran


def _worker_entry(args) -> int:
    cfg, storage_path = args
    return run_worker(cfg, storage_path)


@dataclass
class TuneOutcome:
    """What :func:`tune` found: the gains file's content (``record``), the study's counts and the wall time."""

    record: dict
    complete: int
    failed: int
    wall_s: float
    notes: list[str] = field(default_factory=list)


def tune(cfg: TuneConfig, storage_path: str | os.PathLike[str], *, workers: int = 1, command: str = "",
         progress=None) -> TuneOutcome:
    """Run (or resume) the study of ``cfg`` in the SQLite file ``storage_path`` with ``workers`` processes until
    it holds ``cfg.budget`` COMPLETE trials; the best trial as a gains record (:data:`GAINS_FILE_KEYS` and more)."""
    import time

    from optuna.trial import TrialState
    if int(workers) != workers or workers < 1:
        raise ConfigError(f"workers (--workers) must be a whole number >= 1, got {workers}")
    t0 = time.perf_counter()
    from fjr_mujoco.run import plan_run
    base = plan_run(cfg.spec)
    space = search_space(base.gains, spread=cfg.spread, params=cfg.params)
    storage = _storage(storage_path)
    study = open_study(cfg, storage, space)
    before = _complete(study)
    stale = fail_stale_trials(study)
    notes = [f"resumed: {before} complete trials found in {storage_path}" + (
        f"; stale trial(s) {stale} of a killed worker marked FAIL and redone" if stale else "")] if before else []
    if workers == 1:
        run_worker(cfg, str(storage_path))
    else:
        import multiprocessing as mp
        with mp.get_context("spawn").Pool(workers) as pool:
            pool.map(_worker_entry, [(cfg, str(storage_path))] * workers)
    study = open_study(cfg, storage, space)
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    best = min(complete, key=lambda t: (t.value, t.number))
    default_trial = next((t for t in complete if t.user_attrs.get("fjr:default")), None)
    spec = base.spec
    record = {
        "model": spec.model, "controller": spec.controller, "objective": OBJECTIVE, "budget": int(cfg.budget),
        "seed": int(cfg.seed), "command": command, "gains": {k: float(v) for k, v in best.params.items()},
        "value": float(best.value), "best_trial": best.number, "best_attrs": dict(best.user_attrs),
        "default_value": float(default_trial.value) if default_trial is not None else None,
        "sampler": cfg.sampler, "trials": {"complete": len(complete),
                                           "failed": sum(t.state == TrialState.FAIL for t in trials)},
        "search_space": [asdict(p) for p in space],
        "spec": jsonable(spec.flat()), "dt": base.dt, "transient": base.transient, "study": cfg.study_name(),
        "storage": str(storage_path),
    }
    return TuneOutcome(record, len(complete), record["trials"]["failed"], time.perf_counter() - t0, notes)


def write_gains_file(path: str | os.PathLike[str], record: dict) -> Path:
    from fjr_mujoco.result import write_json
    missing = [k for k in GAINS_FILE_KEYS if k not in record]
    if missing:
        raise ConfigError(f"gains record lacks {', '.join(missing)}")
    return write_json(path, record)


def _same_model(a: str, b: str) -> bool:
    if a == b:
        return True
    from fjr_mujoco.robot import resolve_model_path
    try:
        return resolve_model_path(a) == resolve_model_path(b)
    except FjrError:
        return False


def load_gains_file(path: str | os.PathLike[str], model: str, controller: str) -> dict[str, float]:
    """The gains of a file written by ``fjr tune`` for ``model`` and ``controller`` (for
    :meth:`RunSpec.with_gains <fjr_mujoco.run.RunSpec.with_gains>`); refuses, naming the file, a file tuned for
    another model or controller, or one that is not a gains file."""
    p = Path(path)
    try:
        rec = json.loads(p.read_text())
    except OSError as exc:
        raise ConfigError(f"--gains-file {p}: cannot read it ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"--gains-file {p}: not JSON ({exc})") from None
    if not isinstance(rec, dict) or not all(k in rec for k in ("model", "controller", "gains")):
        raise ConfigError(f"--gains-file {p}: not a gains file of fjr tune (needs the keys model, controller, gains)")
    if rec["controller"] != controller:
        raise ConfigError(f"--gains-file {p}: tuned for controller '{rec['controller']}', not '{controller}' "
                          f"(tune it: fjr tune {model} --controller {controller} --budget N)")
    if not _same_model(str(rec["model"]), str(model)):
        raise ConfigError(f"--gains-file {p}: tuned for model '{rec['model']}', not '{model}' "
                          f"(tune it: fjr tune {model} --controller {controller} --budget N)")
    gains = rec["gains"]
    if not isinstance(gains, dict):
        raise ConfigError(f"--gains-file {p}: 'gains' must map gain names to numbers")
    for k, v in gains.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"--gains-file {p}: gain '{k}' must be a finite number, got {v!r}")
    return {str(k): float(v) for k, v in gains.items()}


def gains_file_spec(spec, path: str | os.PathLike[str]):
    """``spec`` (a :class:`~fjr_mujoco.run.RunSpec`) with the gains of the gains file ``path`` (read by
    :func:`load_gains_file`, as ``fjr run --gains-file``) as overrides; refuses, in one line naming the file and
    the gain, a gain the controller does not have or a value its gains refuse."""
    from fjr_mujoco.errors import GainError
    from fjr_mujoco.run import plan_run
    gains = load_gains_file(path, spec.model, spec.controller)
    names = [f.name for f in fields(plan_run(spec).gains)]
    for k in gains:
        if k not in names:
            raise ConfigError(f"--gains-file {path}: unknown gain '{k}' for controller '{spec.controller}' (its "
                              f"gains: {', '.join(names)})")
    out = spec.with_gains(gains)
    try:
        plan_run(out)
    except GainError as exc:
        raise ConfigError(f"--gains-file {path}: {' '.join(str(exc).split())}") from None
    return out


__all__ = ["OBJECTIVE", "SAMPLERS", "Score", "SearchParam", "TrialSeededSampler", "TuneConfig", "TuneOutcome",
           "evaluate", "fail_stale_trials", "gains_file_spec", "load_gains_file", "open_study", "plan_with_gains",
           "run_worker", "score_result", "search_space", "tune", "write_gains_file"]
