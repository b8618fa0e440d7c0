"""Compute time of one controller step against the number of joints n (run by hand; prints a markdown table).

Per n = 1..7: the DSC law (printed and feedforward_scaled: the same arithmetic plus one product and one sum) and
the backstepping law of Theorem 1 (its pieces from CasADi's automatic differentiation, built at run time for any
n; the sympy code of ``_bs_generated.py`` is the tests' oracle since issue 24, not a back-end), each timed as the
mean wall time of ``compute`` + ``advance`` over REPEATS calls at random states (theta-hat put back after each
call). Bounds: phi's with every term active; the numbers do not depend on them.

Usage: python benchmarks/controller_cost_n.py [--repeats N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fjr_mujoco.bounds import PolynomialBounds, polynomial_bounds
from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.controllers.backstepping import BacksteppingBounds, BacksteppingController
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.controllers.dsc import DSCOptions
from fjr_mujoco.reference import Sinusoid

REPEATS = 2000
N_MAX = 7


def _time(ctl, n: int, ref, repeats: int) -> float:
    rng = np.random.default_rng(0)
    meas = [Measurement(*(0.3 * rng.normal(size=n) for _ in range(4))) for _ in range(16)]
    ctl.reset(0.0, meas[0], ref(0.0))
    th0 = ctl.theta_hat
    t0 = time.perf_counter()
    for k in range(repeats):
        t = 1e-4 * k
        ctl.compute(t, meas[k % 16], ref(t))
        ctl.advance(1e-4)
        ctl.theta_hat = th0  # random states are not a trajectory: keep the estimate where it started
    return (time.perf_counter() - t0) / repeats * 1e6


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=REPEATS)
    a = p.parse_args()
    b = polynomial_bounds(PolynomialBounds(const=0.1, q2=1.0, sin2=0.5, v2=0.2, v4=0.01),
                          PolynomialBounds(const=0.1), PolynomialBounds(v2=1.0))
    print("| n | DSC printed [us/step] | DSC feedforward_scaled [us/step] | backstepping CasADi [us/step] "
          "| CasADi build [s] |")
    print("|---|---|---|---|---|")
    for n in range(1, N_MAX + 1):
        ref = Sinusoid(n, amplitude=0.5, omega=1.0)
        dsc = _time(DSCController(n, b, DSCGains()), n, ref, a.repeats)
        ffs = _time(DSCController(n, b, DSCGains(), DSCOptions(law="feedforward_scaled", link_weight=1e-3)), n, ref,
                    a.repeats)
        t0 = time.perf_counter()
        c = BacksteppingController(n, b, BacksteppingBounds(b2=1.0), reference=ref, backend="casadi")
        build = time.perf_counter() - t0
        cas = _time(c, n, ref, a.repeats)
        print(f"| {n} | {dsc:.0f} | {ffs:.0f} | {cas:.0f} | {build:.3f} |", flush=True)


if __name__ == "__main__":
    main()
