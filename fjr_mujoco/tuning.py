"""Gains for the DSC law of Theorem 2 scaled to a model.

:func:`suggest_gains`: the printed law, gains from the model (below); it dictates the time step.
:func:`suggest` / :func:`suggest_law`: the printed law and its variants (``DSCOptions.law``, docs/theory/derivations.md,
"Theorem 2 variants"), gains from the time step (or link bandwidth) the user can afford, with the predicted static
error; :func:`feedforward_design` and :func:`link_modes` supply what the feed-forward and per-joint scaled laws
need.

Why the printed gains diverge on the multi-link models (measured): not because x3* =
-(c2 + 1/2 + omega1 theta-hat) z2 lacks a feed-forward (that costs a static error, see "Cost of the rule"
below and :func:`suggest`'s feed-forward laws), but because the rotor stage (tau3, tau4, c4) is far slower than
the link loop it serves. Linearised about a rest state, with G1 = c2 + 1/2 + omega1 theta-hat [s], the
link-side loop M q1'' = -K q1 + K q2, q2 ~ -G1 z2 has its fast poles at -G1 lambda_i(M^-1 K) [rad/s]. The rotor
stage tracks x3* through the filter tau4 and the rotor velocity loop of bandwidth k_u / b
(k_u = 1/2 + 1/(eps3 tau4^2) + c4). The paper's case a has K/I = 5 1/s^2, so G1 K/I ~ 35 rad/s against
1/tau4 = 33 rad/s and k_u / J = 134 rad/s; two_link_planar has lambda(M^-1 K) up to 1509 1/s^2 at q = 0
(2263 with the design margin), three_link 1.1e5, panda_flex 2.9e6 (whole box): with the printed gains the link
loop crosses over at ~9e5 rad/s (two-link), ~1.2e8 (three-link), ~1.3e10 (Panda), far above the rotor stage,
and the linearised loop is unstable in continuous time (an estimate; whether a smaller time step helps is a
measurement per model and start, e.g. the single link from rest below about 2e-6 s,
out/single_link_paper/report.md). Adding the feed-forward alone does not cure this; giving the rotor stage the
bandwidth does (the rule below, and :func:`suggest`).

The rule (every number below is a gain of Theorem 2, which holds for any positive values; the law is unchanged):
  1. link stage: c2 = ``c2`` (default 0.5, the printed 3 adds 2.5 s to G1); keep c1, c3, c4, sigma, gamma, eps1
     printed; theta_hat0 = ``theta_hat0`` (default 0.01) and delta1
     such that phi0 + phi1 contributes at most ``phi_share`` (default 1) times the constant part of omega1 on
     the design box; G1_max = c2 + 1/2 + omega1_max ``theta_growth`` theta_hat0 (default theta_growth = 2: room
     for theta-hat to double, see "theta-hat drift" below).
  2. w_c = G1_max w_s2 with w_s2 = ``design.spring_mode_sq`` = max over the design box of lambda_max(M(q)^-1 K)
     (times the margin factor (1 + margin)/(1 - margin)): the fast closed-loop link poles are exactly
     -G1 lambda_i(M^-1 K) when x3* = -G1 z2 is applied through the spring; k2/m1 (used before) is only an upper
     bound and pairs the stiffest spring with the lightest inertia eigenvalue even when they belong to different
     joints or configurations. tau4 = 1 / (``kappa`` w_c), tau3 = tau4 (the paper has tau3 < tau4).
  3. eps3 such that the slowest rotor velocity loop k_u / b2 = ``lam`` / tau4; eps2 such that omega2 theta_hat0 <= k_u
     with |q2'| on the design box.
  4. time step: dt <= ``dt_ratio`` min(b1 / k_u, tau3), dt_ratio = 0.5 (was 0.2). Measured on three_link
     (workspace box, below): the run is stable at dt = 1.0e-5 s and diverges at 1.2e-5 s, i.e. at
     k_u dt / J_min = 2.0 (J_min = 0.02 kg m^2, k_u = 3362), the explicit velocity-loop limit; 0.5 b1 / k_u keeps
     k_u dt / J_min <= 0.4, 5x below it. A step longer than tau3 amplifies x3bar' = -rho1/tau3 (measured,
     tau3 = dt/4 diverges on two_link_planar within 2 ms).

Design box (``design_bounds(..., q_range=(lo, hi))``): the rule's numbers come from the box, so a box restricted
to the workspace the reference visits gives a far less extreme w_c. three_link, n_samples = 1000:
  whole box [-pi, pi]^3: m1 = 3.4e-3 kg m^2 (base yaw with the arm pointing up, lambda_min M = 4.2e-3),
      k2/m1 = 1.07e5 = spring_mode_sq (the yaw mode 300 N m/rad on 4.2e-3 kg m^2 is the fastest), dt_max = 3.4e-7 s;
  workspace box [-1, 1]^3 (sinusoid amplitude 0.5 rad): lambda_max(M^-1 K) = 1.46e4 1/s^2 (elbow mode at q = 0),
      spring_mode_sq = 2.2e4 vs k2/m1 = 4.1e4; w_c = 5.3e4 rad/s, tau3 = tau4 = 1.26e-5 s, k_u = 4758,
      dt_max = 1.68e-6 s. Measured (Sinusoid A = 0.5 rad, omega = 1 rad/s, phases k pi/4, initial "consistent",
      2 s at 1.68e-6 s, ~2 min wall): no divergence, max|z1| per joint over [1, 2] s = 0.099, 0.095, 0.079 rad,
      theta-hat 0.010 -> 0.015; the same run at dt = 8e-6 s agrees to 1e-3 rad.
  two_link_planar (whole box): spring_mode_sq = k2/m1 = 2263 (unchanged), dt_max = 4.1e-5 s (was 2.3e-5 s).
  two_link_paper (whole box; the paper's link and drive twice): w_c = 45.8 rad/s (printed gains: 1246 rad/s),
      tau3 = tau4 = 14.6 ms, dt_max = 4.85e-3 s, so the model's 1 ms step is kept; 20 s runs take ~1 s.
  panda_flex: whole box spring_mode_sq = 2.75e6 (k2/m1 = 1.06e7), dt_max = 1.08e-8 s; box home +- 0.5 rad:
      2.2e6, dt_max = 1.4e-8 s (the wrist, 6100 N m/rad on ~4e-3 kg m^2). Measured (experiments/panda_flex.py,
      0.1 s = 9.3e6 steps, ~8 min wall per run): bounded, max|z1| over [0.05, 0.1] s = 0.40 rad (sinusoid about
      'home'; joint6, the law's static error) and 0.35 rad (point-to-point); |u| bursts to 4.3e6 N m within
      the first ~10 us (x3* moves with theta-hat' from the first step and the 1/tau3 ~ 1e7 1/s stage turns that
      into a rotor-velocity demand), then <= 28 N m; theta-hat 0.010 -> 0.0128 in 0.1 s.

Theta-hat drift: Lambda = gamma (omega1 |z2|^2 + omega2 |z4|^2) stays positive under the law's steady error and
sigma = 4e-4 1/s is tiny, so theta-hat grows for as long as the run lasts, raising G1 and w_c. The report gives
``theta_hat_linear_stable_max``, the largest theta-hat for which the linearised loop below is still stable
(0.031 with the defaults; a conservative number: it pairs the stiffest mode with the box's worst inertia).
Measured (experiments/theta_drift.py, Sinusoid A = 0.5 rad, omega = 1 rad/s, initial "consistent"):
  two_link_planar, dt = 4.06e-5 s: theta-hat 0.010 -> 0.035 at 20 s -> 0.050 at 40 s -> 0.076 at 100 s; the
      growing G1 lowers the error (max|z1| 0.054 rad over [90, 100] s) until the loop diverges at t = 102.9 s
      with theta-hat = 0.077, 2.5 times the linearised limit (|u| runaway, then theta-hat escapes). With
      DSCOptions(theta_bounds=(theta_hat0 / 10, theta_hat_linear_stable_max)) (a departure from the printed
      law) it stays bounded for 150 s, max|z1| per second <= 0.087 rad after 20 s.
  three_link (workspace box), dt = 1.68e-6 s: theta-hat 0.010 -> 0.026 at 9 s, bounded over the 10 s run
      (333 s wall), max|z1| over the last second 0.082 rad.
Peak torque: the reference starts with q_d' != 0 while the "consistent" state is at rest, so in the first ~0.1 ms
the fast rotor stage demands a large torque (three_link: |u| up to 2.1e3 N m for about 0.1 ms, then < 10 N m).
Cost of the rule: x3* has no feed-forward, so the quasi-static link error is about |K q1 + h| / (K G1 (c1 + 1)),
some 20 % of a 0.5 rad reference with G1 ~ 1.7 s; a smaller error needs a larger G1, hence a larger w_c and a
proportionally smaller time step, or a larger c1, which this rule leaves at the printed 1.5. :func:`suggest`
starts from the affordable step instead and sets c1 from the slowest link pole; its feed-forward laws remove
K q1 from the error and its scaled laws remove the floor G1 > c2 + 1/2 s (docs/theory/derivations.md, "Theorem 2
variants").
The linearised single-joint loop with K = k2, I = k2 / w_s2, J = b1 and b2, B = 0 is checked (eigenvalues) and
reported.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from fjr_mujoco.controllers.dsc import DSCGains, DSCOptions
from fjr_mujoco.design import BoundDesign, _phi_values
from fjr_mujoco.errors import GainError


@dataclass(frozen=True)
class GainSuggestion:
    rule_reads = ("m1, m2, k1, k2, b1, b2 and max lambda(M(q)^-1 K) of the bound design (its box)"
                  )  # what suggest_gains reads of the model
    gains: DSCGains
    dt_max: float
    report: dict

    @property
    def theta_projection(self) -> tuple[float, float]:
        """(lo, hi) for DSCOptions(theta_bounds=...): theta_hat0 / 10 up to ``theta_hat_linear_stable_max``, the
        range in which the rule's linearised loop is stable (a departure from the printed adaptation law)."""
        return 0.1 * self.gains.theta_hat0, self.report["theta_hat_linear_stable_max"]

    def summary(self) -> str:
        r = self.report
        return (f"gains suggested for the model (fjr_mujoco.tuning rule): w_c = G1 max lambda(M^-1 K) = "
                f"{r['w_c']:.4g} rad/s "
                f"(printed gains: {r['w_c_printed']:.4g} rad/s vs 1/tau4 = {1 / DSCGains().tau4:.3g}), "
                f"c2 = {self.gains.c2:g}, theta_hat0 = {self.gains.theta_hat0:g}, delta1 = {self.gains.delta1:.4g}, "
                f"tau3 = {self.gains.tau3:.3g} s, tau4 = {self.gains.tau4:.3g} s, eps2 = {self.gains.eps2:.4g}, "
                f"eps3 = {self.gains.eps3:.4g}, k_u = {r['k_u']:.4g} N m s/rad; needs dt <= {self.dt_max:.3g} s; "
                f"linearised loop max Re(eig) = {r['linear_max_real']:.3g} 1/s")


