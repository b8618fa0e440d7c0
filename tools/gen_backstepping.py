"""Generate the backstepping controller's expressions (Theorem 1, corrected, and its x3* variants) with sympy.

Run with a Python that has sympy (a dev tool: ``pip install 'fjr_mujoco[dev]'``; the package never imports it):

    python3 tools/gen_backstepping.py 1 2 3 > fjr_mujoco/controllers/_bs_generated.py

The controller does not use its output: ``fjr_mujoco/controllers/_bs_casadi.py`` builds the same expressions by
automatic differentiation at run time for every n (CasADi, in milliseconds), and the generated module is the tests'
independent oracle for those pieces (n = 1, 2, 3). The symbolic route explodes:
measured (2-core machine shared with other jobs, ``nice``), n = 4 took 577 s wall (97 s CPU) and 66 MB, 708357
raw operations, 3403 after CSE (n = 3: 38 s, 263494 / 2137; before the x3* variants' parameters); n = 5
unfinished after 28 min (stopped); see docs/results/controller_complexity.md.

For n joints it builds, symbolically, z1, z2, omega1, x3* (19, or one of its variants below), its Jacobians,
psi1, psi2 (Lemma 2, eq. 9, constructed explicitly, see docs/theory/derivations.md), Psi2, x4* (26, with the
tuning-function sign as a parameter ``s``: s = +1 corrected, s = -1 printed; and ``ca2``: 1 cancels the known
part A2 of x3*' in x4* instead of dominating it with psi2, a departure from Lemma 2, 0 is Theorem 1),
dx4*/dtheta-hat and the Jacobians of x4* that make up F3. Everything is emitted as plain ``math`` code after
common-subexpression elimination; the operation counts (sympy count_ops of the expression trees before and after
CSE) are emitted too: the "explosion of complexity" measured.

Inputs of the generated function ``bs_n<n>(x1, x2, x3, x4, r0, r1, r2, r3, th, p)``: sequences of length n
(link angle/rate, rotor angle/rate, qd, qd', qd'', qd'''), theta-hat, and the parameter tuple ``params(n)``
p = (c1, c2, c3, delta1, k_omega1, gamma, sigma, nu, s, ca2, a0, aq2, asin2, av2, av4, ff, w_0, ..., w_{n-1}),
where phi0 + phi1 = a0 + aq2 |x1|^2 + asin2 |sin x1|^2 + av2 |x2|^2 + av4 |x2|^4 and the first virtual control is

    x3* = ff x1 - W (c2 + 1/2 + omega1 theta-hat) z2,   W = diag(w_0, ..., w_{n-1}) [s^2]

(ff = 0, W = I: eq. 19 as printed; ``BacksteppingOptions.x3_law``, docs/theory/derivations.md "Theorem 1 variants").
With ff = 1 the bounds' phi0 bounds |C x2 + h|^2 without K x1, so Lemma 2's bound on the unknown
x2' = M^-1 (K (x3 - x1) - C x2 - h - f1) is written with the spring deflection,
|x2'|^2 <= kappa (|x3 - ff x1|^2 + phi0 + phi1), which psi1 (here) and psi3 (in the controller) carry.
"""

from __future__ import annotations

import sys
import time

import sympy as sp

PARAMS = ("c1", "c2", "c3", "delta1", "k_omega1", "gamma", "sigma", "nu", "s", "ca2",
          "a0", "aq2", "asin2", "av2", "av4", "ff")  # then the n link weights w_0 .. w_{n-1}: params(n)
OUTPUTS = ("z1", "z2", "omega1", "x3s", "dx3s_dth", "J3_x1", "J3_x2", "J3_r0", "J3_r1", "A2", "psi1", "psi2",
           "Psi2", "z3", "x4s", "dx4s_dth", "J4_x1", "J4_x2", "J4_x3", "J4_r0", "J4_r1", "J4_r2", "A3", "Phi")


def params(n: int) -> tuple[str, ...]:
    """The generated function's parameter names for n joints: PARAMS, then the link weights w_0 .. w_{n-1}."""
    return PARAMS + tuple(f"w_{i}" for i in range(n))


