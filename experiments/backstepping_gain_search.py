"""Gain search for the backstepping law of Theorem 1 (corrected) on the paper's single-link cases a and b.

Only the designer's constants change (Theorem 1 holds for any c_i, delta_j, eps_j, gamma, sigma, nu > 0); the
plant, the printed phi and the law are those of docs/theory/derivations.md. Reference Sinusoid(1) (0.5 rad, 0.5 rad/s),
initial = "reference", 20 s, metrics over [5, 20] s.

Part 1, linearisation (no MuJoCo): the closed loop of the single-link equations
    I x2' = -Mgl sin x1 - K (x1 - x3),   J x4' = u - B x4 + K (x1 - x3)
(case b's bounded disturbances left out) is linearised with theta-hat frozen (theta-hat' ~ gamma = 5.5e-4)
at 25 points of the ideal trajectory (x1 = qd, x2 = qd', x3 = qd + (I qd'' + Mgl sin qd)/K, x4 = x3'), by
central differences of ``BacksteppingLaw.evaluate``. Reported: the largest real part of the eigenvalues over the
points and over theta-hat in {0.1, 0.5} (negative: the frozen loop is stable everywhere on the path).
Part 2, simulation: the grid below in MuJoCo, each run a RunSpec (paper case, gain overrides, the dt in its loop
part) built by fjr_mujoco.run on the Python loop, with divergence = |u| > 1e8 N m.

    PYTHONPATH=. python experiments/backstepping_gain_search.py [--jobs 2] [--only lin|sim]

writes OUT/linearisation.md, OUT/simulation.md and OUT/results.json (deterministic: no wall time recorded).
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from fjr_mujoco.controllers.backstepping import BacksteppingGains, BacksteppingLaw, paper_case_constants
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.errors import run_script
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics, write_json
from fjr_mujoco.run import RunSpec, build_run

DURATION = 20.0          # simulated time [s]
T_TRANSIENT = 5.0        # metrics window start [s]
LIN_THETA = (0.1, 0.5)   # frozen theta-hat values of the linearisation [-]
LIN_POINTS = 25          # trajectory points over two reference periods (4 pi / 0.5 rad/s = 25 s)
FD_STEP = 1e-6           # central-difference step of the Jacobian [rad, rad/s]


# ---- part 1: linearisation -------------------------------------------------------------------------------------

def _rhs(law: BacksteppingLaw, p: dict, x: np.ndarray, r: tuple, th: float) -> np.ndarray:
    x1, x2, x3, x4 = x
    ev = law.evaluate(Measurement(np.array([x1]), np.array([x2]), np.array([x3]), np.array([x4])), r, th)
    u = float(ev["u"][0])
    return np.array([x2, (-p["Mgl"] * np.sin(x1) - p["K"] * (x1 - x3)) / p["I"], x4,
                     (u - p["B"] * x4 + p["K"] * (x1 - x3)) / p["J"]])


def _ideal_state(ref: Sinusoid, p: dict, t: float, h: float = 1e-4) -> np.ndarray:
    def x3(s):
        q = ref(s)
        return q.qd[0] + (p["I"] * q.ddqd[0] + p["Mgl"] * np.sin(q.qd[0])) / p["K"]
    q = ref(t)
    return np.array([q.qd[0], q.dqd[0], x3(t), (x3(t + h) - x3(t - h)) / (2 * h)])


def linear_max_real(case: str, gains: BacksteppingGains, th: float, law: str = "corrected") -> float:
    """Largest real part of the closed-loop eigenvalues, theta-hat frozen at ``th``, along the ideal trajectory
    [1/s]."""
    p, ref = paper_case(case).parameters, Sinusoid(1)
    L = BacksteppingLaw(1, paper_bounds(case, "printed"), paper_case_constants(case), gains, law)
    worst = -np.inf
    for t in np.linspace(0.0, 4 * np.pi / 0.5, LIN_POINTS, endpoint=False):
        r = tuple(ref.derivatives(t, 3))
        x = _ideal_state(ref, p, t)
        A = np.empty((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = FD_STEP
            A[:, j] = (_rhs(L, p, x + e, r, th) - _rhs(L, p, x - e, r, th)) / (2 * FD_STEP)
        worst = max(worst, float(np.linalg.eigvals(A).real.max()))
    return worst


def lin_configs() -> list[dict]:
    out = [{"c3": c3, "c4": c4, "nu": 1e4} for c3 in (2.5, 10.0, 30.0, 100.0) for c4 in (3.0, 100.0, 500.0, 1000.0)]
    out += [{"c3": 30.0, "c4": 500.0, "nu": nu} for nu in (1e2, 1e6)]
    return out


def run_lin(cfg: dict) -> dict:
    g = BacksteppingGains(c3=cfg["c3"], c4=cfg["c4"], nu=cfg["nu"])
    return {**cfg, **{f"max_re_{c}_{th:g}": linear_max_real(c, g, th) for c in ("a", "b") for th in LIN_THETA}}


# ---- part 2: simulation ----------------------------------------------------------------------------------------

def sim_configs() -> list[dict]:
    out = []
    for case in ("a", "b"):
        base = {"case": case, "law": "corrected", "dt": 1e-3, "nu": 1e4}
        for c3 in (2.5, 10.0, 30.0, 100.0):
            for c4 in (3.0, 100.0, 500.0, 1000.0):
                out.append({**base, "sweep": "c3_c4", "c3": c3, "c4": c4})
        for nu in (1.0, 1e2, 1e6):
            out.append({**base, "sweep": "nu", "c3": 30.0, "c4": 500.0, "nu": nu})
        out.append({**base, "sweep": "knownB", "law": "knownB", "c3": 30.0, "c4": 500.0})
        # theta-hat(0) = kappa = 102 (Lemma 2's theta) with a 100x faster, 100x more leaky estimate
        out.append({**base, "sweep": "theta_hat0", "c3": 30.0, "c4": 500.0, "theta_hat0": 102.0,
                    "gamma": 0.055, "sigma": 0.04})
        out.append({**base, "sweep": "dt", "c3": 30.0, "c4": 1000.0, "dt": 2e-4})
    return out


def sim_spec(cfg: dict) -> RunSpec:
    """The run of one grid point: the paper case, the printed phi, the paper's gains with the grid's overrides,
    at the grid's dt (the law every step, Python loop)."""
    gain = tuple((k, float(cfg[k])) for k in ("c3", "c4", "nu", "theta_hat0", "gamma", "sigma") if k in cfg)
    return RunSpec.from_options("single_link", controller="backstepping", case=cfg["case"], duration=DURATION,
                                initial="reference", bounds="printed", gain=gain, law=cfg["law"], dt=cfg["dt"],
                                allow_large_dt=True, backend="python")