def _k_omega1(g: DSCGains) -> float:
    return 1.0 / (2 * g.delta2) + g.c1 + (g.c1 + 1) ** 4 / 2 + 2


def _box_max(design: BoundDesign, which: str, n_samples: int = 2000) -> float:
    rng = np.random.default_rng(0)
    rotor = which == "phi2"
    q, v = design.box.sample(n_samples, rng, rotor=rotor)
    val = _phi_values(getattr(design, which), q, v)
    if which == "phi0":
        val = val + _phi_values(design.phi1, q, v)
    return float(np.max(val))


def linear_loop(I: float, K: float, J: float, B: float, g: DSCGains, G1: float, G4: float) -> np.ndarray:
    """Eigenvalues of the linearised single-joint closed loop (state q1, q1', q2, q2', x3bar, x4bar)."""
    a1, kp3 = g.c1 + 1, 1.5 + g.c3
    e = np.eye(6)
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = 1.0
    A[1] = K / I * (e[2] - e[0])
    x3s = -G1 * (a1 * e[0] + e[1])
    A[4] = (x3s - e[4]) / g.tau3
    x4s = -kp3 * (e[2] - e[4]) + A[4]
    A[5] = (x4s - e[5]) / g.tau4
    A[3] = (-G4 * (e[3] - e[5]) - B * e[3] - K * (e[2] - e[0])) / J
    return np.linalg.eigvals(A)


