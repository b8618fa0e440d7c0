"""Long runs of the tuned DSC law: the slow upward drift of theta-hat, with and without projection.

The adaptation law of eq. 54, theta-hat' = gamma (omega1 |z2|^2 + omega2 |z4|^2) - sigma theta-hat, has a positive
driving term under the law's steady tracking error and a tiny leakage (sigma = 4e-4 1/s), so theta-hat grows
for as long as the run lasts. Every increase raises G1 = c2 + 1/2 + omega1 theta-hat and with it the fast link
pole -G1 lambda(M^-1 K), which the rotor stage of fjr_mujoco.tuning was sized to outrun for theta-hat up to
theta_growth * theta_hat0. This script runs the sinusoid of experiments/<model>.py twice for --duration seconds:

  printed adaptation   DSCOptions() (the law as printed, gains from the tuning rule)
  projection           DSCOptions(theta_bounds=(theta_hat0 / 10, theta_hat_linear_stable_max)): theta-hat
                       projected onto the range in which the rule's linearised loop is stable (a named
                       departure from the printed law)

and writes OUT/theta_drift.png (theta-hat and the per-second max |z1| of both runs), OUT/metrics.json,
OUT/summary.md. Measured on two_link_planar (150 s, dt = 4.06e-5 s, 2-3 min wall per run): the printed
adaptation tracks ever better as theta-hat grows (0.035 at 20 s, 0.076 at 100 s; max|z1| 0.054 rad over
[90, 100] s) and then diverges at t = 102.9 s with theta-hat = 0.077; with projection onto [0.001, 0.0313] the
run is bounded for the 150 s, max |z1| = 0.086 rad over [20, 150] s.

Usage: python experiments/theta_drift.py [--model two_link_planar] [--duration 150] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fjr_mujoco.errors import run_script  # noqa: E402
from fjr_mujoco.result import metrics, write_json  # noqa: E402
from fjr_mujoco.run import ReferenceSpec, RunSpec, build_run, plan_run  # noqa: E402

AMPLITUDE = 0.5  # sinusoid amplitude [rad] (as experiments/two_link_planar.py, three_link.py)
OMEGA = 1.0      # [rad/s]
Q_RANGE = {"three_link": (-1.0, 1.0)}  # design boxes of experiments/<model>.py (default: whole joint range)


def per_second_max(r, signal) -> tuple[np.ndarray, np.ndarray]:
    """(t_k, max over (t_k - 1, t_k] of signal) for whole seconds t_k (pure function of the result)."""
    ends = np.arange(1.0, np.floor(r.time[-1]) + 1.0) if r.time.size else np.array([])
    vals = np.array([np.max(signal[(r.time > t - 1) & (r.time <= t)]) for t in ends])
    return ends, vals


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="two_link_planar", help="model name or MJCF path (default two_link_planar)")
    p.add_argument("--duration", type=float, default=150.0, help="simulated time [s] (default 150)")
    p.add_argument("--out", default=None, help="output folder (default out/theta_drift/<model>)")
    a = p.parse_args(argv)
    name = Path(a.model).stem
    out = Path(a.out or f"out/theta_drift/{name}")
    spec = RunSpec.from_options(model=a.model, gains="suggested", initial="consistent", duration=a.duration,
                   design_box=Q_RANGE.get(a.model), reference=ReferenceSpec(amplitude=AMPLITUDE, omega=OMEGA),
                                transient=min(20.0, 0.5 * a.duration), record_rate=1000.0, max_steps=math.inf)
    plan = plan_run(spec)
    sug, dt = plan.suggestion, plan.dt
    lo, hi = sug.theta_projection
    print(sug.summary(), flush=True)
    runs, table = {}, {}
    for label, bounds in (("printed adaptation", None), ("projection", (lo, hi))):
        t0 = time.perf_counter()
        p_run = plan_run(spec.with_options(theta_bounds=bounds))
        r = build_run(p_run).simulate(meta={"config": label})
        met = metrics(r, t_transient=p_run.transient)
        met.update(wall_s=time.perf_counter() - t0, theta_bounds=bounds, dt=dt)
        runs[label], table[label] = r, met
        r.save(out / "results" / f"{label.replace(' ', '_')}.npz")
        status = (f"DIVERGED at {r.time[-1]:.4g} s: {r.divergence['likely_cause']}" if r.diverged
                  else f"bounded, max|z1| (t >= {met['t_transient']:g} s) = {met['max_abs_error']:.4g} rad")
        print(f"{label}: {status}; theta-hat max {met['theta_hat_max']:.4g}; wall {met['wall_s']:.0f} s", flush=True)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, r in runs.items():
        line, = axes[0].plot(r.time, r["theta_hat"], label=label)
        ts, ez = per_second_max(r, np.max(np.abs(r["q1"] - r["qd"]), axis=1))
        axes[1].plot(ts, ez, ".-", color=line.get_color(), label=label)
        if r.diverged:
            for ax in axes:
                ax.axvline(r.time[-1], color=line.get_color(), ls=":", lw=1)
    axes[0].axhline(hi, color="k", ls="--", lw=0.8, label="theta_hat_linear_stable_max")
    axes[0].set_ylabel("theta-hat [-]")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("max |z1| per second [rad]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{name}: tuned DSC, theta-hat drift (dt = {dt:.3g} s)", fontsize=10)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "theta_drift.png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    write_json(out / "metrics.json", {"model": name, "tuning": sug.report, "runs": table})
    lines = [f"# {name}: theta-hat drift of the tuned DSC law", "", sug.summary(), "",
             "| run | theta-hat projection | outcome | theta-hat max | max abs z1 (t >= window) [rad] |",
             "|---|---|---|---|---|"]
    for label, met in table.items():
        dv = met.get("divergence")
        proj = "none (printed)" if met["theta_bounds"] is None else "[{:.3g}, {:.3g}]".format(*met["theta_bounds"])
        lines.append(f"| {label} | {proj} | " + (f"diverged at {dv['time']:.4g} s" if dv else "bounded") +
                     f" | {met['theta_hat_max']:.4g} | {met['max_abs_error']:.4g} |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out}/theta_drift.png, summary.md, metrics.json")
    return 0


if __name__ == "__main__":
    sys.exit(run_script(main, "theta_drift"))
