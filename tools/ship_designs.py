"""The shipped nominal-model searches of ``examples/designs/``: the default knobs of the shipped arms.

    python tools/ship_designs.py write [MODEL ...]   # search each model's default DSC run, write MODEL.json
    python tools/ship_designs.py check               # every record still matches its model's default run

A record holds what :func:`fjr_mujoco.rule_search.search` chose for ``RunSpec(model=MODEL)`` (the DSC's
derived variant at the arm's control rate and rating, from the reference): the rule's link bandwidth and bias
rate, every candidate it simulated, and the key of the run and the compiled nominal model it is the search of.
``fjr run MODEL`` takes these knobs when the key matches (``RunSpec.dsc.knobs = "auto"``, the default) and says
so; any other run, or an edited model, falls back to the rule. ``check`` fails when a model or a default has
changed since the record was written (regenerate with ``write``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "examples" / "designs"
#: the shipped arms whose default DSC run is a derived variant (the single link's default is the printed law)
MODELS = ("panda_flex", "two_link_planar", "two_link_paper", "three_link")


def write(models) -> None:
    from fjr_mujoco.atomic import write_text
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.rule_search import search, ship_record
    from fjr_mujoco.run import RunSpec
    FOLDER.mkdir(parents=True, exist_ok=True)
    for m in models:
        spec = RunSpec(model=m)
        print(f"{m}: searching", flush=True)
        res = search(spec, use_cache=False, progress=lambda c: print(
            f"  {c.link_bandwidth:.4g} rad/s, bias {c.bias_rate:g}: {c.score:.4g} ({c.reason})", flush=True))
        rec = ship_record(res, spec, load_robot(m), command=f"python tools/ship_designs.py write {m}")
        write_text(FOLDER / f"{m}.json", json.dumps(rec, indent=1) + "\n")
        print(f"{m}: {res.summary()}", flush=True)


def check() -> int:
    from fjr_mujoco.designs import ship_ident, ship_key
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.run import RunSpec
    bad = 0
    for m in MODELS:
        path = FOLDER / f"{m}.json"
        if not path.exists():
            print(f"{path}: missing")
            bad += 1
            continue
        rec = json.loads(path.read_text())
        ident = ship_ident(RunSpec(model=m), load_robot(m))
        if rec["key"] != ship_key(ident):
            diff = sorted(k for k in ident["spec"] if ident["spec"][k] != rec["ident"]["spec"].get(k))
            model = "the model changed; " if ident["model"] != rec["ident"]["model"] else ""
            print(f"{path}: stale ({model}options changed: {', '.join(diff) or 'none'}; settings or version "
                  f"{'same' if not diff and not model else 'may differ'})")
            bad += 1
        else:
            print(f"{path}: matches")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("models", nargs="*", default=list(MODELS))
    sub.add_parser("check")
    a = ap.parse_args()
    if a.cmd == "write":
        write(a.models)
        return 0
    return check()


if __name__ == "__main__":
    sys.exit(main())
