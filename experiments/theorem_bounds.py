"""The theorems' ultimate bounds at the gains each run uses (issue 23 part 4): docs/results/theorem_bounds.md.

    python experiments/theorem_bounds.py [--duration 4]

For each row a run is built by the run builder (``fjr run``'s defaults unless the row says otherwise), simulated,
and :func:`fjr_mujoco.guarantee.run_bound` evaluates Theorem 1's or 2's bound sqrt(2 d/c) at its gains, with
the conditions it rests on; the measured max |z1| (after the metrics window's start) stands beside it. Nothing is
fitted from the run except eta_1, eta_2 of Theorem 2 (sup |x3*'|, |x4*'| along the record, stated in the module).
"""

from __future__ import annotations

import argparse
import sys

from _pages import ROOT, commit, reading_section

from fjr_mujoco.errors import FjrError
from fjr_mujoco.guarantee import run_bound
from fjr_mujoco.result import metrics
from fjr_mujoco.run import RunSpec, build_run, plan_run

DOC = ROOT / "docs" / "results" / "theorem_bounds.md"
NONVACUOUS = (("sigma", 2.0), ("gamma", 1e3), ("tau4", 3e-3))  # tests/test_guarantee.py's gains
ROWS = (
    ("single_link case a, paper gains", dict(model="single_link", case="a")),
    ("single_link case b, paper gains", dict(model="single_link", case="b")),
    ("single_link case a, backstepping, paper gains", dict(model="single_link", case="a",
                                                            controller="backstepping")),
    ("single_link case a, sigma 2, gamma 1e3, tau4 3 ms, dt 1e-4 s", dict(model="single_link", case="a",
                                                                          gain=NONVACUOUS, dt=1e-4)),
    ("two_link_paper (defaults)", dict(model="two_link_paper")),
    ("two_link_planar (defaults)", dict(model="two_link_planar")),
    ("three_link (defaults)", dict(model="three_link")),
    ("panda_flex (defaults)", dict(model="panda_flex")),
    ("two_link_planar, backstepping (defaults)", dict(model="two_link_planar", controller="backstepping")),
)


def _row(label: str, kw: dict, duration: float) -> str:
    try:
        plan = plan_run(RunSpec.from_options(duration=duration, **kw))
        run = build_run(plan)
        r = run.simulate()
    except FjrError as exc:
        return f"| {label} | refused: {str(exc).splitlines()[0][:120]} | | | | | |"
    b = run_bound(plan, r)
    met = metrics(r, t_transient=plan.transient)
    err = "diverged" if r.diverged else f"{met['max_abs_error']:.3g}"
    if b.get("theorem") is None:
        return f"| {label} | {b['why']} | | | | | {err} |"
    unmet = [c["name"] for c in b["conditions"] if c["holds"] is False]
    return (f"| {label} | {b['theorem']} | {b['theta']:.3g} | {b['c']:.3g} ({b['c_set_by']}) | "
            f"{b['d_adaptation'] / b['d']:.3g} | **{b['bound_z1']:.3g}** | {err} | "
            f"{', '.join(unmet) if unmet else 'none'} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="seconds per run (default 4)")
    a = ap.parse_args(argv)
    lines = ["# The theorems' ultimate bounds at the gains that run",
             "",
             f"Written by `experiments/theorem_bounds.py --duration {a.duration:g}` at commit {commit()}. Each run "
             "is built by the run builder (`fjr run`'s defaults: the arm's control rate and rating) and "
             "`fjr_mujoco.guarantee.run_bound` evaluates the applicable theorem at its gains (also in every "
             "`fjr run`'s metrics.json, key `theorem_bound`). Bound = sqrt(2 d / c) on |z1| [rad]; "
             "\"share of d\" is the part sigma theta^2/(2 gamma) that the unknown theta brings; theta is the "
             "design's (Assumption 2-3 constants), never fitted. Conditions that are never established by a "
             "simulation (the continuous-time loop; Theorem 2's eta along the run only; the deflection estimate's "
             "enlarged theta0) are listed in metrics.json and not repeated here.",
             "",
             "| run | theorem | theta | c [1/s] (set by) | share of d | bound [rad] | max abs z1 [rad] "
             "| conditions not met |",
             "|---|---|---|---|---|---|---|---|"]
    for label, kw in ROWS:
        print(f"theorem_bounds: {label}", file=sys.stderr)
        lines.append(_row(label, kw, a.duration))
    lines += ["", *reading_section(DOC)]
    DOC.write_text("\n".join(lines) + "\n")
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
