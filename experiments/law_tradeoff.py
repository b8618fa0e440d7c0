"""Trade-off of the paper's law family on the arms: max |z1| against the time step the law needs.

For each arm and each law it runs the closed loop and plots max |z1| after the transient against dt:
  printed           the paper's Sec. 5 gains at the model's own time step (one point)
  tuned printed     fjr_mujoco.tuning.suggest_gains, the documented rule for the printed law, at its dt (one point;
                    skipped when it needs more than MAX_STEPS physics steps)
  printed@dt        the printed law x3* = -G1 z2 with tuning.suggest(law="printed", dt=...) over the dt grid
  feedforward, scaled, feedforward_scaled: the variants of docs/theory/derivations.md with tuning.suggest(dt=...), the
                    scaled ones with the per-joint weight of tuning.link_modes
  feedforward_scaled (scalar W): the same with one weight 1 / max lambda(M^-1 K) for every joint
  backstepping <x3 law>: Theorem 1 with each x3* variant (BacksteppingOptions.x3_law) and the gains of
                    tuning.suggest_backstepping at each dt (the compiled loop; n > 3 from CasADi's graph,
                    fjr_mujoco.compiled.laws.backstepping)
A grid point where the rule cannot reach the bandwidth for that dt (the unscaled laws' floor G1 > c2 + 1/2)
is recorded as "unreachable" with the rule's reason; a diverged run as "diverged" (drawn at the top).
Sinusoid references (phase i pi/4 per joint) as the per-model experiments use, initial state "consistent"
(tuned printed, printed@dt) or "reference" (the printed default: paper gains and the variants, whose
feed-forward meets the moving reference at t = 0 without the start-up burst a state at rest gives them:
two_link_planar peak |u| 331 N m from "reference" against 1.8e5 N m from "consistent" at c1 = 200).

Every run is a RunSpec (the law and its rule in the DSC or backstepping part, the dt in the loop part with
allow_large_dt: the grid sweeps dt on purpose; the law every step; the design box the arm's, else the joint
ranges) built by fjr_mujoco.run, except printed@dt: the printed law with the variants' rule tuning.suggest(law=
"printed") at each dt is a rule the builder does not offer (its printed law takes the paper's gains or
tuning.suggest_gains), so that row builds its DSCController from the rule here.

Writes OUT/<model>.png, OUT/results.json, OUT/summary.md. ``--targets`` instead runs the issue's target runs
with the best variant (two_link_planar, three_link: 20 s at dt = 1e-4 s; panda_flex: 10 s at 1e-5 s) and
two_link_paper 20 s at its rule's dt.

Usage: python experiments/law_tradeoff.py [--models M ...] [--out DIR] [--targets] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fjr_mujoco import tuning
from fjr_mujoco.controllers.dsc import DSCController
from fjr_mujoco.design import design_bounds
from fjr_mujoco.errors import FjrError, run_script
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics, write_json
from fjr_mujoco.robot import load_robot
from fjr_mujoco.run import JOINT_RANGES, ReferenceSpec, RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate

MAX_STEPS = 2e6            # skip a run needing more physics steps than this
BEST_LAW = "feedforward_scaled"
VARIANTS = ("printed", "feedforward", "scaled", "feedforward_scaled")


@dataclass(frozen=True)
class Arm:
    model: str
    duration: float           # simulated time of each trade-off run [s]
    transient: float          # metrics window starts here [s]
    amplitude: float          # sinusoid amplitude [rad]
    omega: float              # sinusoid angular frequency [rad/s]
    dts: tuple[float, ...]    # time-step grid [s]
    target_error: float       # the issue's target max |z1| [rad]
    target_dt: float          # ... at dt >= this [s]
    target_duration: float    # ... over this run [s]
    q_range: tuple[float, float] | None = None   # design box angles [rad] (None: the joint ranges)
    home: bool = False        # centre the reference on the key 'home'
    issue_target: bool = True  # False: the target lines are a reference level, not one of issue 14's targets


ARMS = {
    "two_link_planar": Arm("two_link_planar", 4.0, 1.0, 0.5, 1.0, (1e-3, 3e-4, 1e-4, 3e-5, 1e-5), 0.01, 1e-4, 20.0),
    "two_link_paper": Arm("two_link_paper", 20.0, 5.0, 0.5, 0.5, (1e-2, 3e-3, 1e-3, 3e-4), 0.01, 1e-3, 20.0,
                          issue_target=False),
    "three_link": Arm("three_link", 2.0, 1.0, 0.5, 1.0, (1e-3, 3e-4, 1e-4, 3e-5, 1e-5), 0.01, 1e-4, 20.0,
                      q_range=(-1.0, 1.0)),
    "panda_flex": Arm("panda_flex", 1.0, 0.5, 0.2, 2.0, (1e-4, 3e-5, 1e-5, 3e-6), 0.02, 1e-5, 10.0, home=True),
}


def _reference(arm: Arm, robot) -> Sinusoid:
    n = robot.n
    offset = np.asarray(robot.keyframe_link_angles("home")) if arm.home else np.zeros(n)
    return Sinusoid(n, amplitude=arm.amplitude, omega=arm.omega, phase=np.arange(n) * np.pi / 4, offset=offset)


def _spec(arm: Arm, robot, dt: float, duration: float, initial: str, **options) -> RunSpec:
    """The arm's run at physics step dt [s] (the law every step, records at about 1 kHz, the compiled loop where it
    supports the law): the arm's sinusoid (_reference), bounds designed on the arm's box or the joint ranges, no
    real-drive elements (the laws as derived); ``options``: the controller and its law (RUN_OPTIONS names)."""
    offset = robot.keyframe_link_angles("home") if arm.home else np.zeros(robot.n)
    return RunSpec.from_options(
        arm.model, duration=duration, dt=dt, control_rate=math.inf, initial=initial,
        reference=ReferenceSpec(amplitude=arm.amplitude, omega=arm.omega, offset=tuple(float(q) for q in offset)),
        design_box=arm.q_range or JOINT_RANGES, drive_terms="none", record_every=max(1, int(1e-3 / dt)),
        backend="auto", allow_large_dt=True, max_steps=math.inf, **options)


def _skip(dt: float, duration: float) -> dict | None:
    steps = duration / dt
    return {"status": "skipped", "why": f"needs {steps:.3g} steps at dt = {dt:.3g} s", "dt": dt} \
        if steps > MAX_STEPS else None


def _run(spec: RunSpec, transient: float) -> dict:
    """Simulate ``spec`` through the run builder; metrics after ``transient`` [s]."""
    skipped = _skip(spec.loop.dt, spec.duration)
    if skipped is not None:
        return skipped
    plan = plan_run(spec)  # planned before the clock starts (the bound design)
    t0 = time.perf_counter()
    return _row(build_run(plan).simulate(), spec.loop.dt, spec.duration, transient, t0)


def _run_plain(robot, controller, ref, initial: str, dt: float, duration: float, transient: float) -> dict:
    """The same for a run the builder does not express (printed@dt): ``controller`` at dt [s], as _spec's loop."""
    skipped = _skip(dt, duration)
    if skipped is not None:
        return skipped
    t0 = time.perf_counter()
    r = simulate(robot.with_timestep(dt), controller, ref, duration=duration, initial=initial,
                 record_every=max(1, int(1e-3 / dt)), backend="auto")
    return _row(r, dt, duration, transient, t0)