def build(n: int):
    vec = lambda nm: sp.Matrix(sp.symbols(f"{nm}_0:{n}", real=True))  # noqa: E731
    x1, x2, x3, x4, r0, r1, r2, r3 = (vec(k) for k in ("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3"))
    th = sp.Symbol("th", real=True)
    c1, c2, c3, delta1, kw1, gamma, sigma, nu, s, ca2, a0, aq2, asin2, av2, av4, ff = sp.symbols(PARAMS, real=True)
    W = sp.diag(*sp.symbols(params(n)[len(PARAMS):], real=True))
    sq = lambda v: (v.T * v)[0, 0]  # noqa: E731
    frob2 = lambda J: sum(e**2 for e in J)  # noqa: E731
    z1 = x1 - r0
    z2 = x2 - r1 + (c1 + 1) * z1
    Phi = a0 + aq2 * sq(x1) + asin2 * sum(sp.sin(e) ** 2 for e in x1) + av2 * sq(x2) + av4 * sq(x2) ** 2
    omega1 = Phi / delta1 + kw1
    x3s = ff * x1 - W * ((c2 + sp.Rational(1, 2) + omega1 * th) * z2)   # (19) for ff = 0, W = I; its variants
    J3 = {k: x3s.jacobian(v) for k, v in (("x1", x1), ("x2", x2), ("r0", r0), ("r1", r1))}
    dx3 = x3s.diff(th)
    A2 = J3["x1"] * x2 + J3["r0"] * r1 + J3["r1"] * r2         # known part of F2; F2 = A2 + J3_x2 x2'
    psi1 = frob2(J3["x2"]) * (sq(x3 - ff * x1) + Phi) / (2 * nu)  # |x2'|^2 <= kappa (|x3 - ff x1|^2 + Phi)
    psi2 = sq(A2) / (2 * nu)
    z3 = x3 - x3s
    Psi2 = gamma * omega1 * sq(z2) + gamma * psi1 * sq(z3)
    # (26), corrected: s = +1; ca2 = 1 cancels the known part A2 of x3*' instead of dominating it with psi2
    x4s = -(c3 + 1 + (1 - ca2) * psi2 + psi1 * th) * z3 + s * dx3 * (Psi2 - sigma * th) + ca2 * A2
    J4 = {k: x4s.jacobian(v) for k, v in (("x1", x1), ("x2", x2), ("x3", x3), ("r0", r0), ("r1", r1),
                                          ("r2", r2))}
    dx4 = x4s.diff(th)
    A3 = J4["x1"] * x2 + J4["x3"] * x4 + J4["r0"] * r1 + J4["r1"] * r2 + J4["r2"] * r3  # F3 = A3 + J4_x2 x2'
    out = {"z1": z1, "z2": z2, "omega1": omega1, "x3s": x3s, "dx3s_dth": dx3, "J3_x1": J3["x1"],
           "J3_x2": J3["x2"], "J3_r0": J3["r0"], "J3_r1": J3["r1"], "A2": A2, "psi1": psi1, "psi2": psi2,
           "Psi2": Psi2, "z3": z3, "x4s": x4s, "dx4s_dth": dx4, "J4_x1": J4["x1"], "J4_x2": J4["x2"],
           "J4_x3": J4["x3"], "J4_r0": J4["r0"], "J4_r1": J4["r1"], "J4_r2": J4["r2"], "A3": A3, "Phi": Phi}
    args = (x1, x2, x3, x4, r0, r1, r2, r3, th)
    return args, out


def flat(e):
    return list(e) if isinstance(e, sp.MatrixBase) else [e]


def emit(n: int) -> tuple[str, dict]:
    t0 = time.perf_counter()
    args, out = build(n)
    names, exprs, shapes = [], [], {}
    for k in OUTPUTS:
        e = out[k]
        shapes[k] = tuple(e.shape) if isinstance(e, sp.MatrixBase) else ()
        fl = flat(e)
        exprs.extend(fl)
        names.append((k, len(fl)))
    # op counts of the control-law pieces (the "explosion of complexity")
    ops = {}
    for k in ("x3s", "x4s", "dx4s_dth", "A3", "J4_x2"):
        ops[k] = int(sum(sp.count_ops(e) for e in flat(out[k])))
    ops["all_raw"] = int(sum(sp.count_ops(e) for e in exprs))
    repl, red = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    ops["all_cse"] = int(sum(sp.count_ops(v) for _, v in repl) + sum(sp.count_ops(e) for e in red))
    ops["cse_temporaries"] = len(repl)
    lines = [f"def bs_n{n}(x1, x2, x3, x4, r0, r1, r2, r3, th, p):"]
    lines.append(f"    {', '.join(params(n))}, = p")
    for nm in ("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3"):
        lines.append(f"    {', '.join(f'{nm}_{i}' for i in range(n))}, = {nm}")
    pr = sp.printing.pycode
    for sym, val in repl:
        lines.append(f"    {sym} = {pr(val, fully_qualified_modules=True)}")
    lines.append("    return (")
    lines.extend(f"        {pr(e, fully_qualified_modules=True)}," for e in red)
    lines.append("    )")
    ops["generation_s"] = round(time.perf_counter() - t0, 3)
    return "\n".join(lines) + "\n", {"ops": ops, "layout": names, "shapes": shapes}


def main(ns: list[int]) -> None:
    print('"""GENERATED by tools/gen_backstepping.py with sympy ' + sp.__version__ + """ -- do not edit.

The tests' oracle for the backstepping pieces: sympy's expansion of the same expressions that
fjr_mujoco/controllers/_bs_casadi.py builds by automatic differentiation (the law's one source, for every n), an
independent derivation that tests/test_backstepping_n.py and tests/test_backstepping_variants.py hold CasADi's
pieces to (n = 1, 2, 3). The controller never imports it.\"\"\"""")
    print("# ruff: noqa")
    print("import math\n")
    meta = {}
    for n in ns:
        code, m = emit(n)
        print(code)
        meta[n] = m
        print(f"generated n={n}: {m['ops']}", file=sys.stderr)
    print(f"PARAMS = {PARAMS!r}  # then the n link weights (PARAMS_N)")
    print(f"PARAMS_N = {{{', '.join(f'{n}: {params(n)!r}' for n in ns)}}}")
    print(f"OUTPUTS = {OUTPUTS!r}")
    print(f"META = {meta!r}")
    print(f"FUNCTIONS = {{{', '.join(f'{n}: bs_n{n}' for n in ns)}}}")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1])
