"""What Theorems 1 and 2 guarantee at a run's gains: the ultimate bound on |z1|, its constants, its conditions.

Both proofs end in V' <= -c V + d (Theorem 1, eq. 35, V = V3) or U3' <= -c U3 + d (Theorem 2, eq. 58), so
V(t) <= V(0) e^{-ct} + (d/c)(1 - e^{-ct}) and, since |z1|^2/2 <= V, ultimately

    |z1| <= sqrt(2 d / c)                                        (the ultimate bound reported here)

with, for the weights V = |z1|^2/2 + z2^T K W z2/(2a) + |z3|^2/2 + z4^T B z4/2 + theta-tilde^2/(2 gamma) (+ the
filter errors' |rho1|^2/2 + |rho2|^2/2 in U3; W = I for the unweighted laws, docs/theory/derivations.md):

    Theorem 1:  c = 2 min(c1, a c2/(k2 w_max), c3, c4/b2, sigma/2)
                d = delta1/2 + delta2 sup|qd''|^2/2 + 2 nu + (eps1 + eps2)/2 + sigma theta^2/(2 gamma)
    Theorem 2:  c = 2 min(c1, a c2/(k2 w_max), c3, c4/b2, sigma/2, tau3*, tau4*)
                d = delta1/2 + delta2 sup|qd''|^2/2 + (eps1 + eps2)/2 + (delta3 + delta4)/2 + sigma theta^2/(2 gamma)

(33) as OCR'd sums c_i |z_i|^2 over i = 1..3 and adds + |z4|^2/2; the re-derivation (docs/theory/derivations.md,
fjr_mujoco/theory.py) has -c4 |z4|^2 there, which gives the c4/b2 term above.
a = (k1 w_min)^2/m2 (the largest a for which step (41) -> (42) holds, the "consistent" a), theta the text after
eq. (8) with that a (k2 w_max in place of k2; Theorem 1 takes max(theta, kappa) of Lemma 2's explicit psi's,
fjr_mujoco.controllers.backstepping.BacksteppingBounds.theta). theta is the design's: it is evaluated from the
Assumption 2-3 constants, never fitted from the run. Theorem 2's tau conditions (after eq. 57) need
eta_1 = sup|x3*'| and eta_2 = sup|x4*'| over the proof's compact set; here they are estimated along the run's
record (finite differences of the recorded x3*, x4*), a LOWER estimate of the proof's sup (so the Theorem 2 number
is optimistic, and says so), and delta3, delta4 (the proof's free constants) are chosen on a grid to make the bound
smallest, with tau3*, tau4* the largest the conditions allow.

Because d contains sigma theta^2/(2 gamma) and theta (~1e2 on the paper's link, 1e10+ on the arms) is far above
theta-hat, the bound is usually vacuous: it is reported as ``vacuous`` when it exceeds pi rad (an error bound of more
than half a turn says nothing about tracking). ``conditions`` lists each hypothesis the number rests on, with
whether it holds on this run (True / False / None = not established); ``applies`` is their conjunction. Pure
functions of the plan's gains and constants and of the result; nothing here changes a run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.errors import ConfigError

VACUOUS_RAD = math.pi  # [rad] a bound on |z1| above half a turn says nothing about tracking
_DELTA_GRID = np.logspace(-6, 14, 81)  # the proof's free delta3, delta4 (any positive value is allowed)


@dataclass(frozen=True)
class Condition:
    name: str
    holds: bool | None  # None: not established (the number is reported, the theorem does not cover it)
    detail: str


@dataclass(frozen=True)
class Constants:
    """Assumption 2-3 constants the bound needs (unknown to the controller): m1 <= lambda(M) <= m2,
    k1 <= lambda(K) <= k2, lambda(B) <= b2, theta0..theta2 of Assumption 3 (phi0 + phi1 enter as a sum)."""

    m1: float
    m2: float
    k1: float
    k2: float
    b2: float
    theta0: float
    theta1: float
    theta2: float
    source: str

    def theta(self, a: float, w_max: float, *, lemma2: bool) -> float:
        """theta after eq. (8) at weight a, with k2 w_max for k2 (the weighted laws); lemma2: max with kappa."""
        m1, k2 = self.m1, self.k2 * w_max
        th = k2**2 / (a**2 * m1**2) * max(self.theta0, self.theta1, m1**2, k2**2, a**2 * m1**2, a * m1**2 / k2,
                                          self.theta2 * a**2 * m1**2 / k2**2)
        if lemma2:  # Lemma 2: |x2'|^2 <= kappa (...), kappa = 3 max(k2^2, theta0, theta1)/m1^2 (physical k2)
            th = max(th, 3 * max(self.k2**2, self.theta0, self.theta1) / self.m1**2)
        return th


@dataclass(frozen=True)
class UltimateBound:
    """The theorem's numbers at one run's gains (see the module docstring). bound_z1 = sqrt(2 d / c) [rad]."""

    theorem: str
    c: float  # [1/s]
    c_set_by: str  # the term of the min that sets c
    d: float
    d_adaptation: float  # sigma theta^2 / (2 gamma), the part of d that the unknown theta brings
    theta: float
    a: float
    bound_z1: float  # [rad]
    conditions: tuple[Condition, ...]
    free: dict  # the proof's free constants chosen here (delta3, delta4, tau3*, tau4*, eta1, eta2) or {}

    @property
    def applies(self) -> bool:
        return all(c.holds is True for c in self.conditions)

    @property
    def vacuous(self) -> bool:
        return not self.bound_z1 <= VACUOUS_RAD

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("theorem", "c", "c_set_by", "d", "d_adaptation", "theta", "a",
                                              "bound_z1")}
        out.update(vacuous=self.vacuous, vacuous_above_rad=VACUOUS_RAD, applies=self.applies,
                   conditions=[asdict(c) for c in self.conditions], free_constants=dict(self.free))
        return out


def _weights(options, n: int) -> tuple[float, float]:
    w = options.weights(n) if options is not None else np.ones(n)
    return float(np.min(w)), float(np.max(w))


def _c_terms(g, k: Constants, a: float, w_max: float) -> dict[str, float]:
    return {"c1": g.c1, "a c2/(k2 w_max)": a * g.c2 / (k.k2 * w_max), "c3": g.c3, "c4/b2": g.c4 / k.b2,
            "sigma/2": g.sigma / 2}


def backstepping_bound(gains, constants: Constants, sup_ddqd: float, *, n: int = 1, options=None,
                       conditions: tuple[Condition, ...] = ()) -> UltimateBound:
    """Theorem 1 (eq. 35) at BacksteppingGains ``gains``; ``options`` (BacksteppingOptions) gives the weight W."""
    w_min, w_max = _weights(options, n)
    k = constants
    a = (k.k1 * w_min) ** 2 / k.m2
    theta = k.theta(a, w_max, lemma2=True)
    terms = _c_terms(gains, k, a, w_max)
    which = min(terms, key=terms.get)
    c = 2 * terms[which]
    g = gains
    d_ad = g.sigma * theta**2 / (2 * g.gamma)
    d = g.delta1 / 2 + g.delta2 * sup_ddqd**2 / 2 + 2 * g.nu + (g.eps1 + g.eps2) / 2 + d_ad
    return UltimateBound("Theorem 1 (eq. 35)", c, which, d, d_ad, theta, a, math.sqrt(2 * d / c), conditions, {})


def dsc_bound(gains, constants: Constants, sup_ddqd: float, eta1: float, eta2: float, *, n: int = 1,
              options=None, conditions: tuple[Condition, ...] = ()) -> UltimateBound:
    """Theorem 2 (eq. 58) at DSCGains ``gains`` with eta_1, eta_2 (sup |x3*'|, sup |x4*'| [rad/s^2, rad/s^3]);
    delta3, delta4 minimise the bound on a grid, tau3*, tau4* are the largest the tau conditions allow. When no
    delta makes both conditions hold (1/tau3 <= 1/2 or 1/tau4 <= 1 + eps3 b2^2/4) the bound is inf and a
    condition says why."""
    g, k = gains, constants
    w_min, w_max = _weights(options, n)
    a = (k.k1 * w_min) ** 2 / k.m2
    theta = k.theta(a, w_max, lemma2=False)
    terms = _c_terms(g, k, a, w_max)
    d_ad = g.sigma * theta**2 / (2 * g.gamma)
    d_base = g.delta1 / 2 + g.delta2 * sup_ddqd**2 / 2 + (g.eps1 + g.eps2) / 2 + d_ad
    room3, room4 = 1 / g.tau3 - 0.5, 1 / g.tau4 - 1 - g.eps3 * k.b2**2 / 4
    d3 = _DELTA_GRID[:, None]
    d4 = _DELTA_GRID[None, :]
    t3 = room3 - eta1**2 / (2 * d3)  # tau3*, tau4*: the largest the conditions after (57) allow
    t4 = room4 - eta2**2 / (2 * d4)
    c_grid = 2 * np.minimum(min(terms.values()), np.minimum(t3, t4))
    d_grid = d_base + (d3 + d4) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        b_grid = np.where(c_grid > 0, np.sqrt(2 * d_grid / c_grid), np.inf)
    i, j = np.unravel_index(int(np.argmin(b_grid)), b_grid.shape)
    ok = bool(np.isfinite(b_grid[i, j]))
    tau_cond = Condition("tau conditions after (57)", ok,
                         f"1/tau3 = {1 / g.tau3:.4g} >= tau3* + 1/2 + eta1^2/(2 delta3), 1/tau4 = {1 / g.tau4:.4g} >= "
                         f"tau4* + 1 + eps3 b2^2/4 + eta2^2/(2 delta4) with eta1 = {eta1:.4g}, eta2 = {eta2:.4g}"
                         + ("" if ok else ": no positive tau3*, tau4* exist at any delta3, delta4"))
    free = {"eta1": float(eta1), "eta2": float(eta2)}
    if not ok:  # no admissible constants: no bound (c and d are not defined)
        return UltimateBound("Theorem 2 (eq. 58)", float("nan"), "tau conditions", float("nan"), d_ad, theta, a,
                             float("inf"), (*conditions, tau_cond), free)
    free.update(delta3=float(_DELTA_GRID[i]), delta4=float(_DELTA_GRID[j]), tau3_star=float(t3[i, 0]),
                tau4_star=float(t4[0, j]))
    terms.update({"tau3*": float(t3[i, 0]), "tau4*": float(t4[0, j])})
    which = min(terms, key=terms.get)
    c = 2 * terms[which]
    d = float(d_grid[i, j])
    bound = float(b_grid[i, j])
    return UltimateBound("Theorem 2 (eq. 58)", c, which, d, d_ad, theta, a, bound, (*conditions, tau_cond), free)


def lyapunov_value(ub: UltimateBound, result, K, B, gamma: float) -> np.ndarray:
    """V3 (Theorem 1) or U3 (Theorem 2, when the record has rho1, rho2) at every record row of ``result`` (N,),
    with the plant's true stiffness K and rotor inertia B ((n,) diagonals), the bound's a and theta, the law's
    gamma; the z2 term is z2^T K z2/(2a) (the unweighted laws: W = I)."""
    def rows(name):
        return np.atleast_2d(np.asarray(result[name], float).T).T
    K, B = np.atleast_1d(np.asarray(K, float)), np.atleast_1d(np.asarray(B, float))
    z1, z2, z3, z4 = (rows(f"z{i}") for i in (1, 2, 3, 4))
    v = np.sum(z1**2 / 2 + K * z2**2 / (2 * ub.a) + z3**2 / 2 + B * z4**2 / 2, axis=1)
    if "rho1" in result.signals:
        v += np.sum(rows("rho1") ** 2 + rows("rho2") ** 2, axis=1) / 2
    return v + (np.asarray(result["theta_hat"], float) - ub.theta) ** 2 / (2 * gamma)


def lyapunov_envelope(ub: UltimateBound, t: np.ndarray, v0: float) -> np.ndarray:
    """V(0) e^{-ct} + (d/c)(1 - e^{-ct}): the bound (35)/(58) integrated from V(0) = v0, at times t [s]."""
    e = np.exp(-ub.c * np.asarray(t, float))
    return v0 * e + ub.d / ub.c * (1 - e)


# ---- from a run ---------------------------------------------------------------------------------------------------

def _design(plan):
    """The bound design behind the plan's bounds: the rule's (the feed-forward laws refit phi0) or the plan's."""
    return getattr(plan.suggestion, "design", None) or plan.design


