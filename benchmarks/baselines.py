"""Baseline controllers on every shipped model: max |z1| after the transient, peak torque, compute time per step.

For each model and baseline: the standard reference Sinusoid(n, phase = arange(n) pi/4) about the 'home'
keyframe (q = 0 without one), default gains (``XGains.for_robot``), the nominal plant, initial state
"reference" ("consistent" for dsc_nonadaptive, as ``fjr run --gains suggested`` uses), at the time step the
model affords: min(model dt, 0.2/omega_max) (check_timestep's limit), and for dsc_nonadaptive the tuning rule's
dt_max where that is smaller; the law every physics step. Each run is a RunSpec with that dt (allow_large_dt: the
rule is this benchmark's, at check_timestep's limit) built by fjr_mujoco.run, the timer put around the controller
by build_run(wrap=...). A run needing more than --max-steps steps is not run and the table says so.
The controller's compute + advance are timed inside the loop (Python, this machine; the machine is shared, so
the times are upper bounds). Writes docs/results/baselines_measured.md; nothing here is asserted in the tests.
``--scale PARAM=FACTOR`` (repeatable, e.g. link_mass_scale=1.2, stiffness=0.8) runs a perturbed plant instead:
every joint's PARAM (fjr_mujoco.perturb names) multiplied by FACTOR (link_mass_scale: set to FACTOR), the
controller still built from the nominal model; use it with ``--out``.

    PYTHONPATH=. python benchmarks/baselines.py [--models ...] [--controllers ...] [--max-steps 200000]
    PYTHONPATH=. python benchmarks/baselines.py --models two_link_planar three_link --scale link_mass_scale=1.2 \
        --out docs/results/baselines_perturbed.md
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from fjr_mujoco.controllers import BASELINES
from fjr_mujoco.controllers.base import Controller
from fjr_mujoco.robot import available_models, load_robot
from fjr_mujoco.run import ReferenceSpec, RunSpec, build_run, plan_run

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs/results/baselines_measured.md"
DURATION = {"single_link": 20.0, "two_link_planar": 10.0, "two_link_paper": 20.0, "three_link": 6.0,
            "panda_flex": 0.5}  # [s]; the transient is the first half


class Timed(Controller):
    """Delegates to a controller and accumulates the wall time of compute + advance."""

    def __init__(self, inner: Controller):
        super().__init__(inner.n)
        self.inner, self.name, self.reference_order = inner, inner.name, inner.reference_order
        self.seconds, self.calls = 0.0, 0

    def reset(self, t, meas, ref):
        self.inner.reset(t, meas, ref)

    def compute(self, t, meas, ref):
        t0 = time.perf_counter()
        out = self.inner.compute(t, meas, ref)
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return out

    def advance(self, dt):
        t0 = time.perf_counter()
        self.inner.advance(dt)
        self.seconds += time.perf_counter() - t0

    def describe(self):
        return self.inner.describe()


def perturbed(robot, scale: dict[str, float]):
    """The plant: every joint's parameter multiplied by its factor (``*_scale`` parameters set to the factor)."""
    from fjr_mujoco.perturb import apply_changes, nominal_value

    changes = {}
    for param, f in scale.items():
        for j in robot.joint_names:
            key = f"{j}.{param}"
            changes[key] = f if param.endswith("_scale") else f * nominal_value(robot, key)
    return apply_changes(robot, changes)


def spec(name: str, cname: str, dt: float, record_every: int = 1) -> RunSpec:
    """The run of baseline ``cname`` on model ``name`` at physics step dt [s]: the law every step, the standard
    sinusoid about 'home' (q = 0 without one), the default gains (dsc_nonadaptive: the tuning rule's, from
    "consistent"), the Python loop (the timer is Python)."""
    robot = load_robot(name)
    home = robot.keyframe_link_angles("home")
    offset = (0.0,) * robot.n if home is None else tuple(float(q) for q in home)
    suggested = cname == "dsc_nonadaptive"
    return RunSpec.from_options(name, controller=cname, duration=DURATION[name], dt=dt, control_rate=math.inf,
                                initial="consistent" if suggested else "reference",
                                gains="suggested" if suggested else None, reference=ReferenceSpec(offset=offset),
                                record_every=record_every, backend="python", allow_large_dt=True,
                                max_steps=math.inf)


def run_one(name: str, cname: str, max_steps: int, scale: dict[str, float] | None = None) -> dict:
    robot = load_robot(name)
    dt = min(robot.model.opt.timestep, 0.2 / robot.fastest_mode())
    if cname == "dsc_nonadaptive":  # the tuning rule's step where that is smaller
        dt = min(dt, plan_run(spec(name, cname, dt)).suggestion.dt_max)
    T = DURATION[name]
    steps = int(round(T / dt))
    row = {"model": name, "controller": cname, "dt": dt, "duration": T, "steps": steps}
    if steps > max_steps:
        row["note"] = f"not run: needs dt = {dt:.3g} s, {steps:.3g} steps for {T:g} s (> {max_steps:.3g})"
        return row
    plan = plan_run(spec(name, cname, dt, record_every=max(1, steps // 20000)))
    run = build_run(plan, plant=perturbed(plan.robot, scale) if scale else None, wrap=Timed)
    timed = run.controller
    t0 = time.perf_counter()
    res = run.simulate()
    wall = time.perf_counter() - t0
    m = res.time >= T / 2
    row.update(wall_s=wall, compute_us=1e6 * timed.seconds / max(timed.calls, 1),
               peak_u=float(np.max(res.meta["peak_abs_u"])))
    if res.divergence is not None:
        dv = res.divergence
        row["note"] = f"diverged at t = {dv['time']:.3g} s ({dv['reason']}; {dv.get('likely_cause', '')})"
    elif m.any():
        row["max_z1"] = float(np.abs(res.signals["q1"][m] - res.signals["qd"][m]).max())
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=available_models())
    ap.add_argument("--controllers", nargs="*", default=list(BASELINES))
    ap.add_argument("--max-steps", type=int, default=200_000)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--scale", action="append", default=[], metavar="PARAM=FACTOR")
    a = ap.parse_args(argv)
    scale = {k: float(v) for k, v in (x.split("=", 1) for x in a.scale)}
    rows = []
    for name in a.models:
        for cname in a.controllers:
            row = run_one(name, cname, a.max_steps, scale)
            rows.append(row)
            print(row, flush=True)
    lines = ["# Baselines: measured (written by benchmarks/baselines.py)", "",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, shared with other "
             "jobs (compute times are upper bounds). Standard sinusoid about 'home', default gains, "
             + (f"perturbed plant (every joint: {scale}; controllers keep the nominal model); " if scale else
                "nominal plant; ") + "max |z1| over the second half of the run.", "",
             "| model | controller | dt [s] | duration [s] | max abs z1 [rad] | peak abs u [N m] | compute [us/step] "
             "| note |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        z1 = f"{r['max_z1']:.3g}" if "max_z1" in r else "-"
        pu = f"{r['peak_u']:.3g}" if "peak_u" in r else "-"
        cu = f"{r['compute_us']:.0f}" if "compute_us" in r else "-"
        lines.append(f"| {r['model']} | {r['controller']} | {r['dt']:.3g} | {r['duration']:g} | {z1} | {pu} | {cu} "
                     f"| {r.get('note', '')} |")
    a.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
