"""Theorem 1 (adaptive backstepping) on the arms with the x3* variants and tuning.suggest_backstepping.

Every run is built by the run builder (``fjr_mujoco.run``, as ``fjr run --controller backstepping`` builds it):
Sinusoid 0.5 rad, 0.5 rad/s, phase i pi/4 per joint, initial state "reference", bounds designed on the reference's
box widened by 0.5 rad (``--design-box`` of the run builder's default), corrected u-law, metrics after
min(5 s, duration / 4). Three tables:
  variants   each x3 law at dt = 5e-4 and 1e-4 s on two_link_planar and three_link (20 s; "unreachable" with the
             rule's reason where no link bandwidth passes its sampled-loop check);
  stages     the rule's stage rates: stage3 (c3 + 1 = stage3 / dt) and rotor (c4 = rotor b1 / dt) against max |z1|
             and the start-up torque (4 s);
  defaults   ``fjr run MODEL --controller backstepping`` defaults with the step check at dt / 2 (20 s; panda_flex
             10 s on the Python loop with CasADi, only with --panda: about 4 min per run plus 8 min for its check).
Writes OUT/results.json and OUT/summary.md (markdown tables as in docs/theory/derivations.md, "Theorem 1 variants").

Usage: python experiments/backstepping_arms.py [--out DIR] [--only variants|stages|defaults] [--panda]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

from fjr_mujoco.controllers.backstepping import X3_LAWS
from fjr_mujoco.errors import FjrError, run_script
from fjr_mujoco.result import metrics, write_json

ARMS = ("two_link_planar", "three_link")
VARIANT_DTS = (5e-4, 1e-4)     # [s]
VARIANT_DURATION = 20.0        # [s]
STAGE_DURATION = 4.0           # [s]
STAGE_DT = {"two_link_planar": 5e-4, "three_link": 1e-4}  # the run builder's affordable_dt [s]
STAGE3 = (0.1, 0.25, 0.5)      # c3 + 1 = stage3 / dt
ROTOR = (0.5, 1.0, 1.5)        # c4 = rotor b1 / dt
DEFAULT_RUNS = (("two_link_planar", 20.0), ("three_link", 20.0))
PANDA_RUN = ("panda_flex", 10.0)
CHECK_FACTOR = 0.5             # --check-dt's default


def _spec(model: str, duration: float, **kw):
    from fjr_mujoco.run import RunSpec
    return RunSpec.from_options(model=model, controller="backstepping", duration=duration, **kw)


def _measure(plan, *, check: bool = False) -> dict:
    from fjr_mujoco.convergence import TOL_RAD, check_dt
    from fjr_mujoco.run import build_run
    t0 = time.perf_counter()
    r = build_run(plan).simulate()
    wall = time.perf_counter() - t0
    m = metrics(r, t_transient=plan.transient)
    row = {"dt": plan.dt, "duration": plan.spec.duration, "transient": plan.transient, "c1": plan.gains.c1,
           "c3": plan.gains.c3, "c4": plan.gains.c4, "bandwidth": plan.suggestion.bandwidth,
           "max_abs_error": m["max_abs_error"], "peak_torque": m["peak_torque"], "rms_torque": m["rms_torque"],
           "diverged": m["diverged"], "wall_s": wall, "backend": r.meta.get("backend")}
    if check:
        t1 = time.perf_counter()
        v = check_dt(lambda dt: build_run(plan.at_dt(dt)).simulate(), plan.dt, factor=CHECK_FACTOR, tol_rad=TOL_RAD,
                     t_transient=plan.transient, base=r)
        row.update(check=v.as_dict()["message"], check_wall_s=time.perf_counter() - t1)
    return row


def variants() -> list[dict]:
    from fjr_mujoco.run import plan_run
    rows = []
    for model in ARMS:
        for law in X3_LAWS:
            for dt in VARIANT_DTS:
                base = {"model": model, "x3_law": law, "dt": dt}
                try:
                    plan = plan_run(_spec(model, VARIANT_DURATION, x3_law=law, gains="suggested", dt=dt,
                                          design_box=(-1.0, 1.0)))
                except FjrError as exc:
                    rows.append({**base, "status": f"unreachable: {exc}"})
                    continue
                rows.append({**base, "status": "ok", **_measure(plan)})
                print(rows[-1], flush=True)
    return rows


def stages() -> list[dict]:
    from fjr_mujoco import tuning
    from fjr_mujoco.run import plan_run
    rows = []
    for model in ARMS:
        plan = plan_run(_spec(model, STAGE_DURATION, dt=STAGE_DT[model]))
        for st3 in STAGE3:
            for rot in ROTOR:
                base = {"model": model, "stage3": st3, "rotor": rot}
                try:
                    s = tuning.suggest_backstepping(plan.robot, plan.design, dt=plan.dt, stage3=st3, rotor=rot)
                except FjrError as exc:
                    rows.append({**base, "status": f"unreachable: {exc}"})
                    continue
                p = replace(plan, suggestion=s, gains=s.gains, bs_options=s.options, bounds=s.bounds)
                rows.append({**base, "status": "ok", **_measure(p)})
                print(rows[-1], flush=True)
    return rows


def defaults(panda: bool) -> list[dict]:
    from fjr_mujoco.run import plan_run
    rows = []
    for model, duration in DEFAULT_RUNS + ((PANDA_RUN,) if panda else ()):
        rows.append({"model": model, **_measure(plan_run(_spec(model, duration)), check=True)})
        print(rows[-1], flush=True)
    return rows


def _md(rows: list[dict], keys: tuple[str, ...]) -> list[str]:
    def fmt(v):
        return f"{v:.3g}" if isinstance(v, float) else str(v)
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(k, "-")) for k in keys) + " |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/backstepping_arms")
    ap.add_argument("--only", choices=("variants", "stages", "defaults"), default=None)
    ap.add_argument("--panda", action="store_true", help="also the panda_flex default run (Python loop, ~12 min)")
    a = ap.parse_args()
    res, md = {}, []
    if a.only in (None, "variants"):
        res["variants"] = variants()
        md += ["## x3 laws (20 s)", ""] + _md(res["variants"], ("model", "x3_law", "dt", "status", "bandwidth", "c1",
                                                               "max_abs_error", "peak_torque", "wall_s")) + [""]
    if a.only in (None, "stages"):
        res["stages"] = stages()
        md += ["## stage rates (4 s)", ""] + _md(res["stages"], ("model", "stage3", "rotor", "status", "bandwidth",
                                                                "max_abs_error", "peak_torque")) + [""]
    if a.only in (None, "defaults"):
        res["defaults"] = defaults(a.panda)
        md += ["## fjr run defaults, step check at dt/2", ""] + _md(
            res["defaults"], ("model", "dt", "duration", "bandwidth", "c1", "c3", "c4", "max_abs_error",
                              "peak_torque", "rms_torque", "wall_s", "check", "check_wall_s", "backend")) + [""]
    out = Path(a.out)
    write_json(out / "results.json", res)
    (out / "summary.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    sys.exit(run_script(main, "backstepping_arms"))