def constants_of(plan) -> Constants | None:
    """The Assumption 2-3 constants behind ``plan``'s bounds: the bound design (the feed-forward laws' refit one
    when the rule made it), or the paper case's; None when the bounds have no stated constants."""
    design = _design(plan)
    if design is not None:
        return Constants(design.m1, design.m2, design.k1, design.k2, design.b2, design.theta0, design.theta1,
                         design.theta2, design.source)
    if plan.spec.case is not None:
        from fjr_mujoco.controllers.backstepping import paper_case_constants
        k = paper_case_constants(plan.spec.case)
        return Constants(k.m1, k.m2, k.k1, k.k2, k.b2, k.theta0, k.theta1, k.theta2,
                         f"the paper's case {plan.spec.case} (controllers.backstepping.paper_case_constants)")
    return None


def _sup_rate(result, name: str) -> float:
    x = np.atleast_2d(np.asarray(result[name], float).T).T
    t = np.asarray(result.time, float)
    if len(t) < 2:
        return float("nan")
    dx = np.diff(x, axis=0) / np.diff(t)[:, None]
    return float(np.max(np.sqrt(np.sum(dx**2, axis=1))))  # |x'| as the proof's rho^T eta <= |rho| |eta| reads it


def _box_condition(plan, result) -> Condition:
    design = _design(plan)
    if design is None:
        return Condition("Assumption 3 on the states visited", True,
                         "the paper's phi_i bound the single link's f_i everywhere (global)")
    b = design.box
    q1, dq1, dq2 = (np.atleast_2d(np.asarray(result[s], float).T).T for s in ("q1", "dq1", "dq2"))
    inside = (np.all(q1 >= np.asarray(b.q_lo)) and np.all(q1 <= np.asarray(b.q_hi))
              and np.all(np.abs(dq1) <= np.asarray(b.v_max)) and np.all(np.abs(dq2) <= np.asarray(b.rotor_v_max)))
    return Condition("Assumption 3 on the states visited", bool(inside),
                     "the bounds were designed on the box q in [" + f"{min(b.q_lo):.3g}, {max(b.q_hi):.3g}] rad, "
                     f"|q1'| <= {max(b.v_max):g}, |q2'| <= {max(b.rotor_v_max):g} rad/s; the recorded states "
                     + ("stay inside it" if inside else "leave it (phi_i are not established there)"))