def _row(r, dt: float, duration: float, transient: float, t0: float) -> dict:
    m = metrics(r, t_transient=transient)
    out = {"status": "diverged" if r.diverged else "tracked", "dt": dt, "duration": duration,
           "max_abs_z1": m["max_abs_error"], "max_abs_z1_per_joint": m["max_abs_error_per_joint"],
           "peak_u": m["peak_torque"], "theta_hat_final": m["theta_hat_final"], "wall_s": time.perf_counter() - t0}
    if r.diverged:
        out["divergence"] = r.divergence.as_dict() if r.divergence else None
    return out


def tradeoff(arm: Arm, quick: bool) -> dict:
    robot = load_robot(arm.model)
    d = design_bounds(robot, q_range=arm.q_range)  # printed@dt's design (the builder designs the others)
    ref = _reference(arm, robot)
    dur = arm.duration / 2 if quick else arm.duration
    tr = min(arm.transient, dur / 2)
    rows: dict[str, list] = {}
    dt0 = float(robot.model.opt.timestep)
    rows["printed (paper gains)"] = [_run(_spec(arm, robot, dt0, dur, "reference", gains="printed"), tr)]
    sug = plan_run(_spec(arm, robot, dt0, dur, "consistent", gains="suggested")).suggestion  # suggest_gains(d)
    rows["tuned printed (suggest_gains)"] = [_run(_spec(arm, robot, sug.dt_max, dur, "consistent",
                                                        gains="suggested"), tr)]
    for law, scalar in (*((v, False) for v in VARIANTS), ("feedforward_scaled", True)):
        key = "printed@dt (suggest)" if law == "printed" else law + (" (scalar W)" if scalar else "")
        rows[key] = []
        for dt in arm.dts:
            try:
                if law == "printed":  # the builder's printed law has no tuning.suggest rule (module docstring)
                    s = tuning.suggest(d, law=law, dt=dt)
                    spec = None
                else:  # tuning.suggest_law: the design, the (per-joint or scalar) weight and suggest, as above
                    spec = _spec(arm, robot, dt, dur, "reference", dsc_law=law,
                                 link_weight="scalar" if scalar else "per-joint")
                    s = plan_run(spec).suggestion
            except FjrError as e:
                rows[key].append({"status": "unreachable", "dt": dt, "why": str(e)})
                continue
            row = _run(spec, tr) if spec is not None else \
                _run_plain(robot, DSCController(robot.n, d.bounding_functions(), s.gains, s.options), ref,
                           "consistent", dt, dur, tr)
            row.update(c1=s.gains.c1, bandwidth=s.bandwidth, predicted_error=s.predicted_error)
            rows[key].append(row)
            print(f"{arm.model} {key} dt={dt:.3g}: {row['status']} max|z1|={row.get('max_abs_z1')}", flush=True)
    # Theorem 1's variants (compiled: the sympy code for n <= 3, CasADi's graph above)
    for law in VARIANTS:
        key = f"backstepping {law}"
        rows[key] = []
        for dt in arm.dts:
            spec = _spec(arm, robot, dt, dur, "reference", controller="backstepping", x3_law=law,
                         gains="suggested")  # tuning.suggest_backstepping at dt, the printed x3* included
            try:
                s = plan_run(spec).suggestion
            except FjrError as e:
                rows[key].append({"status": "unreachable", "dt": dt, "why": str(e)})
                continue
            row = _run(spec, tr)
            row.update(c1=s.gains.c1, bandwidth=s.bandwidth, predicted_error=s.predicted_error)
            rows[key].append(row)
            print(f"{arm.model} {key} dt={dt:.3g}: {row['status']} max|z1|={row.get('max_abs_z1')}", flush=True)
    return {"arm": arm.__dict__, "duration": dur, "transient": tr, "rows": rows}


