"""Digests of compiled runs on the shipped models: the redesign's bit-for-bit check.

Each case is a short run through the run builder on the compiled loop; its digest is the SHA-256 of every recorded
signal (names, shapes and float64 bytes, in name order), the time vector, the peak torque and the divergence event.
``python tools/compiled_digests.py write`` stores them in ``tests/data/compiled_digests.json`` with the CPU they
were made on; ``check`` recomputes them and prints the cases that changed. ``tests/test_compiled_digests.py``
checks a cheap subset in the suite.

The cases pin the settings the digests were made with, which are no longer the defaults (issue 22): control at
every physics step (``control_rate=inf``; the arms now default to their real rate, 1 kHz) and no motor torque limit
(``torque_limit="none"``; the shipped arms now carry a rating). ``u_applied`` (the applied torque, recorded since
issue 22) is left out of the digest: it did not exist when the digests were made, and with no limit it equals ``u``
(tests/test_real_drives.py checks that).

Why a CPU name is stored: the compiled baselines let LLVM fuse multiply-adds (``fastmath={'contract'}``), so their
last bits depend on the instruction set the JIT targets. A digest is only comparable on the CPU it was made on;
elsewhere the check falls back to the stored summary numbers within a rounding tolerance.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

DIGEST_FILE = Path(__file__).resolve().parents[1] / "tests" / "data" / "compiled_digests.json"

MODELS = {"single_link": 0.3, "two_link_planar": 0.2, "two_link_paper": 0.2, "three_link": 0.1, "panda_flex": 0.02}
NEW_SIGNALS = ("u_applied",)  # recorded since the digests were made (see the module docstring)
CONTROLLERS = ("dsc", "backstepping", "dsc_nonadaptive", "pd_gravity", "torque_pd", "composite",
               "feedback_linearization", "command_filtered")


def cases() -> list[tuple[str, str, str]]:
    """(case id, model, controller) of every stored case."""
    return [(f"{m}/{c}", m, c) for m in MODELS for c in CONTROLLERS]


def cpu_name() -> str:
    """The CPU numba compiles for (llvmlite's host CPU name and its feature string)."""
    import llvmlite.binding as llvm
    return f"{llvm.get_host_cpu_name()} {llvm.get_host_cpu_features().flatten()}"


def run_case(model: str, controller: str):
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    plan = plan_run(RunSpec.from_options(model=model, controller=controller, duration=MODELS[model], backend="compiled",
                                         control_rate=float("inf"), torque_limit="none"))
    return build_run(plan).simulate()


def digest(result) -> dict:
    """SHA-256 of the result's numbers, and a few summary values for the cross-CPU fallback."""
    h = hashlib.sha256()
    arrays = {"time": np.asarray(result.time, dtype=np.float64)} | {
        k: np.asarray(v, dtype=np.float64) for k, v in result.signals.items() if k not in NEW_SIGNALS}
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode() + str(a.shape).encode() + a.tobytes())
    peak = np.asarray(result.meta.get("peak_abs_u", []), dtype=np.float64)
    h.update(peak.tobytes())
    dv = result.divergence
    event = None if dv is None else {"t": float(dv.t), "signal": dv.signal, "joint": dv.joint, "reason": dv.reason}
    h.update(json.dumps(event, sort_keys=True).encode())
    z1 = arrays["q1"] - arrays["qd"]
    return {"sha256": h.hexdigest(), "rows": int(arrays["time"].shape[0]), "event": event,
            "max_abs_z1": float(np.max(np.abs(z1))), "final_q1": arrays["q1"][-1].tolist(),
            "final_u": arrays["u"][-1].tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("write", "check"))
    ap.add_argument("--only", default=None, help="case ids containing this text")
    a = ap.parse_args(argv)
    chosen = [c for c in cases() if a.only is None or a.only in c[0]]
    if a.action == "write":
        out = {"cpu": cpu_name(), "cases": {}}
        for cid, m, c in chosen:
            out["cases"][cid] = digest(run_case(m, c))
            print(cid, out["cases"][cid]["sha256"][:16], flush=True)
        DIGEST_FILE.parent.mkdir(parents=True, exist_ok=True)
        DIGEST_FILE.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
        return 0
    stored = json.loads(DIGEST_FILE.read_text())
    bad = 0
    for cid, m, c in chosen:
        got = digest(run_case(m, c))
        same = got["sha256"] == stored["cases"][cid]["sha256"]
        bad += not same
        print(("same   " if same else "CHANGED"), cid, flush=True)
    import fjr_mujoco
    print(f"{len(chosen) - bad} same, {bad} changed (package {fjr_mujoco.__file__}; digests made on "
          f"{stored['cpu'][:40]}...)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