def _law_conditions(plan) -> list[Condition]:
    out = []
    s = plan.spec
    if s.controller == "backstepping":
        law = s.backstepping.law
        proved = "the re-derived Theorem 1 (docs/theory/derivations.md)"
        out.append(Condition("the law the proof is for", law == "corrected",
                             f"law '{law}': " + (proved if law == "corrected" else "not the law the proof covers")))
        opts = plan.bs_options
        if opts is not None and opts.cancel_a2:
            out.append(Condition("psi2 domination", None, "cancel_a2: A2 cancelled instead of dominated (not proved)"))
    else:
        opts = plan.dsc_options
        law = opts.law if opts is not None else "printed"
        out.append(Condition("the law the proof is for", True,
                             "the printed eq. (54)" if law == "printed" else
                             f"variant '{law}': the proof's steps with a = (k1 w_min)^2/m2 (derivations.md)"))
        if opts is not None and opts.x4bar_feedforward is not None:
            out.append(Condition("x4bar' term", None, "x4bar_feedforward: a reading of (50)/(54), not proved"))
        if opts is not None and opts.adapts_bias:
            out.append(Condition("deflection estimate b-hat", None,
                                 "bias_gain: (55)-(58) hold with theta0 enlarged by b_max's term, not computed "
                                 "here; the theta below is the design's"))
        if opts is not None and opts.spring_feedforward is not None:
            out.append(Condition("spring feed-forward", True, "theta's K part shrinks; the design's theta is kept "
                                 "(conservative)"))
        if opts is not None and opts.gravity_feedforward:
            out.append(Condition("gravity feed-forward", True, "phi0 not refit (conservative)"))
    tb = opts.theta_bounds if opts is not None else None
    if tb is not None:
        out.append(Condition("no theta-hat projection", False,
                             f"theta-hat projected onto [{tb[0]:g}, {tb[1]:g}]: (55)-(58) are not proved with it"))
    return out


