"""Controllers side by side (``fjr compare``): models x controllers x {nominal, perturbed}.

For every (model, controller) pair the run is built by :mod:`fjr_mujoco.run` with that controller's defaults
(each at the time step it needs: the DSC gain rule lowers dt on the arms; the others run at the model's step
unless ``dt`` is given), so the table compares what a user gets from ``fjr run MODEL --controller NAME``.

- nominal: one run on the nominal model, saved as ``runs/<model>/<controller>/nominal.npz`` with its
  ``metrics.json``;
- perturbed (with a perturbation spec): a sweep of ``samples`` samples of the spec (:mod:`fjr_mujoco.sweep`),
  saved in ``runs/<model>/<controller>/sweep/``; the table gives its success rate and the median over the
  samples that did not diverge of each metric.

A pair that cannot run is not left blank: the row says why (the time step it needs makes the run longer than
``max_steps``; the controller refused the model; the run diverged, and when). Columns: max and RMS |z1| over
t >= transient [rad], peak and RMS torque [N m], control energy (the integral of |u|^2 over the run, [N^2 m^2 s]),
the time step [s], and the controller's compute time per control step [us] (its ``compute`` + ``advance`` on the
recorded states of the nominal run, Python path, median of repeated passes). Every number in ``table.csv`` and
``table.md`` is recomputed from the saved runs by :func:`table_rows`.

The compute time is a wall-clock measurement, so it lives apart: in ``timings.csv`` (model, controller,
compute_us) and each pair's ``runs/<model>/<controller>/timing.json``, never in ``table.csv`` or ``status.json``,
which are byte-identical between runs of the same command (an interrupted and rerun compare included), as a sweep's
``table.csv`` is; ``table.md``, the table for reading, leaves it out too, so both are byte-reproducible.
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
from fjr_mujoco.errors import FjrError
from fjr_mujoco.result import Result, metrics, write_json, write_text

COLUMNS = ("model", "controller", "model_based", "status", "dt", "max_abs_error", "rms_error", "peak_torque",
           "rms_torque", "control_energy", "perturbed_success_rate", "perturbed_samples",
           "perturbed_max_abs_error_p50", "perturbed_max_abs_error_max", "perturbed_rms_error_p50",
           "perturbed_peak_torque_p50", "note")
#: Columns of ``timings.csv`` (wall-clock measurements, kept out of ``table.csv``)
TIMING_COLUMNS = ("model", "controller", "compute_us")
#: Files run_compare writes in its output folder (checked before any work)
OUTPUT_FILES = ("table.csv", "table.md", "timings.csv", "compare.png", "compare.json")


@dataclass(frozen=True)
class CompareConfig:
    models: tuple[str, ...]
    controllers: tuple[str, ...]
    duration: float = 10.0
    spec: str | None = None  # perturbation spec file (TOML)
    samples: int = 8
    seed: int = 0
    max_steps: float = 2e7
    workers: int | None = None
    control_rate: float | None = None  # [Hz] every run's (fjr_mujoco.run.RunSpec.control_rate; None: its default)
    torque_limit: str | tuple[float, ...] = "rated"  # fjr_mujoco.run.RunSpec.torque_limit

    def __post_init__(self):
        from fjr_mujoco.sweep.runner import check_seed
        check_seed(self.seed)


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


def run_pair(cfg: CompareConfig, model: str, controller: str, out: Path, *, progress: bool = False) -> dict:
    """Run one (model, controller) pair into ``out/runs/...``; returns its status record (also saved there)."""
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    rdir = _run_dir(out, model, controller)
    rdir.mkdir(parents=True, exist_ok=True)
    for stale in ("nominal.npz", "timing.json"):  # a previous run's, which this one may not replace
        (rdir / stale).unlink(missing_ok=True)
    rec: dict = {"model": model, "controller": controller}
    try:
        plan = plan_run(RunSpec(model=model, controller=controller, duration=cfg.duration, max_steps=math.inf,
                                control_rate=cfg.control_rate, torque_limit=cfg.torque_limit))
    except FjrError as exc:
        rec.update(status="not run", note=f"refused: {' '.join(str(exc).split())}")
        write_json(rdir / "status.json", rec)
        return rec
    rec["dt"] = plan.dt
    rec["transient"] = plan.transient
    if plan.steps > cfg.max_steps:
        rec.update(status="not run", note=f"needs dt = {plan.dt:.3g} s: {plan.steps:.3g} steps for "
                                          f"{cfg.duration:g} s (over the budget of {cfg.max_steps:.3g} steps)")
        write_json(rdir / "status.json", rec)
        return rec
    run = build_run(plan)
    r = run.simulate(meta={"compare": {"model": model, "controller": controller}})
    r.save(rdir / "nominal.npz")
    write_json(rdir / "timing.json", {"compute_us": compute_cost_us(run, r)})  # wall clock: not in status.json
    if r.diverged:
        dv = r.divergence
        rec.update(status="diverged", note=f"diverged at t = {dv['time']:.4g} s ({dv['signal']}, {dv['reason']})")
    elif r.interrupted:
        raise KeyboardInterrupt
    else:
        rec.update(status="ok", note="")
    if cfg.spec is not None and rec["status"] == "ok":
        from fjr_mujoco.sweep import SweepConfig, load_spec, run_sweep
        s = plan.spec
        sweep = SweepConfig(model=model, spec=load_spec(cfg.spec), seed=cfg.seed, controller=controller,
                            duration=cfg.duration, initial=plan.initial, transient=plan.transient,
                            gains=s.gains, dsc_law=plan.dsc_options.law if plan.dsc_options else None,
                            control_rate=cfg.control_rate, torque_limit=cfg.torque_limit)
        summary = run_sweep(sweep, cfg.samples, rdir / "sweep", workers=cfg.workers, progress=progress,
                            figures=False)
        rec["perturbed"] = {"success_rate": summary["success_rate"], "samples": summary["samples"]}
    write_json(rdir / "status.json", rec)
    return rec


def table_rows(out: Path, pairs: list[tuple[str, str]]) -> list[dict]:
    """One row per pair, every number recomputed from what is saved under ``out/runs`` (see the module docstring)."""
    rows = []
    for model, controller in pairs:
        rdir = _run_dir(out, model, controller)
        rec = json.loads((rdir / "status.json").read_text())
        from fjr_mujoco.run import CONTROLLERS
        row = {c: None for c in COLUMNS} | {"model": Path(model).stem, "controller": controller,
                                              "model_based": CONTROLLERS[controller].model_based,
                                              "status": rec["status"], "note": rec.get("note", ""),
                                              "dt": rec.get("dt"), "compute_us": _compute_us(rdir)}
        if (rdir / "nominal.npz").exists():
            r = Result.load(rdir / "nominal.npz")
            m = metrics(r, t_transient=rec["transient"])
            row.update(max_abs_error=m["max_abs_error"], rms_error=m["rms_error"], peak_torque=m["peak_torque"],
                       rms_torque=m["rms_torque"], control_energy=control_energy(r))
        sdir = rdir / "sweep" / "samples"
        if sdir.is_dir():
            recs = [json.loads(p.read_text()) for p in sorted(sdir.glob("[0-9]*.json"))]
            ok = [x["metrics"] for x in recs if x["status"] == "ok"]

            def med(key, recs_ok=ok):
                v = [x[key] for x in recs_ok if x.get(key) is not None and math.isfinite(x[key])]
                return float(np.median(v)) if v else None

            row.update(perturbed_samples=len(recs), perturbed_success_rate=len(ok) / len(recs) if recs else None,
                       perturbed_max_abs_error_p50=med("max_abs_error"), perturbed_rms_error_p50=med("rms_error"),
                       perturbed_peak_torque_p50=med("peak_torque"),
                       perturbed_max_abs_error_max=max((x["max_abs_error"] for x in ok
                                                        if x.get("max_abs_error") is not None), default=None))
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
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec) if isinstance(v, float) else str(v)


def rows_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow(["" if r[c] is None else (repr(r[c]) if isinstance(r[c], float) else r[c]) for c in COLUMNS])
    return buf.getvalue()


def rows_markdown(rows: list[dict], cfg: CompareConfig) -> str:
    lines = [f"Each run {cfg.duration:g} s, the controller's defaults (`fjr run MODEL --controller NAME`); metrics "
             "over t >= min(5 s, duration / 4). Perturbed: "
             + (f"{cfg.samples} samples of `{cfg.spec}` (seed {cfg.seed}); median over the samples that did not "
                "diverge." if cfg.spec else "no perturbation spec given."), "",
             "Model-based controllers (yes) use the nominal model (Pinocchio M, C, g; K, J, B from the MJCF) and keep "
             "it under the perturbed plants; the adaptive ones (no) never see M, C, h.", "",
             "| model | controller | model-based | dt [s] | max abs z1 [rad] | RMS z1 [rad] | peak abs u [N m] | "
             "RMS u [N m] | "
             "energy [N^2 m^2 s] | perturbed: success | perturbed: median max abs z1 [rad] | "
             "status |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        status = "ok" if r["status"] == "ok" else f"{r['status']}: {r['note']}"
        if r["status"] != "ok":  # a diverged run's numbers are those of its blow-up, not of tracking: not shown
            r = {**r, **dict.fromkeys(("max_abs_error", "rms_error", "peak_torque", "rms_torque", "control_energy"))}
        succ = "-" if r["perturbed_success_rate"] is None else \
            f"{r['perturbed_success_rate']:.0%} of {r['perturbed_samples']}"
        based = "yes" if r["model_based"] else "no"
        lines.append(f"| {r['model']} | {r['controller']} | {based} | {_fmt(r['dt'])} | {_fmt(r['max_abs_error'])} | "
                     f"{_fmt(r['rms_error'])} | {_fmt(r['peak_torque'])} | {_fmt(r['rms_torque'])} | "
                     f"{_fmt(r['control_energy'])} | {succ} | "
                     f"{_fmt(r['perturbed_max_abs_error_p50'])} | {status} |")
    return "\n".join(lines) + "\n"


def plot_compare(rows: list[dict], path: Path) -> Path:
    """Small multiples, one panel per model: max |z1| per controller (log scale); a diverged or not-run pair is a
    labelled marker at the bottom instead of a bar."""
    from fjr_mujoco.plots import _save, plt
    models = list(dict.fromkeys(r["model"] for r in rows))
    fig, axes = plt.subplots(1, len(models), figsize=(3.2 * len(models) + 1, 3.8), squeeze=False)
    for ax, model in zip(axes[0], models, strict=True):
        sub = [r for r in rows if r["model"] == model]
        x = np.arange(len(sub))
        for i, r in enumerate(sub):
            v = r["max_abs_error"]
            if r["status"] == "ok" and v is not None and math.isfinite(v):
                ax.bar(i, max(v, 1e-9), color="C0")
                if r["perturbed_max_abs_error_p50"] is not None:
                    ax.plot(i, max(r["perturbed_max_abs_error_p50"], 1e-9), "v", color="C3", ms=7)
            else:
                ax.text(i, 0.02, "diverged" if r["status"] == "diverged" else "not run", rotation=90,
                        ha="center", va="bottom", transform=ax.get_xaxis_transform(), fontsize=8, color="C3")
        ax.set_yscale("log")
        ax.set_xticks(x, [r["controller"] for r in sub], rotation=60, ha="right", fontsize=8)
        ax.set_title(model, fontsize=9)
        ax.grid(alpha=0.3, axis="y", which="both")
    axes[0][0].set_ylabel("max |z1| after the transient [rad]\n(bar: nominal, v: perturbed median)")
    fig.tight_layout()
    return _save(fig, path)


def run_compare(cfg: CompareConfig, out: str | Path, *, progress: bool = False) -> list[dict]:
    """Run every pair (resuming nothing: each pair is rerun; their sweeps resume) and write table.md, table.csv,
    timings.csv, compare.png. The output folder is checked before any work."""
    from fjr_mujoco.atomic import check_dir_target
    out = Path(out)
    check_dir_target(out, what="compare output folder", files=OUTPUT_FILES)
    pairs = [(m, c) for m in cfg.models for c in cfg.controllers]
    for m, c in pairs:
        rec = run_pair(cfg, m, c, out, progress=progress)
        print(f"fjr compare: {Path(m).stem} / {c}: {rec['status']}" + (f" ({rec['note']})" if rec.get("note") else ""),
              flush=True)
    rows = table_rows(out, pairs)
    write_text(out / "table.csv", rows_csv(rows))
    write_text(out / "timings.csv", timings_csv(rows))
    write_text(out / "table.md", rows_markdown(rows, cfg))
    plot_compare(rows, out / "compare.png")
    write_json(out / "compare.json", {"config": {**cfg.__dict__, "models": list(cfg.models),
                                                 "controllers": list(cfg.controllers)}})
    return rows


__all__ = ["COLUMNS", "OUTPUT_FILES", "TIMING_COLUMNS", "CompareConfig", "compute_cost_us", "control_energy",
           "plot_compare", "run_compare", "run_pair", "rows_csv", "rows_markdown", "table_rows", "timings_csv"]
