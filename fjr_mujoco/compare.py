"""Controllers side by side (``fjr compare``), like for like: models x controllers, nominal and paired samples.

Like for like by default (:class:`CompareConfig`):

- every controller of a model runs at the same control rate and torque rating, the run builder's defaults for the
  model (``fjr run MODEL``: the arms at their published rate or 1 kHz within their rating; the single link at every
  physics step, which the paper's setting is) unless ``control_rate`` / ``torque_limit`` are given; the physics
  step, the control period and the rating of each pair are columns of the table, and the header says where they
  differ between the controllers of a model;
- each controller's gains are its stated defaults (its gain rule, or the paper's printed values), or tuned gains
  from a gains file (``fjr tune``): one file per controller for every model (``gains_files``), or one file per
  (model, controller) found in a folder (``gains_dir``: ``DIR/<model>_<controller>.json``, the layout of
  ``examples/gains/``; a pair without a file keeps its stated defaults; a ``gains_files`` entry wins over the
  folder), said in the ``gains`` column;
- every controller runs on the SAME perturbation samples (paired): sample i of every pair draws its parameters
  from ``default_rng([seed, i])`` of the same spec, resolved on the same nominal model, so it is the same perturbed
  plant for every controller (the pairs' values are checked to agree before a paired difference is computed);
- the default spec, ``examples/specs/compare_default.toml``, perturbs every joint (drive and link +-20 %,
  hardening spring, rotor friction, payload; its header says what it draws), :data:`DEFAULT_SAMPLES` samples a
  pair.

Per pair (model, controller) the nominal run is saved as ``runs/<model>/<controller>/nominal.npz`` and the
samples as a sweep in ``runs/<model>/<controller>/sweep/`` (:mod:`fjr_mujoco.sweep`, resumable). The samples run
whatever the nominal run did, so that every controller has the same samples. Resumable: a pair's ``status.json``
carries a key of its settings (:func:`pair_key`: the run spec and the gains file's content); a rerun with the same
key reuses the saved nominal run and, once all of its samples are saved, the sweep, so a killed compare redoes only
the unfinished work (a code change is not in the key: use a fresh ``--out`` after one). Every sweep of one compare
shares one pool of worker processes, so the workers' start-up (imports, compiled laws) is paid once.

Columns of ``table.csv`` (:data:`COLUMNS`), every number recomputed from the saved runs by :func:`table_rows`:

- ``knowledge``: what the controller's gain rule, bounds and law read of the model
  (:meth:`fjr_mujoco.run.RunPlan.model_knowledge`, from the classes' declarations);
- ``gains``: "stated defaults" or "tuned: FILE" (the gains file's gains replace the defaults);
- nominal: status, max |z1| over t >= the transient [rad], peak applied torque [N m], control energy
  [N^2 m^2 s];
- samples: n, successes (not diverged, not refused), the success rate and its 95 % Wilson interval
  (:func:`fjr_mujoco.stats.wilson_interval`); the median and 90th percentile of max |z1| after the transient over
  ALL samples, a diverged or refused sample counted as inf (worst; :func:`fjr_mujoco.stats.median`, ``p90``);
  the median over the successful samples of the RMS applied torque [N m] and of the fraction of control periods
  at saturation.

``pairs.csv`` (:data:`PAIR_COLUMNS`), for each chosen pair (A, B) of controllers on a model (default
:data:`DEFAULT_PAIR`, the default adaptive controller against PD + gravity): on the samples both survived, the
median of the paired differences max|z1|_A,i - max|z1|_B,i with its 95 % paired bootstrap interval
(:func:`fjr_mujoco.stats.paired_bootstrap`, estimand ``statistic_of_differences``, BCa, 9999 resamples, seeded
with the compare's seed), and how many samples each survived.

The compute time is a wall-clock measurement, so it lives apart: in ``timings.csv`` (model, controller,
compute_us) and each pair's ``runs/<model>/<controller>/timing.json``, never in ``table.csv``, ``pairs.csv`` or
``status.json``, which are byte-identical between runs of the same command (an interrupted and rerun compare
included); ``table.md``, the table for reading, leaves it out too, so it is byte-reproducible as well.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.errors import ConfigError, FjrError
from fjr_mujoco.result import Result, jsonable, metrics, write_json, write_text

COLUMNS = ("model", "controller", "model_based", "knowledge", "gains", "dt", "control_period", "torque_limit",
           "status", "nominal_max_abs_error", "nominal_peak_torque_applied", "nominal_control_energy", "samples",
           "successes", "success_rate", "success_lo", "success_hi", "max_abs_error_p50", "max_abs_error_p90",
           "rms_torque_applied_p50", "saturation_fraction_p50", "note")
PAIR_COLUMNS = ("model", "a", "b", "samples", "a_ok", "b_ok", "both_ok", "statistic", "difference", "low", "high",
                "confidence", "method", "excludes_zero")
#: Columns of ``timings.csv`` (wall-clock measurements, kept out of ``table.csv``)
TIMING_COLUMNS = ("model", "controller", "compute_us")
#: Files run_compare writes in its output folder (checked before any work)
OUTPUT_FILES = ("table.csv", "table.md", "pairs.csv", "timings.csv", "compare.png", "compare.json")
DEFAULT_SPEC = "default"  # CompareConfig.spec: examples/specs/compare_default.toml
DEFAULT_SPEC_FILE = "specs/compare_default.toml"  # under the shipped examples (fjr_mujoco.resources)
DEFAULT_SAMPLES = 50
MAX_BATCH = 16  # samples per sweep task at most, by default
DEFAULT_PAIR = ("dsc", "pd_gravity")  # the default adaptive controller (fjr run's) against PD + gravity
CONFIDENCE = 0.95
N_RESAMPLES = 9999


def default_spec_path() -> Path:
    from fjr_mujoco.resources import shipped
    return shipped("examples") / DEFAULT_SPEC_FILE


@dataclass(frozen=True)
class CompareConfig:
    """A comparison (see the module docstring). spec: a perturbation spec file, :data:`DEFAULT_SPEC` (the shipped
    ``compare_default.toml``) or None (nominal runs only). gains_files: (controller, path) pairs, a gains file of
    ``fjr tune`` per controller (each for every model of the comparison). pairs: (A, B) controller pairs for the
    paired differences; None: :data:`DEFAULT_PAIR` when both are compared. gains_dir: a folder of gains files
    named ``<model>_<controller>.json`` (:func:`gains_file_for`)."""

    models: tuple[str, ...]
    controllers: tuple[str, ...]
    duration: float = 10.0
    spec: str | None = DEFAULT_SPEC
    samples: int = DEFAULT_SAMPLES
    seed: int = 0
    max_steps: float = 2e7
    workers: int | None = None
    control_rate: float | None = None  # [Hz] every run's (fjr_mujoco.run.LoopSpec.control_rate; None: its default)
    torque_limit: str | tuple[float, ...] = "rated"  # fjr_mujoco.run.DriveSpec.torque_limit
    actuator_delay: float = 0.0  # [s] fjr_mujoco.run.DriveSpec.actuator_delay
    gains_files: tuple[tuple[str, str], ...] = ()
    gains_dir: str | None = None  # DIR/<model>_<controller>.json per pair (gains_files wins)
    pairs: tuple[tuple[str, str], ...] | None = None
    batch: int | None = None  # samples per sweep task (run_sweep; the records do not depend on it): task_batch

    @property
    def task_batch(self) -> int:
        """Samples per sweep task: ``batch``, or by default the samples in two tasks per worker (at most
        :data:`MAX_BATCH`), so that a pair's last round of tasks leaves no worker idle for long (50 samples on 2
        workers: 13 a task, 4 tasks, 2 rounds of 13; 16 a task gives 16 + 16 against 16 + 2)."""
        if self.batch is not None:
            return int(self.batch)
        import os
        w = self.workers or os.cpu_count() or 1
        return max(1, min(MAX_BATCH, math.ceil(self.samples / (2 * w))))

    def __post_init__(self):
        from fjr_mujoco.sweep.runner import check_seed
        check_seed(self.seed)
        if self.samples < 1:
            raise ConfigError(f"--samples must be >= 1, got {self.samples}")
        if self.batch is not None and (int(self.batch) != self.batch or self.batch < 1):
            raise ConfigError(f"--batch must be a whole number >= 1, got {self.batch}")
        files = dict(self.gains_files)
        unknown = [c for c in files if c not in self.controllers]
        if unknown:
            raise ConfigError(f"--gains-file {unknown[0]}={files[unknown[0]]}: controller '{unknown[0]}' is not "
                              f"compared (controllers: {', '.join(self.controllers)})")
        if self.gains_dir is not None and not Path(self.gains_dir).is_dir():
            raise ConfigError(f"--gains-dir {self.gains_dir}: not a folder (it holds gains files named "
                              "MODEL_CONTROLLER.json, as examples/gains/)")
        for a, b in self.pairs or ():
            for c in (a, b):
                if c not in self.controllers:
                    raise ConfigError(f"--pair {a},{b}: controller '{c}' is not compared (controllers: "
                                      f"{', '.join(self.controllers)})")
            if a == b:
                raise ConfigError(f"--pair {a},{b}: a pair needs two different controllers")

    @property
    def spec_path(self) -> str | None:
        return str(default_spec_path()) if self.spec == DEFAULT_SPEC else self.spec

    @property
    def chosen_pairs(self) -> tuple[tuple[str, str], ...]:
        if self.pairs is not None:
            return tuple(self.pairs)
        a, b = DEFAULT_PAIR
        return ((a, b),) if a in self.controllers and b in self.controllers else ()


def control_energy(result: Result) -> float:
    """The integral of |u|^2 over the recorded run [N^2 m^2 s] (trapezoidal rule on the record)."""
    t, u = result.time, np.atleast_2d(result["u"].T).T
    if t.size < 2:
        return 0.0
    return float(np.trapezoid(np.sum(u**2, axis=1), t))


def compute_cost_us(run, result: Result, *, rows: int = 200, repeats: int = 3) -> float:
    """Median wall time of one ``compute`` + ``advance`` of a fresh copy of the run's controller [us], over up to
    ``rows`` recorded states of ``result`` (the Python path; MuJoCo's stepping is not included)."""
    from fjr_mujoco.run import build_run
    k = min(rows, result.time.size)
    if k == 0:
        return float("nan")
    idx = np.linspace(0, result.time.size - 1, k).astype(int)
    meas = [Measurement(result["q1"][i], result["dq1"][i], result["q2"][i], result["dq2"][i]) for i in idx]
    order = int(getattr(run.controller, "reference_order", 2))
    refs = [run.reference.sample(float(result.time[i]), order) for i in idx]
    dt = run.plan.dt * run.control_every
    best = []
    for _ in range(repeats):
        c = build_run(run.plan).controller
        c.reset(float(result.time[idx[0]]), meas[0], refs[0])
        t0 = time.perf_counter()
        for i, m, r in zip(idx, meas, refs, strict=True):
            c.compute(float(result.time[i]), m, r)
            c.advance(dt)
        best.append((time.perf_counter() - t0) / k * 1e6)
    return float(np.median(best))


def _run_dir(out: Path, model: str, controller: str) -> Path:
    return out / "runs" / Path(model).stem / controller


def gains_file_for(cfg: CompareConfig, model: str, controller: str) -> str | None:
    """The gains file of one pair: ``cfg.gains_files``' entry for the controller, else
    ``cfg.gains_dir/<model stem>_<controller>.json`` when that file exists, else None (stated defaults)."""
    path = dict(cfg.gains_files).get(controller)
    if path is not None or cfg.gains_dir is None:
        return path
    p = Path(cfg.gains_dir) / f"{Path(model).stem}_{controller}.json"
    return str(p) if p.is_file() else None


def pair_key(cfg: CompareConfig, model: str, controller: str) -> str:
    """What names one pair's saved runs (sha256, 16 hex digits): its run spec (gains applied), the gains file's
    path and content, and the samples' spec file content and seed. A saved pair with another key is rerun."""
    import hashlib
    path = gains_file_for(cfg, model, controller)
    try:
        spec = jsonable(pair_spec(cfg, model, controller).flat())
    except FjrError as exc:  # a refused pair: its refusal is its identity
        spec = f"refused: {exc}"
    h = hashlib.sha256()
    for part in (json.dumps(spec, sort_keys=True), str(path),
                 Path(path).read_bytes() if path is not None else b"",
                 Path(cfg.spec_path).read_bytes() if cfg.spec_path is not None else b"", str(cfg.seed)):
        h.update(part if isinstance(part, bytes) else part.encode())
        h.update(b"\0")
    return h.hexdigest()[:16]


def pair_spec(cfg: CompareConfig, model: str, controller: str):
    """The :class:`~fjr_mujoco.run.RunSpec` of one pair, the controller's gains file applied (read by
    :func:`fjr_mujoco.tune.load_gains_file`, as ``fjr run --gains-file``; a gain the controller does not have is
    refused naming the file and the gain)."""
    from fjr_mujoco.run import RunSpec
    spec = RunSpec.from_options(model, controller=controller, duration=cfg.duration, max_steps=math.inf,
                                control_rate=cfg.control_rate, torque_limit=cfg.torque_limit,
                                actuator_delay=cfg.actuator_delay)
    path = gains_file_for(cfg, model, controller)
    if path is None:
        return spec
    from fjr_mujoco.tune import gains_file_spec
    return gains_file_spec(spec, path)


def _resumable(rdir: Path, key: str) -> dict | None:
    """The saved status record of a pair with this key whose nominal run is saved (or that was not run). A pair
    saved with another key (other settings or gains) loses its samples, which belong to those settings."""
    try:
        rec = json.loads((rdir / "status.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if rec.get("key") != key:
        import shutil
        shutil.rmtree(rdir / "sweep", ignore_errors=True)
        return None
    if rec["status"] != "not run" and not ((rdir / "nominal.npz").is_file() and (rdir / "timing.json").is_file()):
        return None
    return rec


def run_pair(cfg: CompareConfig, model: str, controller: str, out: Path, *, progress: bool = False,
             executor=None) -> dict:
    """Run one (model, controller) pair into ``out/runs/...`` (resuming what a run with the same
    :func:`pair_key` saved); returns its status record (also saved there). ``executor``: the sweep's worker pool
    (None: the sweep makes its own)."""
    from fjr_mujoco.run import build_run, plan_run
    rdir = _run_dir(out, model, controller)
    rdir.mkdir(parents=True, exist_ok=True)
    key = pair_key(cfg, model, controller)
    saved = _resumable(rdir, key)
    if saved is not None and (saved["status"] == "not run" or cfg.spec_path is None
                              or saved.get("perturbed", {}).get("samples") == cfg.samples):
        return saved  # nothing left to do
    path = gains_file_for(cfg, model, controller)
    rec: dict = {"model": model, "controller": controller, "key": key,
                 "gains": f"tuned: {path}" if path is not None else "stated defaults"}
    try:
        plan = plan_run(pair_spec(cfg, model, controller))
    except FjrError as exc:
        if path is not None and str(exc).startswith(f"--gains-file {path}"):
            raise  # a bad gains file is the user's input: refused, not listed
        rec.update(status="not run", note=f"refused: {' '.join(str(exc).split())}")
        write_json(rdir / "status.json", rec)
        return rec
    rec.update(dt=plan.dt, control_period=plan.control_period, transient=plan.transient,
               torque_limit=[float(v) if np.isfinite(v) else None for v in plan.robot.torque_limit])
    if plan.steps > cfg.max_steps:
        rec.update(status="not run", note=f"needs dt = {plan.dt:.3g} s: {plan.steps:.3g} steps for "
                                          f"{cfg.duration:g} s (over the budget of {cfg.max_steps:.3g} steps)")
        write_json(rdir / "status.json", rec)
        return rec
    if saved is not None:  # the nominal run is saved: only the samples are left
        rec = {k: v for k, v in saved.items() if k != "perturbed"}
    else:
        for stale in ("nominal.npz", "timing.json"):  # a previous run's, which this one may not replace
            (rdir / stale).unlink(missing_ok=True)
        run = build_run(plan)
        rec["knowledge"] = plan.model_knowledge(run.controller)
        r = run.simulate(meta={"compare": {"model": model, "controller": controller}})
        if r.interrupted:
            raise KeyboardInterrupt
        r.save(rdir / "nominal.npz")
        write_json(rdir / "timing.json", {"compute_us": compute_cost_us(run, r)})  # wall clock: not in status.json
        if r.diverged:
            dv = r.divergence
            rec.update(status="diverged",
                       note=f"diverged at t = {dv['time']:.4g} s ({dv['signal']}, {dv['reason']})")
        else:
            rec.update(status="ok", note="")
        write_json(rdir / "status.json", rec)  # the nominal run is done: a rerun resumes from here
    if cfg.spec_path is not None:  # every controller runs the samples, whatever its nominal run did: paired
        from fjr_mujoco.run import RunSpec
        from fjr_mujoco.sweep import SweepConfig, load_spec, run_sweep
        s = plan.spec
        run = RunSpec.from_options(model, controller=controller, duration=cfg.duration, initial=plan.initial,
                                   transient=plan.transient, gains=s.gains,
                                   dsc_law=plan.dsc_options.law if plan.dsc_options else None,
                                   control_rate=cfg.control_rate, torque_limit=cfg.torque_limit, gain=s.gain,
                                   actuator_delay=cfg.actuator_delay)
        sweep = SweepConfig(run=run, spec=load_spec(cfg.spec_path), seed=cfg.seed)
        summary = run_sweep(sweep, cfg.samples, rdir / "sweep", workers=cfg.workers, progress=progress,
                            figures=False, batch=cfg.task_batch, executor=executor)
        rec["perturbed"] = {"success_rate": summary["success_rate"], "samples": summary["samples"],
                            "ok": summary["ok"]}
    write_json(rdir / "status.json", rec)
    return rec


def sample_records(out: Path, model: str, controller: str, samples: int) -> list[dict] | None:
    """The first ``samples`` sample records of a pair's sweep, in index order (None if it ran none)."""
    from fjr_mujoco.sweep.store import LEGACY_DIR, RECORDS_DIR, load_records
    sdir = _run_dir(out, model, controller) / "sweep"
    if not (sdir / RECORDS_DIR).is_dir() and not (sdir / LEGACY_DIR).is_dir():
        return None
    return [r for r in load_records(sdir) if r["index"] < samples]


def _error_or_inf(rec: dict) -> float:
    """max |z1| after the transient of one sample; a diverged or refused sample (or one without a window): inf."""
    m = rec.get("metrics") or {}
    v = m.get("max_abs_error")
    return float(v) if rec["status"] == "ok" and v is not None and math.isfinite(v) else math.inf


def perturbed_stats(recs: list[dict]) -> dict:
    """The samples' columns of one pair (see the module docstring) from its sample records."""
    from fjr_mujoco.stats import median, p90, wilson_interval
    n = len(recs)
    ok = [r for r in recs if r["status"] == "ok"]
    lo, hi = wilson_interval(len(ok), n, CONFIDENCE)
    err = [_error_or_inf(r) for r in recs]

    def med_ok(key):
        v = [r["metrics"][key] for r in ok if r["metrics"].get(key) is not None and math.isfinite(r["metrics"][key])]
        return float(np.median(v)) if v else None

    return {"samples": n, "successes": len(ok), "success_rate": len(ok) / n, "success_lo": lo, "success_hi": hi,
            "max_abs_error_p50": median(err), "max_abs_error_p90": p90(err),
            "rms_torque_applied_p50": med_ok("rms_torque_applied"),
            "saturation_fraction_p50": med_ok("saturation_fraction")}


def table_rows(out: Path, pairs: list[tuple[str, str]], samples: int | None = None) -> list[dict]:
    """One row per (model, controller), every number recomputed from what is saved under ``out/runs`` (see the
    module docstring)."""
    from fjr_mujoco.run import CONTROLLERS
    rows = []
    for model, controller in pairs:
        rdir = _run_dir(out, model, controller)
        rec = json.loads((rdir / "status.json").read_text())
        tl = rec.get("torque_limit")
        row = {c: None for c in COLUMNS} | {
            "model": Path(model).stem, "controller": controller,
            "model_based": CONTROLLERS[controller].model_based, "knowledge": rec.get("knowledge"),
            "gains": rec["gains"], "dt": rec.get("dt"), "control_period": rec.get("control_period"),
            "torque_limit": None if tl is None else " ".join("none" if v is None else f"{v:g}" for v in tl),
            "status": rec["status"], "note": rec.get("note", ""), "compute_us": _compute_us(rdir)}
        if (rdir / "nominal.npz").exists():
            r = Result.load(rdir / "nominal.npz")
            m = metrics(r, t_transient=rec["transient"])
            row.update(nominal_max_abs_error=m["max_abs_error"], nominal_peak_torque_applied=m["peak_torque_applied"],
                       nominal_control_energy=control_energy(r))
        recs = sample_records(out, model, controller, samples if samples is not None else 10**9)
        if recs:
            row.update(perturbed_stats(recs))
        rows.append(row)
    return rows


def check_paired(a: list[dict], b: list[dict], where: str) -> None:
    """Refuse two pairs' sample records that do not hold the same samples (indices and drawn values)."""
    if [r["index"] for r in a] != [r["index"] for r in b]:
        raise ConfigError(f"{where}: the two controllers' sweeps hold different sample indices")
    for x, y in zip(a, b, strict=True):
        if x["values"] != y["values"]:
            raise ConfigError(f"{where}: sample {x['index']} drew different values for the two controllers (not "
                              "paired)")


def pair_rows(out: Path, cfg: CompareConfig) -> list[dict]:
    """One row per model and chosen pair (A, B): the paired difference of max |z1| (see the module docstring)."""
    from fjr_mujoco.stats import paired_bootstrap
    rows = []
    for model in cfg.models:
        for a, b in cfg.chosen_pairs:
            ra = sample_records(out, model, a, cfg.samples)
            rb = sample_records(out, model, b, cfg.samples)
            row = {c: None for c in PAIR_COLUMNS} | {"model": Path(model).stem, "a": a, "b": b,
                                                     "statistic": "median of paired differences",
                                                     "confidence": CONFIDENCE}
            if ra and rb:
                check_paired(ra, rb, f"{Path(model).stem}: {a} vs {b}")
                both = [(x, y) for x, y in zip(ra, rb, strict=True) if x["status"] == "ok" and y["status"] == "ok"]
                row.update(samples=len(ra), a_ok=sum(x["status"] == "ok" for x in ra),
                           b_ok=sum(y["status"] == "ok" for y in rb), both_ok=len(both))
                if len(both) >= 2:
                    d = paired_bootstrap([_error_or_inf(x) for x, _ in both], [_error_or_inf(y) for _, y in both],
                                         statistic="median", estimand="statistic_of_differences",
                                         confidence=CONFIDENCE, n_resamples=N_RESAMPLES, seed=cfg.seed)
                    row.update(difference=d.estimate, low=d.low, high=d.high, method=d.method,
                               excludes_zero=d.excludes_zero)
            rows.append(row)
    return rows


def _compute_us(rdir: Path) -> float | None:
    """The pair's compute time [us] from its ``timing.json`` (None if it did not run)."""
    p = rdir / "timing.json"
    return json.loads(p.read_text())["compute_us"] if p.is_file() else None


def timings_csv(rows: list[dict]) -> str:
    """``timings.csv``: the wall-clock compute time of each pair (apart from the reproducible ``table.csv``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TIMING_COLUMNS)
    for r in rows:
        w.writerow([r["model"], r["controller"], "" if r["compute_us"] is None else repr(r["compute_us"])])
    return buf.getvalue()


def _fmt(v, spec: str = ".3g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return format(v, spec) if isinstance(v, float) else str(v)


def rows_csv(rows: list[dict], columns: tuple[str, ...] = COLUMNS) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r[c] is None else (repr(r[c]) if isinstance(r[c], float) else r[c]) for c in columns])
    return buf.getvalue()


_INT_COLUMNS = ("samples", "successes", "a_ok", "b_ok", "both_ok")
_TEXT_COLUMNS = ("model", "controller", "knowledge", "gains", "torque_limit", "status", "note", "a", "b", "statistic",
                 "method")


def read_rows_csv(text: str) -> list[dict]:
    """The rows of a ``table.csv`` or ``pairs.csv`` (:func:`rows_csv`'s inverse: an empty cell is None, counts are
    ints, True/False are bools, the other numbers floats, exactly: :func:`rows_csv` writes repr())."""
    out = []
    for r in csv.DictReader(io.StringIO(text)):
        row = {}
        for k, v in r.items():
            if v == "":
                row[k] = None
            elif k in _TEXT_COLUMNS:
                row[k] = v
            elif v in ("True", "False"):
                row[k] = v == "True"
            elif k in _INT_COLUMNS:
                row[k] = int(v)
            else:
                row[k] = float(v)
        out.append(row)
    return out


def _differences(rows: list[dict]) -> list[str]:
    """Sentences naming the settings that differ between the controllers of a model (dt, control period,
    rating, gains)."""
    out = []
    for model in dict.fromkeys(r["model"] for r in rows):
        sub = [r for r in rows if r["model"] == model and r["dt"] is not None]
        for key, what in (("dt", "physics step"), ("control_period", "control period"),
                          ("torque_limit", "torque rating"), ("gains", "gains")):
            vals = {r["controller"]: r[key] for r in sub}
            if len(set(map(str, vals.values()))) > 1:
                out.append(f"{model}: the {what} differs between controllers: "
                           + ", ".join(f"{c} {_fmt(v)}" for c, v in vals.items()) + ".")
    return out


def rows_markdown(rows: list[dict], cfg: CompareConfig, pairs: list[dict] | None = None) -> str:
    spec = ("`examples/specs/compare_default.toml` (the default)" if cfg.spec == DEFAULT_SPEC else f"`{cfg.spec}`")
    lines = [f"Each run {cfg.duration:g} s; metrics over t >= min(5 s, duration / 4). Control rate: "
             + (f"{cfg.control_rate:g} Hz" if cfg.control_rate is not None else "the model's default (fjr run's)")
             + "; torque limit: " + (cfg.torque_limit if isinstance(cfg.torque_limit, str)
                                     else ",".join(f"{v:g}" for v in cfg.torque_limit) + " N m")
             + (f"; actuator delay: {cfg.actuator_delay:g} s (MuJoCo's)" if cfg.actuator_delay > 0 else "")
             + ". Samples: " + (f"{cfg.samples} of {spec} (seed {cfg.seed}), the same samples for every controller "
                                "(paired)." if cfg.spec_path else "none (nominal runs only)."), "",
             "Success: the sample ran to the end without diverging (95 % Wilson interval). max abs z1: median and 90th "
             "percentile over all samples, a diverged or refused sample counted as inf. RMS u applied and saturation "
             "(fraction of control periods at the rating): medians over the successful samples. Knowledge: what the "
             "gain rule, the bounds and the law read of the (nominal) model.", ""]
    diff = _differences(rows)
    lines += (["Settings that differ: " + " ".join(diff), ""] if diff else
              ["Every controller of a model ran at the same physics step, control period, rating and gain source.",
               ""])
    lines += ["| model | controller | gains | dt [s] | control period [s] | rating [N m] | nominal | nominal max abs "
              "z1 [rad] | success | 95 % interval | median max abs z1 [rad] | p90 max abs z1 [rad] | RMS u applied "
              "[N m] | saturation | knowledge |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        status = r["status"] if r["status"] == "ok" else f"{r['status']}: {r['note']}"
        nom = r["nominal_max_abs_error"] if r["status"] == "ok" else None  # a blow-up's numbers are not tracking
        succ = "-" if r["samples"] is None else f"{r['successes']} of {r['samples']}"
        ci = "-" if r["samples"] is None else f"{r['success_lo']:.0%}-{r['success_hi']:.0%}"
        lines.append(f"| {r['model']} | {r['controller']} | {r['gains']} | {_fmt(r['dt'])} | "
                     f"{_fmt(r['control_period'])} | {_fmt(r['torque_limit'])} | {status} | {_fmt(nom)} | {succ} | "
                     f"{ci} | {_fmt(r['max_abs_error_p50'])} | {_fmt(r['max_abs_error_p90'])} | "
                     f"{_fmt(r['rms_torque_applied_p50'])} | {_fmt(r['saturation_fraction_p50'])} | "
                     f"{r['knowledge'] or '-'} |")
    if pairs:
        lines += ["", "Paired differences of max abs z1 [rad] (A - B, on the samples both survived; median of the "
                      f"paired differences, {CONFIDENCE:.0%} paired bootstrap interval, seed {cfg.seed}):", "",
                  "| model | A | B | both survived | A survived | B survived | median of A - B [rad] | interval [rad] "
                  "| method |", "|---|---|---|---|---|---|---|---|---|"]
        for p in pairs:
            iv = "-" if p["low"] is None else f"[{_fmt(p['low'])}, {_fmt(p['high'])}]"
            lines.append(f"| {p['model']} | {p['a']} | {p['b']} | {_fmt(p['both_ok'])} of {_fmt(p['samples'])} | "
                         f"{_fmt(p['a_ok'])} | {_fmt(p['b_ok'])} | {_fmt(p['difference'])} | {iv} | "
                         f"{p['method'] or '-'} |")
    return "\n".join(lines) + "\n"


def plot_compare(rows: list[dict], path: Path) -> Path:
    """Small multiples, one panel per model: max |z1| per controller (log scale; bar: nominal, v: median over the
    samples, ^: their 90th percentile); a diverged or not-run pair is a labelled marker at the bottom."""
    from fjr_mujoco.plots import _save, plt
    models = list(dict.fromkeys(r["model"] for r in rows))
    fig, axes = plt.subplots(1, len(models), figsize=(3.2 * len(models) + 1, 3.8), squeeze=False)
    for ax, model in zip(axes[0], models, strict=True):
        sub = [r for r in rows if r["model"] == model]
        x = np.arange(len(sub))
        for i, r in enumerate(sub):
            v = r["nominal_max_abs_error"]
            if r["status"] == "ok" and v is not None and math.isfinite(v):
                ax.bar(i, max(v, 1e-9), color="C0")
            else:
                ax.text(i, 0.02, "diverged" if r["status"] == "diverged" else "not run", rotation=90,
                        ha="center", va="bottom", transform=ax.get_xaxis_transform(), fontsize=8, color="C3")
            for key, marker in (("max_abs_error_p50", "v"), ("max_abs_error_p90", "^")):
                w = r[key]
                if w is not None and math.isfinite(w):
                    ax.plot(i, max(w, 1e-9), marker, color="C3", ms=6)
        ax.set_yscale("log")
        ax.set_xticks(x, [r["controller"] for r in sub], rotation=60, ha="right", fontsize=8)
        ax.set_title(model, fontsize=9)
        ax.grid(alpha=0.3, axis="y", which="both")
    axes[0][0].set_ylabel("max |z1| after the transient [rad]\n(bar: nominal; samples: v median, ^ p90)")
    fig.tight_layout()
    return _save(fig, path)


def _report(rec: dict, model: str, controller: str) -> None:
    print(f"fjr compare: {Path(model).stem} / {controller}: {rec['status']}"
          + (f" ({rec['note']})" if rec.get("note") else "")
          + (f"; {rec['perturbed']['ok']} of {rec['perturbed']['samples']} samples ran to the end"
             if "perturbed" in rec else ""), flush=True)


def run_compare(cfg: CompareConfig, out: str | Path, *, progress: bool = False) -> list[dict]:
    """Run every pair (resuming what a killed run with the same settings saved: :func:`run_pair`) and write
    table.md, table.csv, pairs.csv, timings.csv, compare.png, compare.json. The output folder is checked before any
    work."""
    from fjr_mujoco.atomic import check_dir_target
    out = Path(out)
    check_dir_target(out, what="compare output folder", files=OUTPUT_FILES)
    pairs = [(m, c) for m in cfg.models for c in cfg.controllers]
    from fjr_mujoco.sweep.runner import _make_executor
    pool = _make_executor(cfg.workers, None)[0] if cfg.spec_path is not None else None
    try:
        for m, c in pairs:
            _report(run_pair(cfg, m, c, out, progress=progress, executor=pool), m, c)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    rows = table_rows(out, pairs, cfg.samples)
    prs = pair_rows(out, cfg)
    write_text(out / "table.csv", rows_csv(rows))
    write_text(out / "pairs.csv", rows_csv(prs, PAIR_COLUMNS))
    write_text(out / "timings.csv", timings_csv(rows))
    write_text(out / "table.md", rows_markdown(rows, cfg, prs))
    plot_compare(rows, out / "compare.png")
    write_json(out / "compare.json", {"config": {**cfg.__dict__, "models": list(cfg.models),
                                                 "controllers": list(cfg.controllers),
                                                 "spec_file": cfg.spec_path,
                                                 "pairs": [list(p) for p in cfg.chosen_pairs]}})
    return rows


__all__ = ["COLUMNS", "DEFAULT_PAIR", "DEFAULT_SAMPLES", "DEFAULT_SPEC", "OUTPUT_FILES", "PAIR_COLUMNS",
           "TIMING_COLUMNS", "CompareConfig", "check_paired", "compute_cost_us", "control_energy",
           "default_spec_path", "gains_file_for", "pair_key", "pair_rows", "pair_spec", "perturbed_stats",
           "plot_compare", "read_rows_csv", "run_compare", "run_pair", "rows_csv", "rows_markdown", "sample_records",
           "table_rows", "timings_csv"]