def run_bound(plan, result) -> dict:
    """The applicable theorem's bound for a run of ``plan`` (a dict for metrics.json), or a dict saying why none
    applies (a baseline, bounds with no stated constants, a run with no record)."""
    name = plan.spec.controller
    family = {"backstepping": "backstepping", "dsc": "dsc"}.get(name)
    if name == "dsc_nonadaptive":
        return {"theorem": None, "why": "theta-hat is frozen: Theorem 2's proof rests on the adaptation law (its "
                "theta-tilde step), so no theorem covers this ablation"}
    if family is None:
        return {"theorem": None, "why": f"controller '{name}' is not one of the paper's laws"}
    k = constants_of(plan)
    if k is None:
        return {"theorem": None, "why": "the bounds have no stated Assumption 2-3 constants (the paper's phi "
                "without a paper case): theta cannot be evaluated"}
    if result.time.size < 2:
        return {"theorem": None, "why": "the run recorded fewer than two samples"}
    sup_ddqd = float(np.max(np.sqrt(np.sum(np.atleast_2d(np.asarray(result["ddqd"], float).T).T ** 2, axis=1))))
    conds = _law_conditions(plan)
    conds.append(_box_condition(plan, result))
    sat = result.meta.get("saturated_periods_any")
    conds.append(Condition("applied torque = commanded torque", None if sat is None else sat == 0,
                           "no control period reached the rating" if sat == 0 else
                           (f"{sat} control period(s) saturated" if sat is not None else "not recorded")))
    conds.append(Condition("divergence", not result.diverged, "the run ended" if not result.diverged
                           else "the run diverged"))
    conds.append(Condition("continuous-time loop", None,
                           f"the theorems are for the continuous-time law; this run holds u over "
                           f"{plan.control_period:g} s and integrates the plant at {plan.dt:g} s"))
    try:
        if family == "backstepping":
            ub = backstepping_bound(plan.gains, k, sup_ddqd, n=plan.robot.n, options=plan.bs_options,
                                    conditions=tuple(conds))
        else:
            ub = dsc_bound(plan.gains, k, sup_ddqd, _sup_rate(result, "x3_star"), _sup_rate(result, "x4_star"),
                           n=plan.robot.n, options=plan.dsc_options,
                           conditions=(*conds, Condition("eta estimated along the run", None,
                                                         "sup |x3*'|, |x4*'| over the record, a lower estimate of "
                                                         "the proof's sup over its compact set: optimistic")))
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"theorem bound: the result lacks a signal it needs ({exc})") from exc
    out = ub.as_dict()
    out["constants"] = asdict(k)
    out["sup_ddqd"] = sup_ddqd
    return out


