"""Why the backstepping controller (Theorem 1) diverges, and whether any documented configuration tracks.

Paper single-link cases a and b, Sinusoid(1) reference, initial="reference", printed phi, paper gains; 20 s.
Sweeps (docs/theory/derivations.md, "Investigation"):
  dt     : physics/control step 1e-3, 1e-4, 2e-5 s at nu = 1, 1e2, 1e4 (corrected and printed law);
  nu     : logspace(-2, 6, 9) at dt = 1 ms (corrected law);
  knownB : law="knownB" (B = J known, a departure from Assumption 2) with and without cancel_a2, nu sweep;
  theta_hat0: theta-hat(0) = 1, 10, 102 (= kappa, Lemma 2's theta) instead of 0.1;
  proj   : theta-hat projected onto [0.05, 1] (corrected, knownB).
Each row: tracks (no divergence to 20 s), the divergence time, max|z1| over [5, 20] s, peak |u|. Each run is a
RunSpec (paper case, gain overrides, the backstepping options, the dt in its loop part) built by fjr_mujoco.run on
the Python loop.

    PYTHONPATH=. python experiments/backstepping_investigation.py [--quick] [--jobs 2]
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from fjr_mujoco.errors import run_script
from fjr_mujoco.result import metrics, write_json
from fjr_mujoco.run import RunSpec, build_run

DURATION = 20.0
T_TRANSIENT = 5.0


def config_spec(cfg: dict) -> RunSpec:
    """The run of one configuration: the paper case, the printed phi, the paper's gains with nu and theta-hat(0)
    of the configuration, its step-4 law and options, at its dt (the law every step, Python loop)."""
    return RunSpec.from_options(
        "single_link", controller="backstepping", case=cfg["case"], duration=cfg.get("duration", DURATION),
        initial="reference", bounds="printed", gain=(("nu", float(cfg["nu"])),
                                                     ("theta_hat0", float(cfg.get("theta_hat0", 0.1)))),
        law=cfg["law"], cancel_a2=cfg.get("cancel_a2", False), theta_bounds=cfg.get("theta_bounds"),
        dt=cfg["dt"], allow_large_dt=True, backend="python")


def run_config(cfg: dict) -> dict:
    r = build_run(config_spec(cfg)).simulate()
    met = metrics(r, t_transient=T_TRANSIENT)
    u = np.abs(r["u"])
    return {**cfg, "tracks": not r.diverged, "t_div": float(r.divergence["time"]) if r.diverged else None,
            "max_abs_z1": met["max_abs_error"], "peak_u": float(np.max(u)) if u.size else float("nan"),
            "theta_hat_end": float(r["theta_hat"][-1]),
            "max_psi": float(max(np.max(np.abs(r[k])) for k in ("psi1", "psi2", "psi3", "psi4")))}


def configs(quick: bool = False) -> list[dict]:
    out = []
    for case in ("a", "b"):
        for dt in ((1e-3, 1e-4) if quick else (1e-3, 1e-4, 2e-5)):
            for nu in (1.0, 1e2, 1e4):
                out.append({"sweep": "dt", "case": case, "law": "corrected", "nu": nu, "dt": dt})
                out.append({"sweep": "dt", "case": case, "law": "printed", "nu": nu, "dt": dt})
        for nu in np.logspace(-2, 6, 9):
            if float(nu) not in (1.0, 1e2, 1e4):
                out.append({"sweep": "nu", "case": case, "law": "corrected", "nu": float(nu), "dt": 1e-3})
        for nu in (1e-2, 1.0, 1e2, 1e4, 1e6):
            for ca2 in (False, True):
                out.append({"sweep": "knownB", "case": case, "law": "knownB", "nu": nu, "dt": 1e-3,
                            "cancel_a2": ca2})
            out.append({"sweep": "cancel_a2", "case": case, "law": "corrected", "nu": nu, "dt": 1e-3,
                        "cancel_a2": True})
        for th0 in (1.0, 10.0, 102.0):  # theta-hat(0) up to kappa = 102 (Lemma 2's theta, both cases)
            for law, ca2 in (("corrected", False), ("knownB", True)):
                for nu in (1.0, 1e4):
                    out.append({"sweep": "theta_hat0", "case": case, "law": law, "nu": nu, "dt": 1e-3,
                                "cancel_a2": ca2, "theta_hat0": th0})
        for law in ("corrected", "knownB"):
            for nu in (1.0, 1e4):
                out.append({"sweep": "proj", "case": case, "law": law, "nu": nu, "dt": 1e-3,
                            "theta_bounds": (0.05, 1.0)})
    return out


def table(rows: list[dict]) -> str:
    lines = ["| sweep | case | law | cancel_a2 | proj | theta-hat(0) | nu | dt [s] | tracks | diverges at t [s] "
             "| max abs z1 [5,20] s [rad] | peak abs u [N m] | max psi |", "|" + "---|" * 13]
    for r in rows:
        lines.append(f"| {r['sweep']} | {r['case']} | {r['law']} | {r.get('cancel_a2', False)} | "
                     f"{r.get('theta_bounds') or '-'} | {r.get('theta_hat0', 0.1):g} | {r['nu']:g} | "
                     f"{r['dt']:g} | {r['tracks']} | "
                     f"{'-' if r['t_div'] is None else format(r['t_div'], '.3f')} | {r['max_abs_z1']:.4g} | "
                     f"{r['peak_u']:.3g} | {r['max_psi']:.3g} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/backstepping_investigation")
    ap.add_argument("--quick", action="store_true", help="skip dt = 2e-5")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated sweeps to run (default all)")
    a = ap.parse_args()
    cfgs = configs(a.quick)
    if a.only:
        cfgs = [c for c in cfgs if c["sweep"] in a.only.split(",")]
    rows = []
    with Pool(a.jobs) as pool:
        for row in pool.imap(run_config, cfgs):
            rows.append(row)
            print(table([row]).splitlines()[-1], flush=True)
    out = Path(a.out) / (a.only.replace(",", "_") or "all")
    write_json(out / "results.json", {"runs": rows, "duration_s": DURATION, "t_transient_s": T_TRANSIENT})
    md = table(rows)
    (out / "results.md").write_text(md + "\n")
    print(md)


if __name__ == "__main__":
    sys.exit(run_script(main, "backstepping_investigation"))
