"""The table of docs/results/command_limits.md: the default DSC with and without the command limits
(``--command-limits rated``: the rotor filter's input within the deflection a rated motor can hold, with the
compensated errors; docs/theory/derivations.md, "Command limits") where the default saturates.

    python tools/command_limits_table.py [--duration 10] [--out docs/results/command_limits.md]

Every run is built by the run builder as ``fjr run MODEL [ARGS] --duration 10`` builds it (defaults otherwise: 1 kHz,
the models' ratings, from the reference); the metrics are :func:`fjr_mujoco.result.metrics` of the run (window
t >= the plan's transient).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: (model, label, run options): the cases of issue 22 where the default DSC saturates
NONE = ("", {})
#: the ablation: the limits without the compensated errors (DSCOptions.compensated=False; no command-line flag)
UNCOMPENSATED = (" --command-limits rated, compensation off", {"command_limits": "rated", "_compensated": False})
RATED = (" --command-limits rated", {"command_limits": "rated"})
MARGIN2 = (" --command-limits rated --deflection-margin 2", {"command_limits": "rated", "deflection_margin": 2.0})
#: (model, label, run options, the limits compared): where the default DSC saturates (issue 22), then the arms where
#: it does not (does the option cost anything there?)
CASES = (("two_link_paper", "dsc", {}, (NONE, RATED, MARGIN2, UNCOMPENSATED)),
         ("two_link_paper", "dsc --link-bandwidth search", {"link_bandwidth": "search"}, (NONE, RATED, MARGIN2)),
         ("three_link", "dsc", {}, (NONE, RATED, MARGIN2, UNCOMPENSATED)),
         ("two_link_planar", "dsc", {}, (NONE, RATED)),
         ("panda_flex", "dsc", {}, (NONE, RATED, MARGIN2)))


def _load() -> str:
    return " / ".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "command_limits.md"))
    a = ap.parse_args()
    from fjr_mujoco.result import metrics
    from fjr_mujoco.run import RunSpec, build_run, plan_run

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    load0 = _load()
    rows = []
    for model, label, opts, limits in CASES:
        for extra_label, extra in limits:
            search = opts.get("link_bandwidth") == "search"
            extra = dict(extra)
            compensated = extra.pop("_compensated", True)
            spec = RunSpec.from_options(model=model, controller="dsc", duration=a.duration, **extra,
                                        **{k: v for k, v in opts.items() if k != "link_bandwidth"})
            if search:  # as fjr run --link-bandwidth search: the rule's knobs searched on the nominal model
                from fjr_mujoco.rule_search import search as rule_search
                spec = rule_search(spec).spec
            plan = plan_run(spec)
            if not compensated:
                from dataclasses import replace
                plan = replace(plan, dsc_options=replace(plan.dsc_options, compensated=False))
            t0 = time.perf_counter()
            r = build_run(plan).simulate()
            wall = time.perf_counter() - t0
            m = metrics(r, t_transient=plan.transient)
            row = dict(model=model, label=label + extra_label, err=m["max_abs_error"], peak=m["peak_torque"],
                       applied=m["peak_torque_applied"], sat=m["saturation_fraction"], diverged=r.divergence,
                       wall=wall, backend=r.meta["backend"], transient=plan.transient,
                       theta=float(np.asarray(r["theta_hat"])[-1]))
            if "xi1" in r.signals:
                late = r.time >= plan.transient
                row["xi1"] = float(np.max(np.abs(r["xi1"][late])))
                row["limited"] = float(np.mean(np.any(np.abs(r["x3_cmd"] - r["x3_star"]) > 0, axis=1)))
            rows.append(row)
            print(row, flush=True)
    load1 = _load()
    lines = [
        f"<!-- written by `python tools/command_limits_table.py --duration {a.duration:g}` at commit {commit}"
        + (" (plus uncommitted changes)" if dirty else "") + " -->",
        "# Command limits for the DSC (issue 22 part 4)",
        "",
        f"`fjr run MODEL --controller dsc [ARGS] --duration {a.duration:g}` at the defaults (1 kHz, the models' "
        "ratings, from the reference, the real-drive elements on), with and without `--command-limits rated` "
        "(docs/theory/derivations.md, \"Command limits\": x3c = x1 + sat_D(x3* - x1), D = margin x rating / K; "
        "theta-hat and b-hat driven by the compensated error v2 = z2 - xi2). Columns: max |z1| over t >= "
        f"{rows[0]['transient']:g} s [rad]; peak commanded and applied |u| [N m]; the fraction of control "
        "periods at the rating; theta-hat at the end; the fraction of control periods whose x3* was limited; "
        "max |xi1| over the window (the part of z1 the compensation attributes to the limit) [rad]. "
        f"Loop: {rows[0]['backend']}. Load average (1 / 5 / 15 min) on this 2-core machine shared with other "
        f"work: {load0} at the start, {load1} at the end. Reading: docs/theory/derivations.md, \"Command limits\" "
        "(what the option does to Theorem 2's guarantee) and the README's results table.",
        "",
        "| model | run | max \\|z1\\| [rad] | peak commanded \\|u\\| | peak applied \\|u\\| | saturated periods | "
        "theta-hat(end) | x3* limited | max \\|xi1\\| [rad] | diverged | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        dv = "no" if r["diverged"] is None else f"at t = {r['diverged']['time']:.3g} s"
        lim = f"{100 * r['limited']:.3g} %" if "limited" in r else "-"
        xi = f"{r['xi1']:.3g}" if "xi1" in r else "-"
        lines.append(f"| {r['model']} | {r['label']} | {r['err']:.3g} | {r['peak']:.3g} | {r['applied']:.3g} | "
                     f"{100 * r['sat']:.3g} % | {r['theta']:.3g} | {lim} | {xi} | {dv} | {r['wall']:.1f} |")
    lines.append("")
    Path(a.out).write_text("\n".join(lines))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
