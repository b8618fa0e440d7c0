"""Max |z1| against the control rate on every arm, under the rating, for the paper-family laws and PD + gravity.

Every run is built by the run builder as ``fjr run MODEL --controller C --control-rate HZ --duration 4`` builds it
(``plan_run(RunSpec(...))`` then ``build_run(plan).simulate()``, compiled backend): the default reference and
initial state ("reference"), the default soft start, the default metrics window (min(5 s, duration / 4)), the
motors' rating enforced by MuJoCo (``torque_limit="rated"``), the physics step chosen by the builder for the spring
modes and dividing the control period. Controllers (the laws and gain rules unchanged; measure, do not tune):
  dsc              the DSC variant with its default real-drive elements (RunSpec.dsc.drive_terms None: spring_bias)
  dsc (no drive)   the same with drive_terms="none" (the variant as derived for the ideal drive)
  backstepping     Theorem 1's variant with tuning.suggest_backstepping at the control period
  pd_gravity       PD + nominal gravity compensation (the reference baseline)
A plan the gain rule refuses (ConfigError / GainError) is recorded as "refused" with its message; a run that
diverges as "diverged" with where and why (drawn at the top of the figure).

Writes docs/results/control_rate.md, docs/figures/control_rate_<model>.png and OUT/results.json.

Usage: python experiments/control_rate.py [--models M ...] [--rates HZ ...] [--out DIR] [--docs DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from pathlib import Path

from _pages import READING_TODO, commit, kept_reading

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("panda_flex", "two_link_planar", "two_link_paper", "three_link")
RATES = (250.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0)  # [Hz] control rates
DURATION = 4.0              # [s] simulated time of every run
#: (label, controller, extra RunSpec fields)
CONTROLLERS = (
    ("dsc", "dsc", {}),
    ("dsc (drive_terms=none)", "dsc", {"drive_terms": "none"}),
    ("backstepping", "backstepping", {}),
    ("pd_gravity", "pd_gravity", {}),
)
TARGET = {"panda_flex": 0.01}   # [rad] issue 22's max |z1| target at 1 kHz (0.005 rad on the other arms)
TARGET_OTHER = 0.005            # [rad]
TARGET_RATE = 1000.0            # [Hz] the rate the targets are stated at
DIVERGED_Y = 10.0               # [rad] where a diverged point is drawn


def measure(model: str, controller: str, extra: dict, rate: float, duration: float) -> dict:
    """One run at control rate ``rate`` [Hz]: status ok / diverged / refused and its metrics."""
    from fjr_mujoco.errors import FjrError
    from fjr_mujoco.result import metrics
    from fjr_mujoco.run import RunSpec, build_run, plan_run

    row = {"model": model, "controller": controller, **extra, "rate": rate, "duration": duration}
    try:
        plan = plan_run(RunSpec.from_options(model=model, controller=controller, duration=duration, control_rate=rate,
                                             backend="compiled", **extra))
    except FjrError as exc:
        return {**row, "status": "refused", "why": f"{type(exc).__name__}: {exc}"}
    t0 = time.perf_counter()
    try:
        r = build_run(plan).simulate()
    except FjrError as exc:
        return {**row, "status": "refused", "why": f"{type(exc).__name__}: {exc}", "dt": plan.dt}
    wall = time.perf_counter() - t0
    m = metrics(r, t_transient=plan.transient)
    row.update(dt=plan.dt, control_every=plan.control_every, transient=plan.transient,
               max_abs_z1=m["max_abs_error"], peak_u=m["peak_torque"], peak_u_applied=m["peak_torque_applied"],
               saturation=m["saturation_fraction"], torque_limit=m["torque_limit"], backend=r.meta.get("backend"),
               wall_s=wall, status="diverged" if r.diverged else "ok")
    if r.diverged and r.divergence is not None:
        d = r.divergence
        row["why"] = f"at t = {d.time:.3g} s, {d.signal}: {d.reason}"
    return row


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def figure(model: str, rows: list[dict], path: Path) -> None:
    from fjr_mujoco.plots import plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    target = TARGET.get(model, TARGET_OTHER)
    for (label, _, _), marker in zip(CONTROLLERS, "osD^", strict=True):
        mine = [r for r in rows if r["label"] == label]
        ok = [(r["rate"], r["max_abs_z1"]) for r in mine if r["status"] == "ok"]
        line = ax.loglog([x for x, _ in ok], [y for _, y in ok], marker=marker, label=label)[0]
        div = [r["rate"] for r in mine if r["status"] == "diverged"]
        if div:
            ax.scatter(div, [DIVERGED_Y] * len(div), marker="x", s=60, color=line.get_color())
        ref = [r["rate"] for r in mine if r["status"] == "refused"]
        if ref:
            ax.scatter(ref, [DIVERGED_Y * 2] * len(ref), marker="|", s=120, color=line.get_color())
    ax.axhline(target, color="k", ls="--", lw=0.8, label=f"target {target:g} rad at {TARGET_RATE:g} Hz")
    ax.axhline(DIVERGED_Y, color="grey", ls=":", lw=0.8)
    ax.axvline(TARGET_RATE, color="grey", ls=":", lw=0.8)
    ax.set_xlabel("control rate [Hz]")
    ax.set_ylabel("max |z1| after the transient [rad]")
    ax.set_title(f"{model}: rated torque, {rows[0]['duration']:g} s (x: diverged at {DIVERGED_Y:g}, |: refused)")
    ax.legend(fontsize=7, loc="best", framealpha=0.6)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def page(rows: list[dict], models, stamp: str, command: str, wall: float, reading: str | None) -> str:
    wall_text = (f"{wall:.0f} s of wall time in all" if wall >= 0 else
                 f"{-wall:.0f} s of the runs' simulate calls in all, planning and compiling not counted")
    out = ["# Max |z1| against the control rate (issue 22)", "",
           f"Written by `{command}` at commit `{stamp}`, on this machine's CPU (2 cores shared with other jobs: "
           f"{wall_text}, an upper bound). Every run is `fjr run MODEL --controller C "
           f"--control-rate HZ --duration {DURATION:g}` through the run builder (`plan_run(RunSpec(...))`, "
           "`build_run(plan).simulate()`), compiled backend: the default reference and initial state, the default "
           "soft start, the motors' rating enforced by MuJoCo, the physics step the builder picks for the spring "
           "modes (a whole fraction of the control period), the gain rules designing for the control period. "
           "The laws and the rules are the repository's, unchanged.", "",
           "Columns: max |z1| = max |q1 - qd| over the default window (t >= min(5 s, duration / 4)) [rad]; the "
           "fraction of control periods in which MuJoCo clamped at least one motor; the peak commanded |u| [N m] "
           "(what the law asked, every physics step; a diverged run stops when |u| > 1e8 N m). Bounded: ran to the "
           "end without the divergence test firing (under a rating MuJoCo clamps the applied torque, so a failing "
           "loop can stay bounded: read max |z1|); refused: the plan raised (message below the table); diverged: "
           "where and why (max |z1| '-' when it diverged before the window).", ""]
    for model in models:
        mine = [r for r in rows if r["model"] == model]
        lim = next((r.get("torque_limit") for r in mine if r.get("torque_limit")), None)
        out += [f"## {model}", "", f"![{model}](../figures/control_rate_{model}.png)", "",
                f"Rating [N m]: {lim}; target {TARGET.get(model, TARGET_OTHER):g} rad at {TARGET_RATE:g} Hz.", ""]
        out += ["| controller | rate [Hz] | dt [s] | max \\|z1\\| [rad] | saturated periods | peak commanded \\|u\\| "
                "[N m] | status |", "|---|---|---|---|---|---|---|"]
        notes = []
        for label, _, _ in CONTROLLERS:
            for r in (r for r in mine if r["label"] == label):
                status = {"ok": "bounded"}.get(r["status"], r["status"])
                if r.get("why"):
                    if status == "refused":
                        notes.append(f"- {label} at {r['rate']:g} Hz refused: {r['why']}")
                        status = f"refused ({len(notes)})"
                    else:
                        status = f"diverged {r['why']}".replace("|", "\\|")
                sat = r.get("saturation")
                sat = "-" if sat is None else _fmt(100 * sat) + " %"
                out.append(f"| {label} | {r['rate']:g} | {_fmt(r.get('dt'))} | {_fmt(r.get('max_abs_z1'))} | "
                           f"{sat} | {_fmt(r.get('peak_u'))} | {status} |")
        out += [""] + (["Refusals:", ""] + [f"{i + 1}. {n[2:]}" for i, n in enumerate(notes)] + [""] if notes
                       else [])
    out += ["## Reading", "", reading or READING_TODO, ""]
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--rates", nargs="+", type=float, default=list(RATES), help="control rates [Hz]")
    ap.add_argument("--duration", type=float, default=DURATION, help="simulated time per run [s]")
    ap.add_argument("--out", default="out/control_rate", help="folder for results.json")
    ap.add_argument("--docs", default=str(ROOT / "docs"), help="docs folder (results/ and figures/ under it)")
    ap.add_argument("--from-json", default=None, metavar="FILE",
                    help="rewrite the page and figures from an earlier results.json (its commit and command)")
    a = ap.parse_args()
    from fjr_mujoco.atomic import write_text
    if a.from_json:
        saved = json.loads(Path(a.from_json).read_text())
        stamp, command, rows, wall = saved["commit"], saved["command"], saved["rows"], saved.get("wall_s")
        if wall is None:  # written before wall_s was saved: the runs' own simulate times (no planning, no compile)
            wall = -sum(float(r.get("wall_s") or 0.0) for r in rows)  # negative: simulate times only
        models = list(dict.fromkeys(r["model"] for r in rows))
    else:
        stamp, command = commit(), "python " + " ".join(shlex.quote(x) for x in
                                                         ["experiments/control_rate.py", *sys.argv[1:]])
        models = a.models
        t0 = time.perf_counter()
        rows = []
        for model in models:
            for label, controller, extra in CONTROLLERS:
                for rate in a.rates:
                    row = {"label": label, **measure(model, controller, extra, rate, a.duration)}
                    rows.append(row)
                    print(json.dumps({k: row.get(k) for k in ("model", "label", "rate", "status", "max_abs_z1",
                                                               "saturation", "peak_u", "wall_s", "why")}),
                          flush=True)
        wall = time.perf_counter() - t0
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / "results.json", json.dumps({"commit": stamp, "command": command, "wall_s": wall,
                                                     "rows": rows}, indent=1, default=str))
    docs = Path(a.docs)
    for model in models:
        figure(model, [r for r in rows if r["model"] == model], docs / "figures" / f"control_rate_{model}.png")
    md = docs / "results" / "control_rate.md"
    write_text(md, page(rows, models, stamp, command, wall, kept_reading(md)))
    print(f"wrote {md} ({abs(wall):.0f} s)")
    return 0


if __name__ == "__main__":
    from fjr_mujoco.errors import run_script
    sys.exit(run_script(main, "control_rate"))
