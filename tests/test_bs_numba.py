"""Backstepping for any n in the compiled loop (fjr_mujoco.compiled.laws.backstepping): CasADi's graph written out as
numba code.

The pieces must be CasADi's bit for bit (same IEEE operations in the same order); the compiled loop must reproduce
the Python loop (which evaluates CasADi) on panda_flex (n = 7) with the run builder's default backstepping, within
tests/test_fastpath.py's bounds (the torque through the rotor gain, as tests/test_backstepping_variants.py).
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from _models import IDEAL_DRIVE  # noqa: E402  (claims at the ideal drive: tests/_models.py)

casadi = pytest.importorskip("casadi")

TOL, RTOL = 1e-10, 1e-11  # tests/test_fastpath.py's bounds


def _inputs(n: int, seed: int = 0) -> np.ndarray:
    from fjr_mujoco.controllers import _bs_casadi
    f, _, _ = _bs_casadi.build(n)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=f.nnz_in(0))
    x[8 * n + 1:] = rng.uniform(0.1, 2.0, size=f.nnz_in(0) - 8 * n - 1)  # parameters > 0 (divisions by them)
    return x


def _by_name(layout, y) -> dict:
    out, at = {}, 0
    for name, size in layout:
        out[name] = y[at:at + size]
        at += size
    return out


@pytest.mark.parametrize("n", [4, 7])
def test_pieces_are_casadi_bit_for_bit(n):
    """The compiled pieces are CasADi's function of those pieces exactly, and the Python path's (every output)
    exactly too: a function of fewer outputs keeps the same operations for them."""
    from fjr_mujoco.compiled.laws import backstepping as _bs_numba
    from fjr_mujoco.controllers import _bs_casadi
    f, layout, _ = _bs_casadi.build(n, _bs_numba.PIECES)
    full, full_layout, _ = _bs_casadi.build(n)
    at = sum(size for _, size in layout)
    mod = _bs_numba.module(n, (0, at, at))
    for seed in range(3):
        x = _inputs(n, seed)
        y = np.full(at, np.nan)
        mod.pieces(x, y)
        np.testing.assert_array_equal(y, np.asarray(f(x)).ravel())  # same operations, same order: exact
        every = _by_name(full_layout, np.asarray(full(x)).ravel())
        for name, got in _by_name(layout, y).items():
            np.testing.assert_array_equal(got, every[name], err_msg=name)


def test_a_mutated_instruction_is_caught(tmp_path):
    """The comparison above can fail: the same module text with its first sin turned into a cos differs from
    CasADi. At n = 2: the comparison is the same exact one for every n, and the mutated module is compiled afresh on
    every run (no cache), 2.5 s at n = 2 against 6-10 s at n = 4."""
    from fjr_mujoco.compiled.laws import backstepping as _bs_numba
    from fjr_mujoco.controllers import _bs_casadi
    n = 2
    f, layout, _ = _bs_casadi.build(n, _bs_numba.PIECES)
    at = sum(size for _, size in layout)
    text, _ = _bs_numba.source(n, (0, at, at))
    assert "math.sin(" in text
    path = tmp_path / "fjr_bs_mutated.py"
    path.write_text(text.replace("math.sin(", "math.cos(", 1).replace("cache=True", "cache=False"))
    spec = importlib.util.spec_from_file_location("fjr_bs_mutated", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fjr_bs_mutated"] = mod
    try:
        spec.loader.exec_module(mod)
        x = _inputs(n)
        y = np.zeros(at)
        mod.pieces(x, y)
        assert not np.array_equal(y, np.asarray(f(x)).ravel())
    finally:
        del sys.modules["fjr_bs_mutated"]


# A cold compile of the n = 7 law (34 s of the suite): in the slow step (.ci/run). The default run covers the same
# claim with test_pieces_are_casadi_bit_for_bit[7] (the n = 7 pieces the compiled law evaluates are CasADi's and the
# Python path's bit for bit) and tests/test_fastpath.py::test_backstepping_arms_match_python (the compiled
# backstepping law around those pieces against the Python loop, n = 2 and 3: one generated code for any n).
@pytest.mark.slow
def test_panda_backstepping_compiled_matches_python():
    """n = 7, the run builder's default (feedforward_scaled, tuning.suggest_backstepping at dt = 1e-5 s), 2000
    steps recorded every step: the angles and rates within 1e-10 absolute + 1e-11 relative, theta-hat exactly; the
    torque within 1e-10 x c4 (c4 = 16440 N m s/rad turns last-bit differences of x4* into ~1e-7 N m, measured
    1.8e-7 against 1.6e-6), and the compiled loop is what ran."""
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    runs = {}
    for backend in ("python", "compiled"):
        plan = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model="panda_flex", controller="backstepping",
                                             duration=2000 * 1e-5, backend=backend, record_rate=float("inf")))
        assert plan.dt == 1e-5 and plan.bs_options.x3_law == "feedforward_scaled"
        runs[backend] = build_run(plan).simulate()
    a, b = runs["python"], runs["compiled"]
    assert b.meta["backend"] == "compiled" and not a.diverged and not b.diverged
    c4 = plan.gains.c4
    np.testing.assert_array_equal(a.time, b.time)
    for k in a.signals:
        np.testing.assert_allclose(a[k], b[k], rtol=RTOL, atol=TOL * c4 if k in ("u", "u_applied") else TOL, err_msg=k)
    np.testing.assert_array_equal(a["theta_hat"], b["theta_hat"])
