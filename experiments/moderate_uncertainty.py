"""Monte Carlo under examples/specs/moderate_uncertainty.toml on every shipped model, at the default rate and rating.

Each (model, controller) is one sweep of the sweep API (``fjr_mujoco.sweep.run_sweep``, as ``fjr sweep SPEC --model
MODEL --controller C --samples 50 --duration 4`` runs it): SAMPLES samples, seed 0, the run builder's defaults (the
model's control rate, else 1 kHz on an arm, every step on the single link; the motors' rating; initial state,
reference, soft start and metrics window as ``fjr run``), DURATION s per sample (the spec sets none; ``fjr sweep``'s
own default is 20 s). Controllers: the default adaptive one (dsc, default real-drive elements) and PD + gravity for
reference. The spec is the single-link one: on an arm it perturbs joint 1's drive and link, the payload on the last
link, and adds noise and quantisation to joint 1's link angle only (its keys name ``joint1``).

Reported: bounded = not diverged among the valid samples (a sample whose values the model refuses is "invalid"),
with its 95 % Wilson interval (fjr_mujoco.stats.wilson_interval); median and p90 of max |z1| after the transient
over the valid samples, a diverged one counted as inf (fjr_mujoco.stats.median / p90).

Writes docs/results/moderate_uncertainty.md and the sweeps under OUT/<model>_<controller>/ (resumable).

Usage: python experiments/moderate_uncertainty.py [--models M ...] [--controllers C ...] [--samples N] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import sys
import time
from pathlib import Path

from _pages import commit, reading_section

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "specs" / "moderate_uncertainty.toml"
MODELS = ("two_link_planar", "two_link_paper", "three_link", "single_link", "panda_flex")
CONTROLLERS = ("dsc", "pd_gravity")
#: a controller name with this suffix: the same controller with the DSC rule's own link bandwidth and bias rate for
#: the control period (knobs "rule"), instead of the default "auto" (the nominal-model search shipped for the arm's
#: default run in examples/designs/, fjr_mujoco/rule_search.py), e.g. "dsc+rule"
RULE = "+rule"
SAMPLES = 50
SEED = 0
DURATION = 4.0        # [s] per sample
TARGET = 0.95         # issue 22: >= 95 % of the samples bounded on every arm (the default adaptive controller)
#: [rad] issue 22's nominal tracking targets at 1 kHz (the single link has none): the "tracking" column counts the
#: samples that stay within them, since a rated drive keeps a failing loop bounded (MuJoCo clamps the torque)
TRACK = {"panda_flex": 0.01, "two_link_planar": 0.005, "two_link_paper": 0.005, "three_link": 0.005}
WORKERS = 1           # local worker processes (the machine is shared)
BATCH = 16            # samples stepped together by mujoco.batch where they compile


def one(model: str, controller: str, samples: int, out: Path, fresh: bool) -> dict:
    """One sweep; its records summarised (bounded fraction, Wilson interval, median / p90 of max |z1|)."""
    from fjr_mujoco import stats
    from fjr_mujoco.cli.common import load_study_spec
    from fjr_mujoco.errors import FjrError
    from fjr_mujoco.run import RunSpec
    from fjr_mujoco.sweep import SweepConfig, run_sweep
    from fjr_mujoco.sweep.store import load_records

    row: dict = {"model": model, "controller": controller, "samples": samples}
    folder = out / f"{model}_{controller}"
    if fresh and folder.exists():
        shutil.rmtree(folder)
    try:
        run = RunSpec.from_options(model, controller=controller.removesuffix(RULE), duration=DURATION,
                                   **({"knobs": "rule"} if controller.endswith(RULE) else {}))
        cfg = SweepConfig(run=run, spec=load_study_spec(str(SPEC)), seed=SEED)
        run_sweep(cfg, samples, folder, workers=WORKERS, progress=False, figures=False, batch=BATCH)
    except FjrError as exc:
        return {**row, "status": "refused", "why": f"{type(exc).__name__}: {exc}"}
    recs = load_records(folder)
    valid = [r for r in recs if r["status"] != "invalid"]
    bounded = sum(r["status"] == "ok" for r in valid)
    err = [r["metrics"]["max_abs_error"] if r["status"] == "ok" else math.inf for r in valid]
    track = TRACK.get(model)
    row["tracking"] = None if track is None else sum(e <= track for e in err)
    row["wall_s"] = sum(float(r.get("wall_time_s") or 0.0) for r in recs)  # the samples' own, kept on resume
    row.update(status="ok", valid=len(valid), invalid=len(recs) - len(valid), bounded=bounded,
               diverged=len(valid) - bounded)
    if valid:
        lo, hi = stats.wilson_interval(bounded, len(valid))
        row.update(fraction=bounded / len(valid), wilson=(lo, hi), median=stats.median(err), p90=stats.p90(err))
        first = next((r for r in valid if r["status"] == "diverged"), None)
        if first is not None:
            dv = (first["metrics"] or {}).get("divergence") or {}
            row["first_divergence"] = (f"sample {first['index']}: t = {dv.get('time', float('nan')):.3g} s, "
                                       f"{dv.get('signal')}: {dv.get('reason')}")
        rec0 = valid[0]["metrics"]
        row["torque_limit"] = rec0.get("torque_limit")
        row["peak_u_p50"] = stats.median([r["metrics"]["peak_torque"] for r in valid if r["status"] == "ok"] or
                                         [math.nan]) if bounded else None
        row["saturation_max"] = max((r["metrics"].get("saturation_fraction") or 0.0) for r in valid
                                    if r["status"] == "ok") if bounded else None
    if row["invalid"]:
        row["invalid_example"] = next(r["error"] for r in recs if r["status"] == "invalid")
    return row


def sensing_check(model: str) -> list[dict]:
    """The nominal plant under dsc with each of the spec's non-ideal sensing entries alone and together (no
    parameter perturbation, the sweep's sample-0 noise stream): what the sensing does by itself."""
    import numpy as np

    from fjr_mujoco.cli.common import load_study_spec
    from fjr_mujoco.controllers.nonideal import NonIdeal
    from fjr_mujoco.result import metrics
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    from fjr_mujoco.sweep.spec import resolve, sample

    plan = plan_run(RunSpec.from_options(model=model, duration=DURATION, backend="compiled"))
    values = sample(resolve(load_study_spec(str(SPEC)), plan.robot, plan.gains, "dsc"), SEED, 0)
    ni = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("nonideal.")}
    rows = []
    for label, kw in [("none", {}), *((k, {k: v}) for k, v in ni.items()), ("all", ni)]:
        r = build_run(plan, nonideal=NonIdeal(**kw), rng=np.random.default_rng([SEED, 0, 1])).simulate()
        m = metrics(r, t_transient=plan.transient)
        rows.append({"model": model, "sensing": label, "max_abs_z1": m["max_abs_error"], "diverged": r.diverged,
                     "saturation": m["saturation_fraction"], "peak_u": m["peak_torque"]})
    return rows