def suggest_gains(design: BoundDesign, *, theta_hat0: float = 0.01, c2: float = 0.5, phi_share: float = 1.0,
                  kappa: float = 1.5, lam: float = 1.0, dt_ratio: float = 0.5,
                  theta_growth: float = 2.0, base: DSCGains | None = None) -> GainSuggestion:
    """DSC gains scaled to the model described by ``design`` (see the module docstring for the rule)."""
    g0 = replace(base if base is not None else DSCGains(), c2=c2)
    phi_max = _box_max(design, "phi0")
    kom = _k_omega1(g0)
    delta1 = phi_max / (phi_share * kom) if phi_max > 0 else g0.delta1
    omega1_max = kom * (1 + phi_share) if phi_max > 0 else kom
    G1 = g0.c2 + 0.5 + omega1_max * theta_growth * theta_hat0
    w_s2 = design.spring_mode_sq if np.isfinite(design.spring_mode_sq) else design.k2 / design.m1
    w_c = G1 * w_s2
    G1_printed = g0.c2 + 0.5 + (phi_max / g0.delta1 + kom) * g0.theta_hat0
    tau4 = 1.0 / (kappa * w_c)
    tau3 = tau4
    k_u = lam * design.b2 / tau4
    eps3 = 1.0 / (max(k_u - 0.5 - g0.c4, 1e-12) * tau4**2)
    phi2_max = _box_max(design, "phi2")
    eps2 = max(g0.eps2, phi2_max * theta_hat0 / (2 * k_u))
    g = replace(g0, theta_hat0=theta_hat0, delta1=delta1, tau3=tau3, tau4=tau4, eps2=eps2, eps3=eps3)
    ev = np.concatenate([linear_loop(design.k2 / w_s2, design.k2, b, 0.0, g, G1, k_u)
                         for b in (design.b1, design.b2)])
    dt_max = dt_ratio * min(design.b1 / k_u, tau3)

    def lin_max(th):
        G = g0.c2 + 0.5 + omega1_max * th
        return max(float(np.max(linear_loop(design.k2 / w_s2, design.k2, b, 0.0, g, G, k_u).real))
                   for b in (design.b1, design.b2))

    lo, hi = theta_hat0, theta_hat0
    while lin_max(hi) < 0 and hi < 1e3 * theta_hat0:
        lo, hi = hi, 2 * hi
    for _ in range(40):  # bisection: largest theta-hat with a stable linearised loop
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lin_max(mid) < 0 else (lo, mid)
    report = {"rule": "fjr_mujoco.tuning.suggest_gains", "theta_hat0": theta_hat0, "c2": c2, "phi_share": phi_share,
              "kappa": kappa, "lam": lam, "dt_ratio": dt_ratio,
              "theta_growth": theta_growth, "theta_hat_linear_stable_max": lo, "phi0_phi1_box_max": phi_max,
              "phi2_box_max": phi2_max, "G1_max": G1, "w_s2": w_s2, "w_c": w_c,
              "w_s2_bound": design.k2 / design.m1, "G1_printed": G1_printed, "w_c_printed": G1_printed * w_s2,
              "k_u": k_u,
              "linear_max_real": float(np.max(ev.real)), "dt_max": dt_max, "gains": asdict(g)}
    return GainSuggestion(g, dt_max, report)


# ---- the paper's law family on stiff arms: feed-forward and scaled variants (docs/theory/derivations.md) -------------
def feedforward_design(robot, design: BoundDesign) -> BoundDesign:
    """``design`` with phi0, theta0 refitted for the feed-forward laws: |C q1' + h|^2 <= theta0 phi0 on the same box.

    With x3* = x1 - ..., the spring term K x1 of Assumption 3's (4) is cancelled by the law (docs/theory/derivations.md,
    "feedforward"), so phi0 bounds only C q1' + h. Same samples, seed, LP fit and margin as
    :func:`fjr_mujoco.design.design_bounds`; the paper's theta is recomputed from the new theta0. The fit is kept on
    disk as the bound design is (:func:`fjr_mujoco.memo.memo`).
    """
    from fjr_mujoco.design import paper_theta
    from fjr_mujoco.memo import memo, robot_ident

    st, box = design.settings, design.box
    ident = {"robot": robot_ident(robot), "box": [list(box.q_lo), list(box.q_hi), list(box.v_max),
                                                  list(box.rotor_v_max)], "settings": st}
    t0, p0 = memo("feedforward_phi0", ident, lambda: _feedforward_phi0(robot, design))
    th0 = (1.0 + st["margin"]) * t0
    d = design
    _, theta = paper_theta(d.m1, d.m2, d.k1, d.k2, th0, d.theta1, d.theta2)
    _, theta_c = paper_theta(d.m1, d.m2, d.k1, d.k2, th0, d.theta1, d.theta2, a=d.k1**2 / d.m2)
    return replace(design, phi0=p0, theta0=th0, theta=theta, theta_consistent=theta_c,
                   source=f"{design.source} (phi0 without K q1: feed-forward laws)")


@dataclass(frozen=True)
class LinkModes:
    """The weighted link loop's spring modes on the design box: eigenvalues of W M(q)^-1 K over the box samples.

    weight: (n,) diagonal W [s^2]; lam_min, lam_max: min and max eigenvalue over the samples, lam_max with the
    design margin (1 + margin)/(1 - margin) as ``spring_mode_sq`` has, lam_min with its inverse [dimensionless].
    """

    weight: tuple[float, ...]
    lam_min: float
    lam_max: float


def link_modes(robot, design: BoundDesign, *, diagonal: bool = True) -> LinkModes:
    """Per-joint link weight W and the range of lambda(W M^-1 K) on ``design``'s box (same samples and seed).

    diagonal=True: W_i = 1 / max_s (M(q_s)^-1)_ii K_i (Jacobi scaling: unit-or-less diagonal of W M^-1 K), then
    W is divided by the margined max eigenvalue so that lam_max = 1: the fastest link pole is G1 [rad/s] and
    the slowest G1 lam_min. diagonal=False: the scalar W = 1 / max lambda(M^-1 K) (the range it leaves).
    Uses M(q) and K of the model: a departure from Assumption 2 (which gives only bounds), named in
    docs/theory/derivations.md ("scaled"). Kept on disk as the bound design is (:func:`fjr_mujoco.memo.memo`).
    """
    from fjr_mujoco.memo import memo, robot_ident
    box = design.box
    ident = {"robot": robot_ident(robot), "box": [list(box.q_lo), list(box.q_hi), list(box.v_max),
                                                  list(box.rotor_v_max)],
             "settings": design.settings, "diagonal": bool(diagonal)}
    return memo("link_modes", ident, lambda: _link_modes(robot, design, diagonal))


def _link_modes(robot, design: BoundDesign, diagonal: bool) -> LinkModes:
    from fjr_mujoco.dynamics import LinkDynamics

    st = design.settings
    rng = np.random.default_rng(st["seed"])
    q1, _ = design.box.sample(st["n_samples"], rng)
    dyn = LinkDynamics(robot)
    K = robot.stiffness
    Minv = [np.linalg.inv(dyn.M(q)) for q in q1]
    if diagonal:
        w = 1.0 / (np.max([np.diag(Mi) for Mi in Minv], axis=0) * K)
    else:
        w = np.full(robot.n, 1.0)
    lam = np.array([np.sort(np.linalg.eigvals(w[:, None] * Mi * K[None, :]).real)[[0, -1]] for Mi in Minv])
    up, dn = 1.0 + st["margin"], 1.0 - st["margin"]
    top = float(lam[:, 1].max()) * up / dn
    w = w / top
    return LinkModes(tuple(float(x) for x in w), float(lam[:, 0].min()) / top * dn / up, 1.0)