def summary(bound: dict) -> str:
    """One line for reports from :func:`run_bound`'s dict."""
    if bound.get("theorem") is None:
        return f"no theorem bound: {bound['why']}"
    b = bound["bound_z1"]
    unmet = [c["name"] for c in bound["conditions"] if c["holds"] is False]
    open_ = [c["name"] for c in bound["conditions"] if c["holds"] is None]
    verdict = "vacuous: above pi" if bound["vacuous"] else "not vacuous"
    if not math.isfinite(b):  # no admissible constants (Theorem 2's tau conditions): no number to state
        head = f"{bound['theorem']} at these gains: no bound (no tau3*, tau4* > 0 satisfy the tau conditions)"
    else:
        head = (f"{bound['theorem']} at these gains: ultimately |z1| <= {b:.3g} rad ({verdict}; c = {bound['c']:.3g} "
                f"1/s set by {bound['c_set_by']}, sigma theta^2/(2 gamma) = {bound['d_adaptation']:.3g} of d = "
                f"{bound['d']:.3g})")
    return (head + "; conditions " + ("all hold" if not unmet and not open_ else
                                                 "; ".join(filter(None, [
                                                     f"not met: {', '.join(unmet)}" if unmet else "",
                                                     f"not established: {', '.join(open_)}" if open_ else ""]))))