def run_sim(cfg: dict) -> dict:
    r = build_run(sim_spec(cfg)).simulate()
    met = metrics(r, t_transient=T_TRANSIENT)
    u = np.abs(r["u"])
    return {**cfg, "tracks": not r.diverged, "t_div": float(r.divergence["time"]) if r.diverged else None,
            "max_abs_z1": met["max_abs_error"], "rms_z1": met["rms_error"],
            "peak_u": float(np.max(u)) if u.size else float("nan"),
            "peak_u_after_transient": float(np.max(u[r.time >= T_TRANSIENT])) if not r.diverged else float("nan"),
            "theta_hat_end": float(r["theta_hat"][-1]), "theta_hat_max": float(np.max(r["theta_hat"]))}


def lin_table(rows: list[dict]) -> str:
    cols = [(c, th) for c in ("a", "b") for th in LIN_THETA]
    lines = ["| c3 | c4 | nu | " + " | ".join(f"max Re lambda, case {c}, theta-hat {th:g} [1/s]" for c, th in cols)
             + " |", "|" + "---|" * (3 + len(cols))]
    for r in rows:
        lines.append(f"| {r['c3']:g} | {r['c4']:g} | {r['nu']:g} | "
                     + " | ".join(f"{r[f'max_re_{c}_{th:g}']:.3g}" for c, th in cols) + " |")
    return "\n".join(lines)


def sim_table(rows: list[dict]) -> str:
    lines = ["| sweep | case | law | c3 | c4 | nu | theta-hat(0) | gamma | sigma | dt [s] | tracks | diverges at t [s] "
             "| max abs z1 [5,20] s [rad] | rms z1 [rad] | peak abs u [N m] | peak abs u [5,20] s [N m] "
             "| theta-hat(20 s) |", "|" + "---|" * 17]
    d = BacksteppingGains()
    for r in rows:
        lines.append(
            f"| {r['sweep']} | {r['case']} | {r['law']} | {r['c3']:g} | {r['c4']:g} | {r['nu']:g} | "
            f"{r.get('theta_hat0', d.theta_hat0):g} | {r.get('gamma', d.gamma):g} | {r.get('sigma', d.sigma):g} | "
            f"{r['dt']:g} | {r['tracks']} | {'-' if r['t_div'] is None else format(r['t_div'], '.3f')} | "
            f"{r['max_abs_z1']:.4g} | {r['rms_z1']:.4g} | {r['peak_u']:.3g} | {r['peak_u_after_transient']:.3g} | "
            f"{r['theta_hat_end']:.4g} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/backstepping_gain_search")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", choices=("lin", "sim"), default=None)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {"duration_s": DURATION, "t_transient_s": T_TRANSIENT}
    if a.only and (out / "results.json").exists():  # --only updates its part, keeps the other
        res = {**json.loads((out / "results.json").read_text()), **res}
    with Pool(a.jobs) as pool:
        if a.only in (None, "lin"):
            res["linearisation"] = list(pool.imap(run_lin, lin_configs()))
            (out / "linearisation.md").write_text(lin_table(res["linearisation"]) + "\n")
            print(lin_table(res["linearisation"]), flush=True)
        if a.only in (None, "sim"):
            rows = []
            for row in pool.imap(run_sim, sim_configs()):
                rows.append(row)
                print(sim_table([row]).splitlines()[-1], flush=True)
            res["simulation"] = rows
            (out / "simulation.md").write_text(sim_table(rows) + "\n")
            print(sim_table(rows))
    write_json(out / "results.json", res)


if __name__ == "__main__":
    sys.exit(run_script(main, "backstepping_gain_search"))