def linear_loop_law(I: float, K: float, J: float, g: DSCGains, G1: float, G4: float, *, feedforward: bool,
                    weight: float) -> np.ndarray:
    """Eigenvalues of the linearised single-joint loop (q1, q1', q2, q2', x3bar, x4bar) for any DSC law variant:
    x3* = [x1] - weight G1 z2 (weight = 1, no x1: the printed law, as :func:`linear_loop`)."""
    a1, kp3 = g.c1 + 1, 1.5 + g.c3
    e = np.eye(6)
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = 1.0
    A[1] = K / I * (e[2] - e[0])
    x3s = -weight * G1 * (a1 * e[0] + e[1]) + (e[0] if feedforward else 0.0)
    A[4] = (x3s - e[4]) / g.tau3
    x4s = -kp3 * (e[2] - e[4]) + A[4]
    A[5] = (x4s - e[5]) / g.tau4
    A[3] = (-G4 * (e[3] - e[5]) - K * (e[2] - e[0])) / J
    return np.linalg.eigvals(A)


@dataclass(frozen=True)
class LawSuggestion:
    """What :func:`suggest` returns: the law (gains and options), the time step it needs and what it predicts.

    gains, options: for ``DSCController(n, bounds, gains, options)``; ``bounds`` must be ``design`` for the
    printed and scaled laws and :func:`feedforward_design` for the feed-forward ones (``needs_feedforward_phi0``).
    dt: the physics/control step the law needs [s]; bandwidth: the link loop's fastest pole [rad/s];
    predicted_error: quasi-static estimate of |z1| [rad] on the design box (see :func:`suggest`); report: all numbers.
    """

    rule_reads = ("M(q), K: lambda(M(q)^-1 K) over the design box (per joint with a per-joint weight), m2, k1, b1, "
                  "b2")  # what the rule reads of the model

    law: str
    gains: DSCGains
    options: DSCOptions
    dt: float
    bandwidth: float
    predicted_error: float
    report: dict
    design: BoundDesign | None = None  # the bound design the gains were made for (its phi's go to the controller)

    @property
    def bounds(self):
        """BoundingFunctions for ``DSCController`` (the feed-forward phi0 for the feed-forward laws)."""
        if self.design is None:
            raise GainError("LawSuggestion: no design attached")
        return self.design.bounding_functions()

    @property
    def needs_feedforward_phi0(self) -> bool:
        return self.options.feedforward

    @property
    def theta_projection(self) -> tuple[float, float]:
        """(lo, hi): theta_hat0 / 10 up to the largest theta-hat with a stable linearised loop."""
        return 0.1 * self.gains.theta_hat0, self.report["theta_hat_linear_stable_max"]

    def with_projection(self) -> LawSuggestion:
        """The same law with theta-hat projected onto :attr:`theta_projection` (DSCOptions.theta_bounds)."""
        return replace(self, options=replace(self.options, theta_bounds=self.theta_projection))

    def summary(self) -> str:
        r = self.report
        proj = "" if self.options.theta_bounds is None else \
            " theta-hat projected onto [{:.3g}, {:.3g}];".format(*self.options.theta_bounds)
        return (f"DSC law {self.law!r} (fjr_mujoco.tuning.suggest, from {r['from']}):{proj} link bandwidth "
                f"{self.bandwidth:.4g} rad/s, c1 = {self.gains.c1:.4g}, c2 = {self.gains.c2:.4g}, "
                f"theta_hat0 = {self.gains.theta_hat0:.4g}, tau3 = tau4 = {self.gains.tau4:.3g} s, "
                f"k_u = {r['k_u']:.4g} N m s/rad, link_weight = {_fmt_w(r['link_weight'])} s^2; needs dt <= "
                f"{self.dt:.3g} s; predicted quasi-static |z1| <= {self.predicted_error:.3g} rad "
                f"(design box, |qd''| <= {r['qdd_max']:g} rad/s^2)")


def _fmt_w(w) -> str:
    return f"{w:.4g}" if np.isscalar(w) else "(" + ", ".join(f"{x:.3g}" for x in w) + ")"


