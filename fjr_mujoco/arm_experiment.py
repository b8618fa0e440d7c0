"""The shared body of the multi-link experiment scripts (experiments/two_link_planar.py, three_link.py, panda_flex.py).

For one model and two smooth references (a Sinusoid with a different phase per joint and a quintic
PointToPoint move) it runs the DSC law in up to three configurations:
  printed          the paper's Sec. 5 gains, the model's time step, initial state "reference" (the printed default)
  tuned            fjr_mujoco.tuning.suggest_gains (the documented rule), its time step, initial state "consistent"
  tuned_projection the same, plus theta-hat projected onto [theta_hat0 / 10, theta_hat_linear_stable_max] of the
                   rule's report (DSCOptions.theta_bounds): a named departure from the printed adaptation law
                   (eq. 54 has only sigma-modification), against the slow upward drift of theta-hat that
                   eventually destabilises the tuned loop (two_link_planar: diverges at 103 s without it)
and writes OUT/<reference>_<config>.png (q1, z1, u per joint and theta-hat), OUT/errors.png, OUT/metrics.json,
OUT/summary.md, OUT/results/*.npz; with --video FILE also an MP4 of the tuned sinusoid run.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from fjr_mujoco.controllers import DSCGains
from fjr_mujoco.errors import run_script
from fjr_mujoco.plots import plot_errors, plot_tracking
from fjr_mujoco.result import metrics, write_json
from fjr_mujoco.run import ReferenceSpec, RunSpec, build_run, plan_run


@dataclass(frozen=True)
class Setup:
    model: str
    duration: float          # simulated time of every run [s]
    transient: float         # metrics window starts here [s]
    amplitude: float         # sinusoid amplitude [rad]
    omega: float             # sinusoid angular frequency [rad/s]
    move: float              # point-to-point displacement of every joint [rad]
    move_t0: float           # point-to-point start [s]
    move_duration: float     # point-to-point duration [s]
    offset: tuple[float, ...] | None = None  # reference centre q [rad] (None: 0)
    tuned_max_steps: float = 2e6  # skip the tuned run when it needs more physics steps than this
    tuned_duration: float | None = None  # simulated time of the tuned runs [s] (None: duration)
    projection: bool = True  # also run tuned_projection
    design_q_range: tuple | None = None  # workspace (lo, hi) [rad] of the design box (None: whole joint range)
    note: str = ""


def main(setup: Setup, argv=None) -> int:
    """Run the experiment as a command (bad input: one line and exit status 2, see run_script)."""
    return run_script(_main, setup.model, setup, argv)


def _main(setup: Setup, argv=None) -> int:
    p = argparse.ArgumentParser(description=f"DSC tracking on {setup.model}: printed gains vs the tuning rule")
    p.add_argument("--out", default=f"out/{setup.model}", help=f"output folder (default out/{setup.model})")
    p.add_argument("--duration", type=float, default=setup.duration, help=f"simulated time [s] ({setup.duration})")
    p.add_argument("--tuned-duration", type=float, default=setup.tuned_duration,
                   help=f"simulated time of the tuned runs [s] (default {setup.tuned_duration or 'as --duration'})")
    p.add_argument("--video", default=None, metavar="FILE", help="render the tuned sinusoid run to this MP4")
    a = p.parse_args(argv)
    out = Path(a.out)
    refs = {
        "sinusoid": ReferenceSpec("sinusoid", amplitude=setup.amplitude, omega=setup.omega, offset=setup.offset),
        "point_to_point": ReferenceSpec("point_to_point", move=setup.move, t0=setup.move_t0,
                                        move_duration=setup.move_duration, offset=setup.offset),
    }
    # one record row per 1e-5 s (100 kHz): the tiny tuned steps (panda_flex: 1e-8 s) would not fit in memory at
    # full rate; the divergence test and the peak torque still see every step
    common = {"model": setup.model, "design_box": setup.design_q_range, "record_rate": 1e5,
              "max_steps": math.inf}
    tuned = plan_run(RunSpec.from_options(**common, gains="suggested", duration=1.0))
    design, sug = tuned.design, tuned.suggestion
    configs = {"printed": {"gains": "printed", "initial": "reference"},
               "tuned": {"gains": "suggested", "initial": "consistent"}}
    if setup.projection:
        configs["tuned_projection"] = {**configs["tuned"], "theta_bounds": sug.theta_projection}
    results, table, runs = {}, {}, []
    for rname, ref in refs.items():
        for cname, cfg in configs.items():
            key = f"{rname}_{cname}"
            duration = a.duration if cname == "printed" else (a.tuned_duration or a.duration)
            plan = plan_run(RunSpec.from_options(**common, **cfg, duration=duration, reference=ref,
                                                 transient=min(setup.transient, 0.5 * duration)))
            dt = plan.dt
            if cname != "printed" and plan.steps > setup.tuned_max_steps:
                table[key] = {"skipped": f"needs dt <= {dt:.3g} s: {plan.steps:.3g} steps for {duration:g} s"}
                print(f"{key}: skipped ({table[key]['skipped']})", flush=True)
                continue
            t0 = time.perf_counter()
            run = build_run(plan)
            r = run.simulate(meta={"config": cname, "reference_name": rname})
            met = metrics(r, t_transient=plan.transient)
            met.update(dt=dt, initial=plan.initial, duration=duration, theta_bounds=plan.spec.dsc.theta_bounds,
                       wall_s=time.perf_counter() - t0, t_end=float(r.time[-1]),
                       divergence=r.divergence)
            table[key] = met
            results[key] = (r, run.robot)
            runs.append((key, r))
            r.save(out / "results" / f"{key}.npz")
            plot_tracking(r, out / f"{key}.png", title=f"{setup.model}: {rname}, {cname} (dt = {dt:.3g} s)")
            status = (f"DIVERGED at {r.time[-1]:.4g} s ({r.divergence['signal']})" if r.diverged else
                      f"max|z1| = {met['max_abs_error']:.4g} rad")
            print(f"{key}: {status}, wall {met['wall_s']:.1f} s", flush=True)
    plot_errors(runs, out / "errors.png")
    write_json(out / "metrics.json", {"model": setup.model, "design": design.summary(),
                                      "tuning": sug.report, "printed_gains": asdict(DSCGains()), "runs": table})
    lines = [f"# {setup.model}: DSC with printed gains vs the tuning rule", "",
             f"Bounds: {design.summary()}", "", f"Tuning: {sug.summary()}", ""]
    if setup.note:
        lines += [setup.note, ""]
    lines += ["Metrics window: t >= min(transient, duration / 2) of each run. tuned_projection departs from the "
              "printed adaptation law (theta-hat projection, DSCOptions.theta_bounds).", "",
              "| run | duration [s] | dt [s] | initial | theta-hat projection | outcome | max abs z1 per joint [rad] "
              "| peak abs u [N m] | theta-hat final |",
              "|---|---|---|---|---|---|---|---|---|"]
    for key, met in table.items():
        if "skipped" in met:
            lines.append(f"| {key} | - | - | - | - | not run: {met['skipped']} | - | - | - |")
            continue
        dv = met["divergence"]
        outcome = f"diverged at {dv['time']:.4g} s ({dv['signal']})" if dv else "tracked"
        per = met["max_abs_error_per_joint"]
        err = ", ".join(f"{x:.3g}" for x in per) if per else "-"
        proj = "none (printed)" if met["theta_bounds"] is None else "[{:.3g}, {:.3g}]".format(*met["theta_bounds"])
        lines.append(f"| {key} | {met['duration']:g} | {met['dt']:.3g} | {met['initial']} | {proj} | {outcome} | "
                     f"{err} | {met['peak_torque']:.4g} | {met['theta_hat_final']:.4g} |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    if a.video and "sinusoid_tuned" in results:
        from fjr_mujoco.render import render
        r, rb = results["sinusoid_tuned"]
        render(r, rb, a.video)
    print(f"wrote {out}/summary.md, metrics.json, errors.png")
    return 0