def plot(arm: Arm, res: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5))
    top, bottom = 1.0, 1e-5
    notes: list[str] = []
    for i, (name, rows) in enumerate(res["rows"].items()):
        ok = [(r["dt"], r["max_abs_z1"]) for r in rows if r["status"] == "tracked"
              and r.get("max_abs_z1") is not None and np.isfinite(r["max_abs_z1"])]
        bad = [r["dt"] for r in rows if r["status"] == "diverged"]
        unreachable = [r["dt"] for r in rows if r["status"] == "unreachable"]
        col = plt.cm.tab20(i % 20)
        bs = name.startswith("backstepping")  # Theorem 1: dashed, squares
        if unreachable:
            why = "no bandwidth passes the rule's sampled-loop check" if bs else "bandwidth unreachable (G1 floor)"
            ax.plot(unreachable, [bottom] * len(unreachable), "v", mfc="none", color=col, ms=8,
                    label=f"{name}: {why}")
        if ok:
            x, y = zip(*ok, strict=True)
            ax.plot(x, y, "s--" if bs else "o-", color=col, label=name)
        if bad:
            ax.plot(bad, [top] * len(bad), "x", color=col, ms=9, label=f"{name}: diverged")
        skipped = [r for r in rows if r["status"] == "skipped"]
        if skipped:
            notes.append(f"{name}: not run ({skipped[0]['why']})")
    ax.axhline(arm.target_error, color="k", ls="--", lw=0.8)
    ax.axvline(arm.target_dt, color="k", ls=":", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time step dt the law runs at [s]")
    ax.set_ylabel(f"max |z1| over t >= {res['transient']:g} s [rad]")
    kind = "target" if arm.issue_target else "reference level (no target in issue 14)"
    ax.set_title(f"{arm.model}: {res['duration']:g} s runs; {kind} {arm.target_error:g} rad at dt >= "
                 f"{arm.target_dt:g} s (dashed / dotted)\nx: diverged (drawn at 1 rad); v: the rule cannot give "
                 f"that law the bandwidth for that step", fontsize=8)
    for k, note in enumerate(notes):
        ax.text(0.01, 0.02 + 0.05 * k, note, transform=ax.transAxes, fontsize=7)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def targets(models) -> dict:
    out = {}
    for name in models:
        arm = ARMS[name]
        robot = load_robot(name)
        spec = _spec(arm, robot, arm.target_dt, arm.target_duration, "reference", dsc_law=BEST_LAW)
        s = plan_run(spec).suggestion
        row = _run(spec, arm.transient)
        row.update(law=BEST_LAW, summary=s.summary(), target_error=arm.target_error)
        print(json.dumps(row), flush=True)
        out[name] = row
    return out


def _verdicts(arm: Arm, res: dict) -> list[str]:
    """One sentence per law: does it reach the target at an affordable step, and if not, why."""
    out = [] if arm.issue_target else [f"(Issue 14 sets no target for {arm.model}; {arm.target_error:g} rad at "
                                        f"its own step {arm.target_dt:g} s is used as the reference level.)"]
    for law, rows in res["rows"].items():
        ok = [r for r in rows if r["dt"] >= arm.target_dt * (1 - 1e-9)]
        tracked = [r for r in ok if r["status"] == "tracked" and r["max_abs_z1"] is not None
                   and np.isfinite(r["max_abs_z1"])]
        best = min(tracked, key=lambda r: r["max_abs_z1"]) if tracked else None
        if best is not None and best["max_abs_z1"] <= arm.target_error:
            out.append(f"- {law}: reaches {best['max_abs_z1']:.3g} rad at dt = {best['dt']:.3g} s (target "
                       f"{arm.target_error:g} rad at dt >= {arm.target_dt:g} s).")
            continue
        if not ok:
            low = min(r["dt"] for r in rows)
            why = f"it runs only at dt = {low:.3g} s, below the affordable {arm.target_dt:g} s"
        elif best is not None:
            why = f"its best error at an affordable step is {best['max_abs_z1']:.3g} rad (dt = {best['dt']:.3g} s)"
        elif any(r["status"] == "unreachable" for r in ok) and law.startswith("backstepping"):
            why = "no link bandwidth passes tuning.suggest_backstepping's sampled-loop check (damping >= 0.05) " \
                  "at those steps"
        elif any(r["status"] == "unreachable" for r in ok):
            why = "the rule cannot give it the link bandwidth those steps need: the unscaled laws' floor " \
                  "G1 > c2 + 1/2 = 1 s puts the fastest link pole above max lambda(M^-1 K)"
        elif any(r["status"] == "diverged" for r in ok):
            why = "it diverges at every affordable step"
        else:
            why = "it was not run at an affordable step (" + "; ".join(r.get("why", r["status"]) for r in ok) + ")"
        out.append(f"- {law}: target out of reach: {why}.")
    return out


def _f(row: dict, key: str, spec: str) -> str:
    v = row.get(key)
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def _main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", nargs="+", default=list(ARMS), choices=list(ARMS))
    p.add_argument("--out", default="out/law_tradeoff")
    p.add_argument("--targets", action="store_true", help="run the issue's target runs instead of the grid")
    p.add_argument("--quick", action="store_true", help="half-length runs")
    p.add_argument("--replot", action="store_true", help="redraw figures and summary from OUT/results.json")
    a = p.parse_args(argv)
    out = Path(a.out)
    if a.targets:
        write_json(out / "targets.json", targets(a.models))
        return 0
    if a.replot:
        allres = json.loads((out / "results.json").read_text())
        for name, res in allres.items():
            plot(ARMS[name], res, out / f"{name}.png")
    else:
        allres = {}
        for name in a.models:
            res = tradeoff(ARMS[name], a.quick)
            allres[name] = res
            plot(ARMS[name], res, out / f"{name}.png")
            write_json(out / "results.json", allres)
    lines = ["# The paper's law family (DSC and backstepping): max |z1| against the time step", "",
             "Written by `python experiments/law_tradeoff.py` (figures: one PNG per model beside this file).", ""]
    for name, res in allres.items():
        lines += [f"## {name} ({res['duration']:g} s runs, metrics after {res['transient']:g} s)", "",
                  *_verdicts(ARMS[name], res), "",
                  "| law | dt [s] | outcome | max abs z1 [rad] | c1 | bandwidth [rad/s] | predicted [rad] | wall [s] |",
                  "|---|---|---|---|---|---|---|---|"]
        for law, rows in res["rows"].items():
            for r in rows:
                outcome = r["status"] + (f": {r['why']}" if "why" in r else "")
                lines.append(f"| {law} | {r['dt']:.3g} | {outcome} | {_f(r, 'max_abs_z1', '.4g')}"
                             f" | {_f(r, 'c1', '.3g')} "
                             f"| {_f(r, 'bandwidth', '.4g')} | {_f(r, 'predicted_error', '.3g')} "
                             f"| {_f(r, 'wall_s', '.1f')} |")
        lines.append("")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out}/summary.md, results.json and one figure per model")
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(run_script(_main, "law_tradeoff"))