def suggest(design: BoundDesign, *, law: str = "feedforward_scaled", dt: float | None = None,
            bandwidth: float | None = None, qdd_max: float = 0.5, c1: float | None = None, kappa: float = 1.5,
            lam: float = 1.0, dt_ratio: float = 0.5, theta_growth: float = 2.0, damping: float = 0.1,
            c1_max: float = 400.0, fast_separation: float = 4.0, phi_share: float = 1.0, adapt_rate: float = 10.0,
            modes: LinkModes | None = None) -> LawSuggestion:
    """Gains for a DSC law variant, starting from what the user can afford: a time step ``dt`` [s] or a link-loop
    ``bandwidth`` [rad/s] (exactly one; ``design`` is the bound design the controller uses, for the feed-forward
    laws the one of :func:`feedforward_design`).

    The rule (docs/theory/derivations.md, "A gain rule from the affordable step"):
      1. rotor stage: the step must resolve the rotor velocity loop of the lightest rotor, k_u dt / b1 <= 2
         explicitly (measured limit; ``dt_ratio`` = 0.5 keeps it at 0.5 b1 / k_u), and the filters, dt <= dt_ratio
         tau3; with tau3 = tau4 = 1 / (kappa w_l) and k_u = lam b2 / tau4 (the heaviest rotor's velocity loop at
         lam / tau4), dt = dt_ratio min(b1 / (lam b2), 1) / (kappa w_l). Given dt, w_l follows; given w_l, dt.
      2. link stage: the fastest link pole is W G1 lambda_max(M^-1 K) = w_l at theta-hat = theta_growth
         theta_hat0, with W = 1 / spring_mode_sq for the scaled laws (G1 = w_l, a rate) and W = 1 otherwise
         (G1 = w_l / spring_mode_sq, in s; the printed laws' floor G1 > c2 + 1/2 makes low bandwidths
         unreachable, reported as an error). Scaled laws: c2 + 1/2 = w_l / 2 (half of G1 is fixed, half
         adaptive); unscaled: c2 = 0.5 as in :func:`suggest_gains`. delta1 as there (phi0 + phi1 contributes
         ``phi_share`` times omega1's constant part on the box), theta_hat0 from G1.
      3. c1 (the lever: |z1| ~ |z2| / (c1 + 1) while the link loop holds z2): the slowest link velocity pole is
         p >= W G1 k1 / m2 (lambda_min(M^-1 K) >= k1 / m2); with the z1 pole a1 = c1 + 1 the pair
         s^2 + p s + p a1 has damping sqrt(p / (4 a1)), so a1 = p / (4 ``damping``^2) (default damping 0.1,
         a1 = 25 p), and at most w_l / ``fast_separation`` (default 4: the damping argument needs a1 below the
         fast link pole; two_link_paper at dt = 1e-3 s with a1 = 173 against w_l = 222 rad/s diverges within
         0.25 s, three_link with a1 = 201 against 889 rad/s tracks, measured) and ``c1_max`` + 1, unless ``c1``
         is given. With ``modes`` (:func:`link_modes`,
         scaled laws only) W is its per-joint weight and p = G1 lam_min. Measured (dt = 1e-4 s, 2 s):
         three_link max|z1| 0.022 / 0.013 / 0.0068 rad at c1 = 24 / 40 / 80; a larger c1 raises the start-up
         torque (z2(0) = -qd'(0) meets the gain), e.g. two_link_planar peak |u| 4.5e4 N m at c1 = 50.
      4. predicted quasi-static error: the link loop must hold the load d = C q1' + h (+ K q1 for the laws
         without feed-forward) + M qd'' through the spring, d <= sqrt(theta0 max phi0) + m2 qdd_max on the box;
         |z2| <= d / (k1 W G1), |z1| <= |z2| / (c1 + 1). A worst-case estimate of the quasi-static part over the
         design box (use a workspace box for a realistic one), not a guaranteed bound: the dynamic part can
         exceed it (three_link, scalar weight, dt = 3e-4 s: 0.147 rad measured, 0.096 predicted).
      5. eps3 from k_u, eps2 such that omega2 theta_hat0 <= k_u on the box, as in :func:`suggest_gains`.
      6. gamma = adapt_rate theta_hat0 / (omega1_max (c1 + 1)^2): theta-hat' / theta-hat0 <= adapt_rate
         |z2 / (c1 + 1)|^2 [1/s per rad^2; z2 / (c1 + 1) ~ z1], whatever c1. omega1 grows as (c1 + 1)^4: with the
         printed gamma, c1 = 20 on two_link_planar drives theta-hat from 0.003 to 17 in 1.5 ms and the loop
         diverges (dt = 1e-4 s); with gamma not divided by (c1 + 1)^2, panda_flex at c1 = 147 drifts theta-hat
         x16 and diverges at 6.1 s (dt = 1e-5 s), measured.
    """
    from fjr_mujoco.controllers.dsc import LAWS

    if law not in LAWS:
        raise GainError(f"suggest: law must be one of {LAWS}, got {law!r}")
    if (dt is None) == (bandwidth is None):
        raise GainError(f"suggest: give exactly one of dt [s] or bandwidth [rad/s], got dt={dt!r}, "
                        f"bandwidth={bandwidth!r}")
    for nm, v in (("dt", dt), ("bandwidth", bandwidth)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise GainError(f"suggest: {nm} must be > 0, got {v!r}")
    opts = DSCOptions(law=law, link_weight=1.0) if law in ("scaled", "feedforward_scaled") else DSCOptions(law=law)
    ff, scaled = opts.feedforward, opts.scaled
    w_s2 = design.spring_mode_sq if np.isfinite(design.spring_mode_sq) else design.k2 / design.m1
    W = 1.0 / w_s2 if scaled else 1.0
    if modes is not None and not scaled:
        raise GainError(f"suggest: modes (a per-joint link weight) need a scaled law, got {law!r}")
    rotor_ratio = min(design.b1 / (lam * design.b2), 1.0)
    if dt is not None:
        w_l = dt_ratio * rotor_ratio / (kappa * dt)
        source = f"dt = {dt:.3g} s"
    else:
        w_l = float(bandwidth)
        source = f"bandwidth = {w_l:.4g} rad/s"
    tau4 = 1.0 / (kappa * w_l)
    dt_need = dt_ratio * rotor_ratio * tau4
    if modes is None:
        G1 = w_l / (W * w_s2)                   # at theta-hat = theta_growth theta_hat0
        slow = W * G1 * design.k1 / design.m2   # lower bound of the slowest link pole [rad/s]
        w_min = W
    else:
        G1 = w_l / modes.lam_max
        slow = G1 * modes.lam_min
        W = modes.weight
        w_min = min(W)
    a1 = min(slow / (4 * damping**2), w_l / fast_separation, c1_max + 1.0)
    c1v = float(c1) if c1 is not None else max(a1 - 1.0, DSCGains().c1)
    c2 = max(G1 / 2 - 0.5, 0.5) if scaled else 0.5
    g0 = replace(DSCGains(), c1=c1v, c2=c2)
    phi_max = _box_max(design, "phi0")
    kom = _k_omega1(g0)
    delta1 = phi_max / (phi_share * kom) if phi_max > 0 else g0.delta1
    omega1_max = kom * (1 + phi_share) if phi_max > 0 else kom
    th_part = G1 - c2 - 0.5
    if th_part <= 0:
        raise GainError(f"suggest: law {law!r} cannot have a link bandwidth of {w_l:.4g} rad/s on this model: it "
                        f"needs G1 = {G1:.4g} s but G1 >= c2 + 1/2 = {c2 + 0.5:g} s (spring_mode_sq = "
                        f"{w_s2:.4g} 1/s^2); use a scaled law or a smaller dt")
    theta_hat0 = th_part / (omega1_max * theta_growth)
    k_u = lam * design.b2 / tau4
    eps3 = 1.0 / (max(k_u - 0.5 - g0.c4, 1e-12) * tau4**2)
    phi2_max = _box_max(design, "phi2")
    eps2 = max(g0.eps2, phi2_max * theta_hat0 / (2 * k_u))
    gamma = adapt_rate * theta_hat0 / (omega1_max * (c1v + 1) ** 2)
    g = replace(g0, theta_hat0=theta_hat0, delta1=delta1, tau3=tau4, tau4=tau4, eps2=eps2, eps3=eps3, gamma=gamma)
    options = replace(opts, link_weight=W) if scaled else opts
    load = float(np.sqrt(design.theta0 * _box_max_single(design, "phi0"))) + design.m2 * qdd_max
    z2_max = load / (design.k1 * w_min * G1)
    err = z2_max / (c1v + 1)

    def lin_max(th):
        G = c2 + 0.5 + omega1_max * th
        return max(float(np.max(linear_loop_law(design.k2 / w_s2, design.k2, b, g, G, k_u, feedforward=ff,
                                                weight=W_lin).real)) for b in (design.b1, design.b2))

    W_lin = W if modes is None else 1.0 / w_s2  # the single-joint check at the fastest mode: W lambda_max = 1

    lo, hi = theta_hat0, theta_hat0
    while lin_max(hi) < 0 and hi < 1e3 * theta_hat0:
        lo, hi = hi, 2 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lin_max(mid) < 0 else (lo, mid)
    report = {"rule": "fjr_mujoco.tuning.suggest", "law": law, "from": source, "bandwidth": w_l, "dt": dt_need,
              "G1_max": G1, "link_weight": W, 
              "modes": None if modes is None else asdict(modes), "w_s2": w_s2, "k_u": k_u, "slow_link_pole_min": slow,
              "c1": c1v, "qdd_max": qdd_max, "load_max": load, "predicted_error": err,
              "theta_hat_linear_stable_max": lo, "linear_max_real_at_theta_hat0": lin_max(theta_hat0),
              "kappa": kappa, "lam": lam, "dt_ratio": dt_ratio, "theta_growth": theta_growth,
              "damping": damping, "fast_separation": fast_separation, "gains": asdict(g)}
    return LawSuggestion(law, g, options, dt_need, w_l, err, report, design)


def _feedforward_phi0(robot, design: BoundDesign):
    """(theta0 before the margin, phi0) of :func:`feedforward_design`: the LP fit of |C q1' + h|^2 on the design's
    samples (what it reads of ``design``: its box and settings only, so the fit is kept on disk under those)."""
    from fjr_mujoco.design import _features, _normalise, fit_lp
    from fjr_mujoco.dynamics import LinkDynamics

    st = design.settings
    rng = np.random.default_rng(st["seed"])
    q1, dq1 = design.box.sample(st["n_samples"], rng)
    dyn = LinkDynamics(robot)
    g0 = np.array([float(r @ r) for r in (dyn.bias(q, v) for q, v in zip(q1, dq1, strict=True))])
    return _normalise(fit_lp(_features(q1, dq1), g0))


ARM_LAW = "feedforward_scaled"  # the best paper-family variant on the arms (docs/theory/derivations.md, measured)


def suggest_law(robot, design: BoundDesign, *, law: str = ARM_LAW, dt: float | None = None,
                bandwidth: float | None = None, per_joint: bool = True, projection: bool = False,
                **rule) -> LawSuggestion:
    """One call for a run builder: the design the law needs (:func:`feedforward_design` for the feed-forward
    laws), the per-joint link weight (:func:`link_modes`, scaled laws, ``per_joint``), :func:`suggest` with
    ``dt`` or ``bandwidth`` and ``rule`` overrides, and optionally theta-hat projection. Use
    ``s.gains, s.options, s.bounds`` for ``DSCController`` and ``s.dt`` as the physics step; ``s.summary()``
    states the law in every output."""
    from fjr_mujoco.controllers.dsc import DSCOptions as _Opts

    des = feedforward_design(robot, design) if _Opts(law=law, link_weight=1.0 if "scaled" in law else None
                                                     ).feedforward else design
    modes = link_modes(robot, des) if per_joint and "scaled" in law else None
    s = suggest(des, law=law, dt=dt, bandwidth=bandwidth, modes=modes, **rule)
    return s.with_projection() if projection else s


def _box_max_single(design: BoundDesign, which: str, n_samples: int = 2000) -> float:
    rng = np.random.default_rng(0)
    q, v = design.box.sample(n_samples, rng)
    return float(np.max(_phi_values(getattr(design, which), q, v)))


# ---- Theorem 1 (adaptive backstepping) with the same x3* variants (docs/theory/derivations.md, "Theorem 1 variants")
def linear_loop_backstepping(I: float, K: float, J: float, W: float, G1: float, a1: float, k3: float, k4: float, *,
                             feedforward: bool = True, cancel_a2: bool = False, dt: float | None = None,
                             spring_feedforward: bool = False, hold: str = "euler") -> np.ndarray:
    """Eigenvalues of the linearised single-joint backstepping loop (state q1, q1', q2, q2'), theta-hat frozen,
    Lemma 2's psi's left out (large nu), qd = 0: z2 = q1' + a1 q1, x3* = [q1] - W G1 z2, z3 = q2 - x3*,
    x4* = -k3 z3 [+ A2], A2 = (ff - W G1 a1) q1' (the known part of x3*'), u = -k4 z4 [+ K (q2 - q1)],
    z4 = q2' - x4*; plant I q1'' = K (q2 - q1), J q2'' = u - K (q2 - q1). k3 = c3 + 1, k4 = c4 + 1/2
    (+ omega2 theta-hat). ``spring_feedforward``: u carries the spring torque (the real-drive element, with the
    plant's K), which leaves the rotor equation J q2'' = -k4 z4: the rotor no longer sees the link through the
    spring. The deflection estimate (a slow integral action, derivations.md) is left out.

    dt None: the continuous loop's eigenvalues [1/s]. dt: the sampled loop, eigenvalues of the one-step map
    (stable when all |z| < 1), with u held over dt: ``hold="euler"`` as the simulation runs it when the control
    period is one physics step (MuJoCo's semi-implicit Euler: q1', q2' first, then q1, q2 with the new rates);
    ``hold="zoh"`` the plant integrated exactly over the period (x+ = e^(A0 dt) x + int_0^dt e^(A0 s) ds b u), the
    limit of a control period of many physics steps (a real drive: the plant's own spring mode is then resolved by
    the physics step, not by the control period, which a one-step Euler map would charge to the law).
    """
    ff = 1.0 if feedforward else 0.0
    e = np.eye(4)
    z2 = e[1] + a1 * e[0]
    x3s = ff * e[0] - W * G1 * z2
    z3 = e[2] - x3s
    x4s = -k3 * z3 + ((ff - W * G1 * a1) * e[1] if cancel_a2 else 0.0)
    u = -k4 * (e[3] - x4s)
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[1] = K / I * (e[2] - e[0])
    A[3] = (u - (0.0 if spring_feedforward else K) * (e[2] - e[0])) / J
    if dt is None:
        return np.linalg.eigvals(A)
    if hold == "zoh":
        from scipy.linalg import expm
        A0 = A.copy()  # the plant alone (u = 0) and the input column b = e_3 / J
        A0[3] = -(0.0 if spring_feedforward else K) * (e[2] - e[0]) / J
        Mx = np.zeros((5, 5))
        Mx[:4, :4], Mx[3, 4] = A0, 1.0 / J
        E = expm(Mx * dt)
        return np.linalg.eigvals(E[:4, :4] + np.outer(E[:4, 4], u))
    if hold != "euler":
        raise GainError(f"linear_loop_backstepping: hold must be 'euler' or 'zoh', got {hold!r}")
    P = np.eye(4)
    P[1] += dt * A[1]
    P[3] += dt * A[3]
    P[0] = e[0] + dt * P[1]
    P[2] = e[2] + dt * P[3]
    return np.linalg.eigvals(P)


@dataclass(frozen=True)
class BacksteppingSuggestion:
    """What :func:`suggest_backstepping` returns: gains and options for ``BacksteppingController``, the step they
    are made for and what the rule predicts.

    gains, options: for ``BacksteppingController(n, s.bounds, BacksteppingBounds(b2=...), s.gains,
    options=s.options)``; link: the DSC rule's :class:`LawSuggestion` at the chosen bandwidth (the link stage
    c1, c2, delta1, theta_hat0, gamma and the link weight come from it); dt [s]; bandwidth: the link loop's
    fastest pole G1 lambda_max(W M^-1 K) [rad/s]; predicted_error: the link stage's quasi-static |z1| estimate
    [rad] (the DSC rule's, the same first stage); report: every number.
    """

    rule_reads = ("M(q), K: lambda(M(q)^-1 K) over the design box (per joint with a per-joint weight), m2, k1, b1, "
                  "b2")  # what the rule reads of the model

    x3_law: str
    gains: object  # BacksteppingGains
    options: object  # BacksteppingOptions
    dt: float
    bandwidth: float
    predicted_error: float
    link: LawSuggestion
    report: dict

    @property
    def design(self) -> BoundDesign:
        return self.link.design

    @property
    def bounds(self):
        """BoundingFunctions for the controller (the feed-forward phi0 for the feed-forward laws)."""
        return self.link.bounds

    def summary(self) -> str:
        r, g = self.report, self.gains
        return (f"backstepping x3 law {self.x3_law!r} (fjr_mujoco.tuning.suggest_backstepping, from dt = "
                f"{self.dt:.3g} s): link bandwidth {self.bandwidth:.4g} rad/s (the largest whose sampled linearised "
                f"loop keeps damping >= {r['zeta_min']:g}), c1 = {g.c1:.4g}, c2 = {g.c2:.4g}, c3 = {g.c3:.4g}, "
                f"c4 = {g.c4:.4g}, nu = {g.nu:.3g}, theta_hat0 = {g.theta_hat0:.4g}, link_weight = "
                f"{_fmt_w(r['link_weight'])} s^2; sampled loop max |z| = {r['linear_max_abs_z']:.5f}, min damping "
                f"{r['linear_min_damping']:.3f}; "
                f"predicted quasi-static |z1| <= {self.predicted_error:.3g} rad")


def suggest_backstepping(robot, design: BoundDesign, *, dt: float, x3_law: str = ARM_LAW, per_joint: bool = True,
                         stage3: float = 0.25, rotor: float = 1.0, nu: float = 1e8, zeta_min: float = 0.05,
                         cancel_a2: bool = False, n_lam: int = 5, bandwidth: float | None = None,
                         hold: str = "euler", spring_feedforward: bool = False, per_joint_rotor: bool = False,
                         **rule) -> BacksteppingSuggestion:
    """Gains for Theorem 1's backstepping with an x3* variant (``BacksteppingOptions.x3_law``) at the step ``dt`` [s].

    The law has no filters: x3*' and x4*' are differentiated analytically, but only their known parts can be
    cancelled (``cancel_a2``) or dominated (Lemma 2's psi's); the unknown x2' = M^-1 (...) and the unknown rotor
    inertia B leave the stage rates to separate the loops (docs/theory/derivations.md, "Gain search"). The rule:
      1. rotor velocity loop: c4 = ``rotor`` b1 / dt (c4 dt / b1 = 1, half the explicit limit 2 of u = -c4 z4
         on the lightest rotor); z3 stage: c3 + 1 = ``stage3`` / dt (default 0.25). The start-up torque is
         about c4 (c3 + 1) |z3(0)|, z3(0) = K^-1 g(q1) from the "reference" initial state (the rotor holds the
         link statically, x3*(0) = q1(0)), so it grows as 1/dt^2: measured max |z1| / peak |u| (4 s runs)
         two_link_planar at 5e-4 s, stage3 0.1 / 0.25 / 0.5: 4.8e-3 / 1.8e-3 / 1.1e-3 rad, 2.7e3 / 6.8e3 /
         1.4e4 N m; three_link at 1e-4 s: 1.3e-3 / 8.3e-4 / 7.6e-4 rad, 4.1e3 / 1.0e4 / 2.0e4 N m; rotor 1.5
         instead of 1 gains a factor ~1.5 in error for 1.5 in torque, and at stage3 = 1 no bandwidth is stable;
      2. link stage from :func:`suggest` at a bandwidth w_l (c1, c2, delta1, theta_hat0, gamma, the link weight),
         with w_l the largest (bisection, at most 1 / dt) for which every mode of the sampled linearised loop
         (:func:`linear_loop_backstepping`; s = ln(z) / dt) has a damping ratio -Re(s) / |s| >= ``zeta_min``
         (default 0.05; the rule's slow link pair is designed at 0.1, :func:`suggest`; |z| < 1 alone lands on
         the stability boundary, a mode with Re(s) ~ 0 at ~1/dt), for every joint (its K_i and weight W_i),
         lambda(W M^-1 K) at ``n_lam`` points of [lam_min, 1] (lam_max = 1 carries the design margin), the rotor
         inertias b1 and b2, and G1 from c2 + 1/2 (theta-hat -> 0) to its design value;
      3. nu = ``nu`` (default 1e8): Lemma 2's psi's scale as 1/nu; at nu = 1e4 (the single link's value) psi4
         reaches 3e3 in the first step on two_link_planar and, added to c4, breaks the explicit rotor limit
         (diverges within 1 ms), at 1e8 it stays below 1 (measured). Theorem 1's d grows by 2 nu (vacuous anyway).
    ``rule`` goes to :func:`suggest` (c1, damping, c1_max, fast_separation, phi_share, adapt_rate, theta_growth,
    qdd_max). Uses M(q) and K of the model for the weight (as :func:`link_modes`).
    ``bandwidth`` [rad/s]: the link bandwidth given instead of searched (the check is still made and reported, not
    enforced). ``hold``, ``spring_feedforward``: the sampled loop of :func:`linear_loop_backstepping` ("zoh" for a
    control period of many physics steps; the spring-torque feed-forward of the real-drive elements in u).
    ``per_joint_rotor``: c4_i = ``rotor`` J_i / dt for each joint's own rotor inertia J_i (reads J of the model;
    ``BacksteppingOptions.rotor_gain``), and joint i is checked with its own J_i instead of b1 and b2: the rotor
    stage of a heavy rotor is then as fast as that of a light one (c4 = b1 / dt leaves c4 / J = b1 / (b2 dt) on
    the heaviest, slower than the z3 stage on panda_flex: b1 / b2 = 0.23 < stage3).
    """
    from fjr_mujoco.controllers.backstepping import X3_LAWS, BacksteppingGains, BacksteppingOptions

    if x3_law not in X3_LAWS:
        raise GainError(f"suggest_backstepping: x3_law must be one of {X3_LAWS}, got {x3_law!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise GainError(f"suggest_backstepping: dt must be > 0, got {dt!r}")
    for nm, v in (("stage3", stage3), ("rotor", rotor), ("nu", nu), ("zeta_min", zeta_min)):
        if not (np.isfinite(v) and v > 0):
            raise GainError(f"suggest_backstepping: {nm} must be > 0, got {v!r}")
    ff, scaled = "feedforward" in x3_law, "scaled" in x3_law
    des = feedforward_design(robot, design) if ff else design
    modes = link_modes(robot, des) if per_joint and scaled else None
    w_s2 = des.spring_mode_sq if np.isfinite(des.spring_mode_sq) else des.k2 / des.m1
    k3 = stage3 / dt
    c3 = k3 - 1.0
    if c3 <= 0:
        raise GainError(f"suggest_backstepping: c3 = stage3 / dt - 1 = {c3:.4g} must be > 0 (dt = {dt:.3g} s)")
    c4 = rotor * des.b1 / dt
    Jr = np.asarray(robot.rotor_inertia, float)
    c4j = rotor * Jr / dt if per_joint_rotor else np.full(robot.n, c4)
    K = np.asarray(robot.stiffness, float)
    if modes is not None:
        Wn, W, lam_min = np.asarray(modes.weight), np.asarray(modes.weight), modes.lam_min
    else:
        Wn = np.full(robot.n, 1.0 / w_s2)  # lambda(Wn M^-1 K) <= 1 on the box, margins included
        W = Wn if scaled else np.ones(robot.n)
        lam_min = des.k1 / (des.m2 * w_s2)
    lams = np.geomspace(lam_min, 1.0, n_lam)

    def link(w_l: float) -> LawSuggestion | None:
        try:
            return suggest(des, law=x3_law, bandwidth=w_l, modes=modes, **rule)
        except GainError:
            return None  # the unscaled laws' floor G1 >= c2 + 1/2: this bandwidth is out of reach

    binding: list = [None]  # the least damped mode of the last check: (joint, lambda, J, s [1/s])

    def sampled(s: LawSuggestion) -> tuple[float, float]:
        """(max |z|, min damping ratio) of the sampled linearised loop over the joints, modes, rotors and G1."""
        g = s.gains
        G1 = s.report["G1_max"]
        zmax, zeta = 0.0, np.inf
        for i in range(robot.n):
            for lam in lams:
                for J in ((Jr[i],) if per_joint_rotor else (des.b1, des.b2)):
                    for G in (g.c2 + 0.5, G1):
                        z = linear_loop_backstepping(K[i] * Wn[i] / lam, K[i], J, W[i], G, g.c1 + 1, k3, c4j[i] + 0.5,
                                                     feedforward=ff, cancel_a2=cancel_a2, dt=dt, hold=hold,
                                                     spring_feedforward=spring_feedforward)
                        zmax = max(zmax, float(np.max(np.abs(z))))
                        sc = np.log(z.astype(complex)) / dt
                        d = -sc.real / np.abs(sc)
                        if float(np.min(d)) < zeta:
                            zeta = float(np.min(d))
                            binding[0] = (i, float(lam), float(J), complex(sc[int(np.argmin(d))]))
        return zmax, zeta

    def stable(w_l: float) -> bool:
        s = link(w_l)
        return s is not None and sampled(s)[1] >= zeta_min

    hi = 1.0 / dt
    if bandwidth is not None:
        if not (np.isfinite(bandwidth) and bandwidth > 0) or link(bandwidth) is None:
            raise GainError(f"suggest_backstepping: link bandwidth {bandwidth!r} rad/s must be > 0 and reachable by "
                            f"x3 law {x3_law!r}")
        w_l = float(bandwidth)
    elif stable(hi):
        w_l = hi
    else:
        lo = hi
        while lo > 1e-6 * hi and not stable(lo):
            lo /= 2
        if not stable(lo):
            s_lo = link(lo)
            if s_lo is not None:
                sampled(s_lo)
            where = ""
            if binding[0] is not None:
                i, lam, J, sb = binding[0]
                where = (f"; least damped at {lo:.3g} rad/s: joint {i + 1}, lambda(W M^-1 K) = {lam:.3g} (link "
                         f"spring mode sqrt(K / I) = {np.sqrt(lam / Wn[i]):.4g} rad/s), rotor {J:.4g} kg m^2, "
                         f"s = {sb.real:.3g} {'+-'} {abs(sb.imag):.4g}j 1/s")
            raise GainError(f"suggest_backstepping: no link bandwidth up to 1/dt = {hi:.4g} rad/s gives a sampled "
                            f"linearised loop with damping >= {zeta_min:g} for x3 law {x3_law!r} at dt = {dt:.3g} s "
                            f"(c3 = {c3:.4g}, c4 = {c4:.4g}"
                            f"{' per joint ' + _fmt_w(tuple(c4j)) if per_joint_rotor else ''})"
                            f"{where}; use a scaled law or a smaller dt")
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        w_l = lo
    s = link(w_l)
    g = s.gains
    gains = BacksteppingGains(c1=g.c1, c2=g.c2, c3=c3, c4=c4, delta1=g.delta1, delta2=g.delta2, eps1=g.eps1,
                              eps2=g.eps2, sigma=g.sigma, gamma=g.gamma, theta_hat0=g.theta_hat0, nu=nu)
    lw = s.options.link_weight if scaled else None
    options = BacksteppingOptions(cancel_a2=cancel_a2, x3_law=x3_law, link_weight=lw,
                                  rotor_gain=tuple(float(x) for x in c4j) if per_joint_rotor else None)
    zmax, zeta = sampled(s)
    report = {"rule": "fjr_mujoco.tuning.suggest_backstepping", "x3_law": x3_law, "dt": dt, "bandwidth": s.bandwidth,
              "bandwidth_given": bandwidth is not None, "hold": hold, "spring_feedforward": spring_feedforward,
              "zeta_min": zeta_min, "stage3": stage3, "rotor": rotor,
              "c3": c3, "c4": c4, "nu": nu, "cancel_a2": cancel_a2, "link_weight": lw if scaled else 1.0,
              "lam_min": lam_min, "linear_max_abs_z": zmax, "linear_min_damping": zeta,
              "linear_max_real_continuous": max(
                  float(np.max(linear_loop_backstepping(K[i] * Wn[i] / lam, K[i], J, W[i], s.report["G1_max"],
                                                        g.c1 + 1, k3, c4j[i] + 0.5, feedforward=ff,
                                                        cancel_a2=cancel_a2,
                                                        spring_feedforward=spring_feedforward).real))
                  for i in range(robot.n) for lam in lams
                  for J in ((Jr[i],) if per_joint_rotor else (des.b1, des.b2))),
              "per_joint_rotor": per_joint_rotor, "rotor_gain": c4j.tolist() if per_joint_rotor else None,
              "predicted_error": s.predicted_error, "gains": asdict(gains), "link_rule": s.report}
    return BacksteppingSuggestion(x3_law, gains, options, dt, s.bandwidth, s.predicted_error, s, report)