def sensing_table(rows: list[dict]) -> list[str]:
    out = ["## The sensing alone", "",
           "The nominal plant (no parameter perturbation) under dsc with the spec's non-ideal sensing entries one at "
           "a time and together (sample 0's noise stream), at the same rate, rating and duration:", "",
           "| model | sensing | max \\|z1\\| [rad] | saturated | peak commanded \\|u\\| [N m] | diverged |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['model']} | {r['sensing']} | {_fmt(r['max_abs_z1'])} | {_fmt(100 * r['saturation'])} % | "
                   f"{_fmt(r['peak_u'])} | {'yes' if r['diverged'] else 'no'} |")
    return out + [""]


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return format(v, spec)


def page(rows: list[dict], stamp: str, command: str, md: Path, sensing: list[dict]) -> str:
    out = ["# Moderate uncertainty at the real rates and ratings (issue 22)", "",
           f"Written by `{command}` at commit `{stamp}`, on this machine's CPU (2 cores shared with other jobs, one "
           f"worker: {sum(r.get('wall_s', 0.0) for r in rows):.0f} s of samples' wall time in all, the first sample of "
           "each sweep compiling its law, an upper bound). Each row is one sweep of "
           f"`{SPEC.relative_to(ROOT)}` through the sweep API (as `fjr sweep SPEC --model MODEL --controller C "
           f"--samples {rows[0]['samples']} --duration {DURATION:g}` runs it): seed {SEED}, {DURATION:g} s per "
           "sample (the spec sets no duration), the run builder's defaults: the model's control rate (panda_flex "
           "1 kHz, published), else 1 kHz on an arm, every physics step on the single link (the paper's setting); "
           "the motors' rating enforced by MuJoCo (the single link has none); the default reference, soft start "
           "and metrics window (t >= 1 s).", "",
           "The spec is the single-link one (its keys name `joint1`): on an arm it perturbs joint 1's stiffness, "
           "rotor inertia, motor damping (+-20 %), link mass (0.8-1.2), link damping and a cos q1 disturbance, a "
           "0-0.1 kg payload on the last link, and noise / quantisation 1e-4 rad on joint 1's link angle only. "
           "The other joints run at their nominal values: a mild test of the arms.", "",
           f"Bounded: not diverged, among the valid samples, with its 95 % Wilson interval; target >= "
           f"{100 * TARGET:g} % for the default adaptive controller (dsc). Median and p90 of max |z1| after the "
           "transient [rad] over the valid samples, a diverged sample counted as inf. Peak |u|: median over the "
           "bounded samples of the peak commanded torque [N m]; saturated: the largest fraction of control "
           "periods at the rating among the bounded samples; tracking: the samples whose max |z1| after the transient "
           "is within issue 22's nominal target (panda_flex 0.01 rad, the other arms 0.005 rad; a rated drive keeps "
           "a failing loop bounded, so bounded alone says little).", "",
           "| model | controller | bounded | 95 % Wilson | median max \\|z1\\| | p90 max \\|z1\\| | median peak "
           "\\|u\\| [N m] | max saturated | tracking | invalid | samples' wall [s] | target met |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for r in rows:
        if r["status"] != "ok":
            out.append(f"| {r['model']} | {r['controller']} | refused: {r['why']} | | | | | | | | | no |")
            continue
        lo, hi = r.get("wilson", (math.nan, math.nan))
        met = "-" if r["controller"] != "dsc" else ("yes" if r.get("fraction", 0) >= TARGET else "no")
        sat = r.get("saturation_max")
        trk = "-" if r.get("tracking") is None else f"{r['tracking']}/{r['valid']}"
        out.append(f"| {r['model']} | {r['controller']} | {r['bounded']}/{r['valid']} ({_fmt(100 * r['fraction'])} "
                   f"%) | [{_fmt(100 * lo)}, {_fmt(100 * hi)}] % | {_fmt(r.get('median'))} | {_fmt(r.get('p90'))} "
                   f"| {_fmt(r.get('peak_u_p50'))} | {_fmt(100 * sat if sat is not None else None)} % | "
                   f"{trk} | "
                   f"{r['invalid']} | {_fmt(r['wall_s'], '.0f')} | {met} |")
        if r.get("first_divergence"):
            notes.append(f"- {r['model']} {r['controller']}: first diverged {r['first_divergence']}")
        if r.get("invalid_example"):
            notes.append(f"- {r['model']} {r['controller']}: invalid, e.g. {r['invalid_example']}")
    out += [""] + (["Notes:", ""] + notes + [""] if notes else [])
    out += (sensing_table(sensing) if sensing else []) + reading_section(md)
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    ap.add_argument("--samples", type=int, default=SAMPLES)
    ap.add_argument("--out", default="out/moderate_uncertainty", help="folder of the sweeps (resumable)")
    ap.add_argument("--no-sensing", action="store_true", help="skip the sensing-alone runs (one per entry)")
    ap.add_argument("--fresh", action="store_true", help="delete earlier sweeps in OUT first")
    ap.add_argument("--docs", default=str(ROOT / "docs"), help="docs folder (the page goes to results/ under it)")
    a = ap.parse_args()
    from fjr_mujoco.atomic import write_text
    stamp = commit()
    command = "python " + " ".join(shlex.quote(x) for x in ["experiments/moderate_uncertainty.py", *sys.argv[1:]])
    md = Path(a.docs) / "results" / "moderate_uncertainty.md"
    t0 = time.perf_counter()
    rows: list[dict] = []
    sensing: list[dict] = []
    for model in a.models:
        if not a.no_sensing and "dsc" in a.controllers:
            sensing += sensing_check(model)
        for controller in a.controllers:
            rows.append(one(model, controller, a.samples, Path(a.out), a.fresh))
            print(json.dumps(rows[-1], default=str), flush=True)
            write_text(md, page(rows, stamp, command, md, sensing))  # after each sweep: partial pages
    wall = time.perf_counter() - t0
    print(f"wrote {md} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    from fjr_mujoco.errors import run_script
    sys.exit(run_script(main, "moderate_uncertainty"))
