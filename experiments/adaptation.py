"""An adaptation ablation (issue 23, part 3): ``dsc`` against ``dsc_nonadaptive`` on the same perturbed plants.

Both controllers come from the same plan (:func:`fjr_mujoco.run.plan_run`: the same gain rule, bounds and DSC
options; the script checks that their gains and options agree field by field, except that ``dsc_nonadaptive``
ignores gamma and sigma) and start from the same deliberately low theta-hat(0) (the rule's value times
THETA0_FACTORS). ``dsc`` runs at gamma = the rule's value times GAMMA_FACTORS. The only difference between a pair of
runs on seed i is then whether theta-hat moves.

Settings: every model of MODELS at its default control rate (RunSpec default: the model's, else 1 kHz), with the
torque limits of LIMITS (the rating first; "none" only where the rated run does not track at all, labelled), and
the DSC drive terms "spring_bias" (the default on a real drive: it adds a per-joint deflection estimate b-hat
that adapts in BOTH controllers) and "none" (the scalar theta-hat alone).

Uncertainty, per seed i (drawn from ``default_rng([SEED, i])`` by :func:`fjr_mujoco.sweep.spec.sample`): the
spring stiffness K of every joint nominal * U(0.8, 1.2), and a payload on the last link of U(0, 0.5) times its
mass. The plant is built with :func:`fjr_mujoco.perturb.apply_changes` and :func:`fjr_mujoco.run.build_run`
(``plant=``); the controller never sees it. Runs are stepped together with
:func:`fjr_mujoco.compiled.batch.simulate_batch` (bit-identical to lone compiled runs).

Per setting: the paired difference of max |z1| after the metrics window start (dsc minus dsc_nonadaptive; the
median of the per-seed differences, with a BCa bootstrap 95 % interval, :func:`fjr_mujoco.stats.paired_bootstrap`)
on the seeds both runs survived; counts of bounded runs (not diverged) and of tracking runs (bounded and max |z1|
<= TRACK_TOL) with Wilson 95 % intervals; the median final change of theta-hat in %. Writes OUT/records/*.json
(one per setting and controller; a rerun reuses them), docs/results/adaptation.md and
docs/figures/adaptation_theta_<model>.png (theta-hat(t) of the first seeds).

Usage: python experiments/adaptation.py [--seeds 50] [--models two_link_paper,panda_flex] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from dataclasses import asdict, fields, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fjr_mujoco.errors import ConfigError, run_script  # noqa: E402
from fjr_mujoco.result import metrics, write_json, write_text  # noqa: E402
from fjr_mujoco.run import RunSpec, build_run, plan_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("two_link_paper", "panda_flex")
DURATION = {"two_link_paper": 20.0, "two_link_planar": 20.0, "panda_flex": 4.0}  # [s] simulated per run
LIMITS = {"two_link_paper": ("rated", "none")}  # torque limits per model (default: the rating only)
DRIVES = ("spring_bias", "none")
GAMMA_FACTORS = (1.0, 10.0, 100.0, 1000.0)  # gamma = the rule's gamma times these (dsc only)
THETA0_FACTORS = (0.1, 0.01)  # theta-hat(0) = the rule's theta_hat0 times these (both controllers)
THETA0_FOR = {"panda_flex": (0.1,)}  # fewer theta-hat(0) on the costly model (100 physics steps a period)
TRACK_TOL = 0.05  # [rad] a bounded run "tracks" when max |z1| after the window start is at most this
SEED = 0
STIFFNESS_RANGE = 0.2  # K * U(1 - r, 1 + r) on every joint
PAYLOAD_MAX = 0.5  # payload mass U(0, this) * the last link's mass
PLOT_SEEDS = 3  # theta-hat(t) of this many seeds per gamma in the figures
CONFIDENCE = 0.95


def uncertainty(robot):
    """The resolved perturbation spec on ``robot`` (fjr_mujoco.sweep.spec: '*' on every joint, 'of' scaling)."""
    from fjr_mujoco.sweep.spec import parse_spec, resolve
    raw = {"description": f"K +-{STIFFNESS_RANGE:.0%} on every joint, payload U(0, {PAYLOAD_MAX}) x last link mass",
           "parameters": {"*": {"stiffness": {"dist": "uniform_rel", "range": STIFFNESS_RANGE}},
                          "payload": {"mass": {"dist": "uniform", "low": 0.0, "high": PAYLOAD_MAX,
                                               "of": "link_mass"}}}}
    return resolve(parse_spec(raw, "experiments/adaptation.py"), robot)


def base_spec(model: str, limit: str, drive: str) -> RunSpec:
    return RunSpec.from_options(model=model, duration=DURATION.get(model, 20.0), torque_limit=limit, drive_terms=drive)


def check_identical(pa, pn) -> list[str]:
    """Differences between the plans of dsc (pa) and dsc_nonadaptive (pn) other than gamma/sigma (must be none)."""
    diffs = []
    for f in fields(pa.gains):
        if f.name in ("gamma", "sigma"):
            continue
        if getattr(pa.gains, f.name) != getattr(pn.gains, f.name):
            diffs.append(f"gain {f.name}: {getattr(pa.gains, f.name)} vs {getattr(pn.gains, f.name)}")
    if asdict(pa.dsc_options) != asdict(pn.dsc_options):
        diffs.append("dsc options differ")
    for k in ("dt", "control_every", "initial", "transient", "steps", "record_every"):
        if getattr(pa, k) != getattr(pn, k):
            diffs.append(f"{k}: {getattr(pa, k)} vs {getattr(pn, k)}")
    return diffs


def _plan(spec: RunSpec):
    """plan_run(spec) with spec.gain applied to the plan of spec without it (the bound design and the rule run once
    per controller and setting, not once per gain value; run.build_sample applies a sample's gains the same way)."""
    from fjr_mujoco.run import apply_overrides
    plan = plan_run(replace(spec, gain=()))
    return replace(plan, spec=spec, gains=apply_overrides(plan.gains, dict(spec.gain), spec.controller))


def run_setting(spec: RunSpec, seeds: int, cache: Path) -> dict:
    """Simulate ``seeds`` perturbed plants under ``spec`` (one batch); the per-seed records (cached in ``cache``)."""
    if cache.is_file():
        rec = json.loads(cache.read_text())
        if rec["seeds"] == seeds:
            return rec
    from fjr_mujoco.compiled.batch import simulate_batch
    from fjr_mujoco.perturb import apply_changes
    from fjr_mujoco.sweep.spec import sample
    plan = _plan(spec)
    unc = uncertainty(plan.robot)
    values = [sample(unc, SEED, i) for i in range(seeds)]
    runs = [build_run(plan, plant=apply_changes(plan.robot, v)) for v in values]
    t0 = time.perf_counter()
    results = simulate_batch([r.robot for r in runs], [r.controller for r in runs], plan.reference,
                             duration=spec.duration, initial=plan.initial, control_every=plan.control_every,
                             record_every=plan.record_every, nthread=0)
    wall = time.perf_counter() - t0
    out = {"seeds": seeds, "wall_s": wall, "gamma": plan.gains.gamma, "theta_hat0": plan.gains.theta_hat0,
           "transient": plan.transient, "samples": []}
    for i, (v, r) in enumerate(zip(values, results, strict=True)):
        m = metrics(r, t_transient=plan.transient)
        th = np.asarray(r["theta_hat"], dtype=float)
        s = {"values": v, "diverged": bool(r.diverged), "max_abs_error": m["max_abs_error"],
             "theta_hat0": float(th[0]), "theta_hat_final": float(th[-1]),
             "saturation_fraction": m["saturation_fraction"]}
        if i < PLOT_SEEDS:
            step = max(1, th.size // 400)
            s["t"] = r.time[::step].tolist()
            s["theta_hat"] = th[::step].tolist()
        out["samples"].append(s)
    write_json(cache, out)
    return out


def _err(s: dict) -> float:
    v = s["max_abs_error"]
    return float(v) if (not s["diverged"] and v is not None and math.isfinite(v)) else math.inf


def summarise(a: dict, b: dict) -> dict:
    """One row: dsc (a) against dsc_nonadaptive (b) on the same seeds."""
    from fjr_mujoco.stats import paired_bootstrap, wilson_interval
    n = len(a["samples"])
    ea = np.array([_err(s) for s in a["samples"]])
    eb = np.array([_err(s) for s in b["samples"]])
    for sa, sb in zip(a["samples"], b["samples"], strict=True):
        if sa["values"] != sb["values"]:
            raise ConfigError("unpaired samples: the two controllers saw different plants")
    row: dict = {"n": n}
    for tag, e in (("a", ea), ("b", eb)):
        bounded = int(np.sum(np.isfinite(e)))
        track = int(np.sum(e <= TRACK_TOL))
        row[f"{tag}_bounded"], row[f"{tag}_bounded_ci"] = bounded, wilson_interval(bounded, n, CONFIDENCE)
        row[f"{tag}_track"], row[f"{tag}_track_ci"] = track, wilson_interval(track, n, CONFIDENCE)
        row[f"{tag}_median"] = float(np.median(e))
    both = np.isfinite(ea) & np.isfinite(eb)
    row["both"] = int(np.sum(both))
    if row["both"] >= 2:
        d = paired_bootstrap(ea[both], eb[both], statistic="median", estimand="statistic_of_differences",
                             confidence=CONFIDENCE, seed=SEED)
        row["diff"] = d.as_dict()
        row["rel_median_pct"] = float(np.median((ea[both] - eb[both]) / eb[both]) * 100)
        row["b_median_both"] = float(np.median(eb[both]))
    else:
        row["diff"] = None
    ch = [(s["theta_hat_final"] / s["theta_hat0"] - 1) * 100 for s in a["samples"]
          if not s["diverged"] and s["theta_hat0"] > 0]
    row["theta_change_pct"] = float(np.median(ch)) if ch else None
    row["theta_change_range"] = (float(np.min(ch)), float(np.max(ch))) if ch else None
    return row


def _ci(ci) -> str:
    return f"[{100 * ci[0]:.0f}, {100 * ci[1]:.0f}] %"


def plot_theta(model: str, panels: list[tuple[str, dict]], path: Path) -> None:
    """theta-hat(t) of the first PLOT_SEEDS seeds, one panel per setting, one colour per gamma factor."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
    for ax, (title, by_gamma) in zip(axes[0], panels, strict=True):
        for k, (gf, rec) in enumerate(sorted(by_gamma.items())):
            for j, s in enumerate(rec["samples"][:PLOT_SEEDS]):
                if "t" in s:
                    ax.plot(s["t"], np.asarray(s["theta_hat"]) / s["theta_hat0"], color=f"C{k}", lw=1,
                            label=f"gamma x {gf:g}" if j == 0 else None)
        ax.axhline(1.0, color="k", lw=0.8, ls="--", label="dsc_nonadaptive (frozen)")
        ax.set_yscale("log")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("theta-hat(t) / theta-hat(0)")
        ax.set_title(title, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{model}: theta-hat of dsc, seeds 0-{PLOT_SEEDS - 1}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=50, help="paired seeds per setting (default 50)")
    p.add_argument("--models", default=",".join(MODELS), help=f"comma-separated models (default {','.join(MODELS)})")
    p.add_argument("--seeds-for", action="append", default=[], metavar="MODEL=N",
                   help="fewer (or more) seeds on one model, e.g. panda_flex=20")
    p.add_argument("--drives-for", action="append", default=[], metavar="MODEL=D[,D]",
                   help="only these drive terms on one model (compute), e.g. panda_flex=spring_bias")
    p.add_argument("--search", action="store_true",
                   help="rated settings at the DSC rule's link bandwidth and bias rate chosen by the nominal-model "
                        "search (fjr_mujoco/rule_search.py; use its own --out: the records are keyed by setting)")
    p.add_argument("--out", default="out/adaptation", help="folder of the cached records (default out/adaptation)")
    p.add_argument("--page", default=str(ROOT / "docs/results/adaptation.md"), help="the results page to write")
    a = p.parse_args(argv)
    out = Path(a.out)
    per_model = {k: int(v) for k, v in (x.split("=") for x in a.seeds_for)}
    drives_for = {k: tuple(v.split(",")) for k, v in (x.split("=") for x in a.drives_for)}
    models = [m for m in a.models.split(",") if m]
    t_start = time.perf_counter()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    lines: list[str] = []
    verdict: list[str] = []
    walls: dict[str, float] = {}
    for model in models:
        seeds = per_model.get(model, a.seeds)
        t_model = time.perf_counter()
        panels = []
        lines += [f"## {model}", ""]
        for limit in LIMITS.get(model, ("rated",)):
            for drive in drives_for.get(model, DRIVES):
                spec0 = base_spec(model, limit, drive)
                searched = ""
                if a.search and limit == "rated":  # the DSC rule's knobs from the nominal-model search (both laws)
                    from fjr_mujoco.rule_search import search
                    found = search(spec0)
                    spec0 = found.spec
                    searched = (f" The rule's link bandwidth and bias rate from the nominal-model search "
                                f"(`--link-bandwidth search`): {found.summary().split(';')[0]}.")
                pa = plan_run(spec0)
                pn = plan_run(replace(spec0, controller="dsc_nonadaptive"))
                diffs = check_identical(pa, pn)
                if diffs:
                    raise ConfigError(f"{model}: dsc and dsc_nonadaptive plans differ: {'; '.join(diffs)}")
                g0, th0 = pa.gains.gamma, pa.gains.theta_hat0
                lim = "rated " + "/".join(f"{v:g}" for v in pa.robot.torque_limit) + " N m" if limit == "rated" \
                    else "no torque limit (departure: the rated run does not track)"
                lines += [f"### {model}, {lim}, drive terms {drive}", "",
                          f"dt = {pa.dt:g} s, control period {pa.control_period:g} s, {DURATION.get(model, 20.0):g} s "
                          f"a run, window t >= {pa.transient:g} s, initial state {pa.initial}; the rule's gamma = "
                          f"{g0:.4g}, theta_hat0 = {th0:.4g}, sigma = {pa.gains.sigma:g}, c1 = {pa.gains.c1:.4g}, "
                          f"c2 = {pa.gains.c2:.4g}. dsc and dsc_nonadaptive: the same gains (every field but gamma, "
                          "sigma), DSC options, dt, initial state and window (checked). "
                          f"{seeds} paired seeds.{searched}", "",
                          "| theta-hat(0) | gamma | dsc bounded | dsc tracks | frozen bounded | frozen tracks | "
                          "median max\\|z1\\| dsc / frozen [rad] | paired median diff [rad] (95 % CI) | "
                          "rel. diff | theta-hat change (median, range) |",
                          "|---|---|---|---|---|---|---|---|---|---|"]
                for tf in THETA0_FOR.get(model, THETA0_FACTORS):
                    tag = f"{model}_{limit}_{drive}_th{tf:g}"
                    frozen = run_setting(replace(spec0, controller="dsc_nonadaptive",
                                                 gain=(("theta_hat0", th0 * tf),)),
                                         seeds, out / "records" / f"{tag}_frozen.json")
                    by_gamma = {}
                    for gf in GAMMA_FACTORS:
                        rec = run_setting(replace(spec0, gain=(("gamma", g0 * gf), ("theta_hat0", th0 * tf))),
                                          seeds, out / "records" / f"{tag}_g{gf:g}.json")
                        by_gamma[gf] = rec
                        r = summarise(rec, frozen)
                        d = r["diff"]
                        dtxt = (f"{d['estimate']:+.3g} [{d['low']:+.3g}, {d['high']:+.3g}]" +
                                (" *" if d["excludes_zero"] else "") + f" (n = {r['both']})") if d else "-"
                        rel = f"{r['rel_median_pct']:+.2g} %" if d else "-"
                        thc = (f"{r['theta_change_pct']:+.3g} % ({r['theta_change_range'][0]:+.3g}, "
                               f"{r['theta_change_range'][1]:+.3g})") if r["theta_change_pct"] is not None else "-"
                        lines.append(
                            f"| {tf:g} x | {gf:g} x ({g0 * gf:.3g}) | {r['a_bounded']}/{r['n']} "
                            f"{_ci(r['a_bounded_ci'])} | {r['a_track']}/{r['n']} {_ci(r['a_track_ci'])} | "
                            f"{r['b_bounded']}/{r['n']} "
                            f"{_ci(r['b_bounded_ci'])} | {r['b_track']}/{r['n']} {_ci(r['b_track_ci'])} | "
                            f"{r['a_median']:.3g} / {r['b_median']:.3g} | {dtxt} | {rel} | {thc} |")
                        if d and d["excludes_zero"] and d["high"] < 0:
                            verdict.append(f"{model}, {lim}, drive {drive}, theta-hat(0) {tf:g} x, gamma {gf:g} x: "
                                           f"median difference {d['estimate']:+.3g} rad [{d['low']:+.3g}, "
                                           f"{d['high']:+.3g}] ({r['rel_median_pct']:+.2g} % of the frozen run's "
                                           f"error; frozen median {r['b_median_both']:.3g} rad)")
                        if r["a_bounded"] != r["b_bounded"] or r["a_track"] != r["b_track"]:
                            verdict.append(f"{model}, {lim}, drive {drive}, theta-hat(0) {tf:g} x, gamma {gf:g} x: "
                                           f"dsc bounded {r['a_bounded']}/{r['n']}, tracks {r['a_track']}/{r['n']}; "
                                           f"frozen bounded {r['b_bounded']}/{r['n']}, tracks "
                                           f"{r['b_track']}/{r['n']}")
                    if tf == THETA0_FACTORS[0]:
                        panels.append((f"{limit}, drive {drive}, theta-hat(0) = {tf:g} x rule", by_gamma))
                lines.append("")
        fig = ROOT / f"docs/figures/adaptation_theta_{model}{'_searched' if a.search else ''}.png"
        plot_theta(model, panels, fig)
        lines += [f"![theta-hat of {model}](../figures/{fig.name})", ""]
        walls[model] = time.perf_counter() - t_model
        print(f"{model}: {walls[model]:.0f} s", flush=True)
    cmd = "PYTHONPATH=. python experiments/adaptation.py " + " ".join(argv if argv is not None else sys.argv[1:])
    head = [
        "# Adaptation ablation: dsc against dsc_nonadaptive (issue 23, part 3)", "",
        f"Written by `{cmd.strip()}` at commit `{commit}`" + (" (plus uncommitted changes)" if dirty else "") +
        f", on this machine's CPU (2 cores shared with other jobs: wall times are upper bounds); "
        f"wall time {time.perf_counter() - t_start:.0f} s in all (" +
        ", ".join(f"{m} {w:.0f} s" for m, w in walls.items()) + "; cached records are reused, not re-timed).", "",
        "What differs: nothing but theta-hat. Both controllers are planned by the run builder from the same RunSpec "
        "(the arm's default control rate, the rule's gains, the same DSC options); the script checks that every gain "
        "but gamma and sigma, the options, the step, the initial state and the metrics window are identical, and "
        "overrides theta_hat0 to the same low value in both (`RunSpec(gain=((\"theta_hat0\", v),))`). "
        "`dsc_nonadaptive` keeps theta-hat at theta-hat(0); with drive terms `spring_bias` both still adapt "
        "the per-joint deflection estimate b-hat (and hold theta-hat and b-hat in a period whose command "
        "reaches the rating), so the `none` rows isolate the scalar theta-hat.", "",
        f"Uncertainty per seed i (`default_rng([{SEED}, i])`): K of every joint nominal x U({1 - STIFFNESS_RANGE:g}, "
        f"{1 + STIFFNESS_RANGE:g}); a payload on the last link of U(0, {PAYLOAD_MAX:g}) x its mass. The same plant "
        "for both controllers and for every gamma (checked).", "",
        f"Columns: bounded = not diverged; tracks = bounded and max |z1| <= {TRACK_TOL:g} rad after the window start "
        "(both with Wilson 95 % intervals); median max |z1| over all seeds (a diverged run counts as inf); the "
        "paired difference is the median over the seeds both survived of max|z1|_dsc - max|z1|_frozen, BCa "
        "bootstrap 95 % interval (9999 resamples), `*` where it excludes 0; rel. diff = the median of that "
        "difference over the frozen run's error; theta-hat change = theta-hat(end) / theta-hat(0) - 1 of dsc "
        "(median and range over its bounded seeds).", "",
        "## Verdict", ""]
    if verdict:
        head += ["Settings where dsc and dsc_nonadaptive differ (lower error at 95 %, or different counts):", ""]
        head += [f"- {v}" for v in verdict]
    else:
        head += ["No setting shows adaptation lowering the error or changing a count: on these arms the law "
                 "acts as robust high-gain control (the frozen theta-hat(0) does as well; measured below)."]
    head += [""]
    write_text(a.page, "\n".join(head + lines) + "\n")
    print(f"wrote {a.page}")
    return 0


if __name__ == "__main__":
    sys.exit(run_script(main, "adaptation"))
