"""Adaptive backstepping controller of Theorem 1 (eqs. 7, 19, 20, 26, 32), re-derived; see docs/theory/derivations.md.

For n joints, x1 = q1, x2 = q1', x3 = q2, x4 = q2', one scalar estimate theta-hat:

    z1 = x1 - qd,  z2 = z1' + (c1 + 1) z1                                               (7)
    omega1 = (phi0 + phi1)/delta1 + 1/(2 delta2) + c1 + (c1 + 1)^4/2 + 2                 (16)
    x3* = -(c2 + 1/2 + omega1 theta-hat) z2,   z3 = x3 - x3*                              (19)
    Psi1 = gamma omega1 |z2|^2,  Psi2 = Psi1 + gamma psi1 |z3|^2
    x4* = -(c3 + 1 + psi2 + psi1 theta-hat) z3 + s (dx3*/dtheta-hat)(Psi2 - sigma theta-hat),  z4 = x4 - x4*   (26)
    omega2 = |x1 - x3|^2/(2 eps1) + phi2/(2 eps2) + psi3,   Psi = Psi2 + gamma omega2 |z4|^2
    corrected (default):
      u = -(c4 + 1/2 + psi4 + omega2 theta-hat - gamma omega2 z3^T dx3*/dtheta-hat) z4                        (32c)
    printed ("printed", s = -1):
      u = -(c4 + 1/2 + psi3bar + omega2 theta-hat) z4 - (dx4*/dtheta-hat)(Psi - sigma theta-hat),
      psi3bar = psi3 - gamma psi3 z3^T dx3*/dtheta-hat                                                        (32)
    known B ("knownB", B = J assumed known: a departure from Assumption 2, which gives only b1, b2):
      u = -(c4 + 1/2 + omega2 theta-hat - gamma omega2 z3^T dx3*/dtheta-hat) z4 + B (A3 + dx4*/dtheta-hat th')
    theta-hat' = Psi - sigma theta-hat                                                                        (20)
``BacksteppingOptions`` holds further named departures (cancel A2 in x4*, theta-hat projection) and the variants of
the first virtual control, ``x3_law`` (the same step as the DSC's ``DSCOptions.law``; docs/theory/derivations.md,
"Theorem 1 variants"), whose change the generated derivatives carry into A2, J3, psi1, x4*, A3, J4, dx4*/dtheta-hat:

    printed             x3* = -G1 z2,   G1 = c2 + 1/2 + omega1 theta-hat                                      (19)
    feedforward         x3* = x1 - G1 z2      (phi0 bounds |C x2 + h|^2 without K x1; psi1, psi3 use |x3 - x1|^2)
    scaled              x3* = -W G1 z2        (W = link_weight [s^2], a number or per-joint: G1 becomes a rate)
    feedforward_scaled  x3* = x1 - W G1 z2
Gains for the variants (and the printed x3*) from an affordable time step:
:func:`fjr_mujoco.tuning.suggest_backstepping`.

The real-drive elements (``BacksteppingOptions``, the DSC's, docs/theory/derivations.md, "Real-drive elements for
backstepping"): u += K^ (x3 - x1); x3* += b-hat with b-hat' = -gamma_b z2 - sigma_b b-hat, whose known rate x4*
cancels (the CasADi graph with ``drive``), b-hat(0) optionally the measured deflection (no start-up burst); theta-hat
and b-hat held in a period whose command reaches the rating; c4 per joint (``rotor_gain``).

s = +1 in the corrected law (the printed minus sign in (26) adds the theta-hat' term instead of cancelling it).
Lemma 2's functions, constructed explicitly (x2' = M^-1 (K x3 - C x2 - h - K x1 - f1) is the only unknown
signal; |x2'|^2 <= kappa (|x3|^2 + phi0 + phi1), kappa = 3 max(k2^2, theta0, theta1)/m1^2 <= theta; the
feed-forward variants write x2' = M^-1 (K (x3 - x1) - C x2 - h - f1) and use |x3 - x1|^2 in place of |x3|^2):

    F2 = A2 + J3 x2',  J3 = dx3*/dx2,  A2 = dx3*/dx1 x2 + dx3*/dqd qd' + dx3*/dqd' qd''
    psi1 = |J3|_F^2 (|x3|^2 + phi0 + phi1)/(2 nu),  psi2 = |A2|^2/(2 nu) => -z3^T F2 <= |z3|^2 (psi1 th + psi2) + nu
    F3 = A3 + J4 x2',  J4 = dx4*/dx2,  A3 = dx4*/dx1 x2 + dx4*/dx3 x4 + dx4*/dqd qd' + dx4*/dqd' qd'' + dx4*/dqd'' qd'''
    psi3 = b2^2 |J4|_F^2 (|x3|^2 + phi0 + phi1)/(2 nu),
    psi4 = b2^2 |A3 + dx4*/dtheta-hat (Psi - sigma theta-hat)|^2/(2 nu)
        =>  -z4^T B (F3 + dx4*/dtheta-hat theta-hat') <= |z4|^2 (psi3 theta + psi4) + nu

(V3 = V2 + z4^T B z4/2 makes every term of x4*' appear multiplied by the unknown rotor inertia B, so none of them,
the theta-hat' term included, can be cancelled exactly when only b2 is known: they are dominated.)
The expressions and their partial derivatives have one source for every n: CasADi's graph, built at run time by
automatic differentiation (``_bs_casadi.build``), which this law evaluates with CasADi's virtual machine and the
compiled loop writes out as numba code (:mod:`fjr_mujoco.compiled.laws.backstepping`). The sympy code of
``_bs_generated.py`` (tools/gen_backstepping.py, n = 1, 2, 3) is an independent derivation of the same expressions,
kept as the tests' oracle for the CasADi pieces (tests/test_backstepping_n.py, tests/test_backstepping_variants.py);
the law never runs it. M, C, h, K, B never enter the law, only b2 >= lambda_max(B) and phi0..phi2.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.bounds import BoundingFunctions, PolynomialBounds
from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement, check_theta_bounds, validate_positive
from fjr_mujoco.controllers.virtual_control import LAWS as FIRST_LAWS
from fjr_mujoco.controllers.virtual_control import FirstVirtualControl
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.reference import Reference, RefSample

LAWS = ("corrected", "printed", "knownB")
BIAS_INITS = ("zero", "deflection")  # BacksteppingOptions.bias_init
BACKENDS = ("auto", "casadi")  # "auto" is CasADi for every n (the one source, module docstring)
X3_LAWS = FIRST_LAWS  # the names of DSCOptions.law (controllers/virtual_control.py)


@dataclass(frozen=True)
class BacksteppingOptions(FirstVirtualControl):
    """Departures from Theorem 1 (all off by default), each reported beside the corrected/printed results.

    cancel_a2: x4* gets ``+ A2`` (the known part of d x3*/dt, eq. 8) and drops psi2, i.e. the known part is
        cancelled instead of dominated by Lemma 2's psi2 |z3|^2 (standard backstepping; no plant constant needed).
    theta_bounds: ``None`` or ``(lo, hi)``: projection of theta-hat onto [lo, hi] after each update.
    rotor_inertia: B (n,) for ``law="knownB"``; None takes B = b2 I, allowed only when b1 == b2 is given.
    x3_law: the first virtual control, one of ``X3_LAWS`` (module docstring; the names and checks of
        ``DSCOptions.law``): ``"printed"`` is eq. (19) (the default, whatever ``law`` is); ``"feedforward"`` adds
        the measured link angle x1 (the bounds' phi0 must then bound |C x2 + h|^2 without K x1:
        :func:`fjr_mujoco.tuning.feedforward_design`); ``"scaled"`` multiplies the feedback part by
        ``link_weight``; ``"feedforward_scaled"`` does both.
    link_weight: W [s^2] for the scaled laws (required there, refused otherwise): a positive number, or a tuple
        of n positive numbers for a per-joint (diagonal) weight (:func:`fjr_mujoco.tuning.link_modes`).

    The real-drive elements (docs/theory/derivations.md, "Real-drive elements for backstepping"; the DSC's
    ``DSCOptions`` names and meanings):
    spring_feedforward: ``None`` or K^ (n,) [N m/rad]: u += K^ (x3 - x1), the spring torque (reads K).
    bias_gain: 0 (off) or gamma_b (a number or (n,)) [rad/(rad/s) per s]: the per-joint deflection estimate,
        x3* += b-hat, b-hat' = -gamma_b z2 - bias_leakage b-hat, projected onto |b-hat_i| <= ``bias_bound``; x4*
        gets the known rate b-hat' (backstepping differentiates x3* analytically).
    bias_init: b-hat(0), ``"zero"`` or ``"deflection"`` (the measured x3(0) - x1(0), clipped to the bound): from a
        start at the static deflection z3(0) is then 0 instead of K^-1 g, so u(0) has no burst.
    saturation_freeze: ``None`` or the rating (n,) [N m]: theta-hat and b-hat are not updated in a control period
        whose command reaches the rating on any joint (|u_i| >= rating_i).
    rotor_gain: ``None`` (c4 of the gains for every joint, eq. 32) or c4_i (n,) per joint [N m s/rad], each
        joint's rotor velocity loop sized for its own rotor (:func:`fjr_mujoco.tuning.suggest_backstepping`
        reads the rotor inertias J_i of the model for it: a departure from Assumption 2's b1, b2). Theorem 1 holds
        for any positive c4; with c4 = diag(c4_i) V3's derivative keeps -z4^T (diag(c4_i) + 1/2) z4 <=
        -(min c4_i + 1/2) |z4|^2, so c = min(..., min c4_i, ...).
    """

    cancel_a2: bool = False
    theta_bounds: tuple[float, float] | None = None
    rotor_inertia: tuple[float, ...] | None = None
    x3_law: str = "printed"
    link_weight: float | tuple[float, ...] | None = None
    spring_feedforward: tuple[float, ...] | None = None
    bias_gain: float | tuple[float, ...] = 0.0
    bias_leakage: float = 0.0
    bias_bound: float | None = None
    bias_init: str = "zero"
    saturation_freeze: tuple[float, ...] | None = None
    rotor_gain: tuple[float, ...] | None = None

    _LAW_FIELD = "x3_law"
    _LAWS_NAME = "x3 laws"

    def __post_init__(self):
        check_theta_bounds(self)
        if self.rotor_inertia is not None and not all(np.isfinite(b) and b > 0 for b in self.rotor_inertia):
            raise GainError(f"BacksteppingOptions: rotor_inertia must be > 0, got {self.rotor_inertia}")
        self.check_first_virtual_control()
        for name in ("spring_feedforward", "saturation_freeze", "rotor_gain"):
            v = getattr(self, name)
            if v is not None:
                vals = tuple(v) if isinstance(v, (tuple, list)) else (v,)
                ok = (lambda x: _positive(x) or x == np.inf) if name == "saturation_freeze" else _positive
                if not vals or not all(ok(x) for x in vals):
                    raise GainError(f"BacksteppingOptions: {name} must be None or a tuple of per-joint values > 0, "
                                    f"got {v!r}")
                object.__setattr__(self, name, tuple(float(x) for x in vals))
        bg = self.bias_gain
        if isinstance(bg, (tuple, list)):
            if not bg or not all(_positive(x) for x in bg):
                raise GainError(f"BacksteppingOptions: bias_gain must be a number >= 0 or a tuple of per-joint "
                                f"values > 0 [rad/(rad/s) per s], got {bg!r}")
            object.__setattr__(self, "bias_gain", tuple(float(x) for x in bg))
        elif not (isinstance(bg, (int, float)) and not isinstance(bg, bool) and np.isfinite(bg) and bg >= 0):
            raise GainError(f"BacksteppingOptions: bias_gain must be a finite number >= 0 or a tuple of per-joint "
                            f"values, got {bg!r}")
        v = self.bias_leakage
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0):
            raise GainError(f"BacksteppingOptions: bias_leakage must be a finite number >= 0 [1/s], got {v!r}")
        if self.bias_bound is not None and not _positive(self.bias_bound):
            raise GainError(f"BacksteppingOptions: bias_bound must be None or > 0 [rad], got {self.bias_bound!r}")
        if self.bias_init not in BIAS_INITS:
            raise GainError(f"BacksteppingOptions: bias_init must be one of {BIAS_INITS}, got {self.bias_init!r}")
        if not self.adapts_bias and (self.bias_leakage != 0 or self.bias_bound is not None
                                     or self.bias_init != "zero"):
            raise GainError("BacksteppingOptions: bias_leakage, bias_bound and bias_init apply only with bias_gain > 0")

    @property
    def adapts_bias(self) -> bool:
        """The per-joint deflection estimate b-hat is on (bias_gain > 0)."""
        return isinstance(self.bias_gain, tuple) or self.bias_gain > 0

    @property
    def adds_drive_terms(self) -> bool:
        """Any of the real-drive elements is on."""
        return self.spring_feedforward is not None or self.adapts_bias or self.saturation_freeze is not None

    def reads(self) -> str:
        """What the law reads of the model at run time, beyond b2 and the bounds."""
        parts = []
        if self.spring_feedforward is not None:
            parts.append("K (spring torque feed-forward)")
        if self.saturation_freeze is not None:
            parts.append("the torque rating")
        return ", ".join(parts) if parts else "none"


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x)) and x > 0


@dataclass(frozen=True)
class BacksteppingGains:
    """Design parameters of Theorem 1; c1..c4, delta1, delta2, eps1, eps2, sigma, gamma, theta_hat0 default to
    the paper's Sec. 5 (DSC) values. ``nu`` is Lemma 2's constant (each of (9), (10) costs nu in d; psi1..psi4
    scale as 1/nu)."""

    c1: float = 1.5
    c2: float = 3.0
    c3: float = 2.5
    c4: float = 3.0
    delta1: float = 0.005
    delta2: float = 0.04
    eps1: float = 0.1
    eps2: float = 0.01
    sigma: float = 0.0004
    gamma: float = 0.00055
    theta_hat0: float = 0.1
    nu: float = 1.0

    def __post_init__(self):
        validate_positive(self)

    @classmethod
    def tracking_single_link(cls) -> BacksteppingGains:
        """Gains with which the corrected law tracks the paper's single-link cases a and b at dt = 1 ms.

        c3 = 30, c4 = 500, nu = 1e4; everything else is the paper's (Theorem 1 holds for any positive values).
        Why (docs/theory/derivations.md, "Gain search"; experiments/backstepping_gain_search.py): at the paper's
        c4 = 3 the rotor velocity loop (c4 + B)/J = 7 rad/s is far slower than the link loop it serves,
        G1 K/I = 35..83 rad/s (G1 = c2 + 1/2 + omega1 theta-hat on the path), and x4* is never cancelled (B unknown),
        so the loop is unstable (frozen-theta-hat linearisation max Re lambda = +13.6 / +22.6 1/s, a / b).
        c4 = 500 puts the rotor loop 6-14x above the link loop (c4/J = 500 / 1000 1/s) and below the explicit
        sampled-loop limit (c4 + B) dt / J < 2 at dt = 1 ms, J = 0.5 (c4 = 1000 diverges in case b at 1 ms);
        c3 = 30 is the smallest grid value for which the linearisation is stable (max Re lambda = -2.5 1/s, the
        z1 pole -(c1 + 1)) for theta-hat 0.1 and 0.5 in both cases. nu = 1e4 makes Lemma 2's psi1..psi4 ~ 1e-4 of
        their nu = 1 values (nu = 1 gives psi's of 1e13 on the path and diverges): the domination terms are
        effectively off and the loop is stabilised by the stage gains; Theorem 1's d grows by 2 nu (vacuous
        anyway). Measured max|z1| over [5, 20] s: 0.0184 rad (a), 0.0243 rad (b).
        """
        return cls(c3=30.0, c4=500.0, nu=1e4)

    @property
    def k_omega1(self) -> float:
        return 1.0 / (2 * self.delta2) + self.c1 + (self.c1 + 1) ** 4 / 2 + 2


@dataclass(frozen=True)
class BacksteppingBounds:
    """Constants of Assumptions 2-3.

    Known to the controller (Assumption 2): ``b2`` >= lambda_max(B) (rotor inertia); it enters psi3, psi4.
    The others are *unknown* to the controller and never used by it; give them (when a report knows the plant)
    to evaluate theta (:meth:`theta`) and the Lyapunov function V3 (needs a, K, B): m1 <= lambda_min(M),
    m2 >= lambda_max(M), k1 <= lambda_min(K), k2 >= lambda_max(K), b1 <= lambda_min(B), theta0..theta2 of
    Assumption 3 (for phi0 + phi1 the sum matters: theta0 phi0 + theta1 phi1 <= max(theta0, theta1)(phi0 + phi1)).
    """

    b2: float
    m1: float | None = None
    m2: float | None = None
    k1: float | None = None
    k2: float | None = None
    b1: float | None = None
    theta0: float | None = None
    theta1: float | None = None
    theta2: float | None = None

    def __post_init__(self):
        validate_positive(self, ("b2",))
        for name in ("m1", "m2", "k1", "k2", "b1", "theta0", "theta1", "theta2"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise GainError(f"BacksteppingBounds: {name} must be a finite number >= 0 or None, got {v!r}")

    def _need(self):
        missing = [k for k in ("m1", "m2", "k1", "k2", "theta0", "theta1", "theta2") if getattr(self, k) is None]
        if missing:
            raise ConfigError(f"BacksteppingBounds: theta needs {', '.join(missing)} (unknown to the controller; "
                              "give them for reports)")

    def a_printed(self) -> float:
        """a = m2/k1^2 as printed after eq. (8)."""
        self._need()
        return self.m2 / self.k1**2

    def a_max(self) -> float:
        """The largest a for which (21) holds: (1/a) K M^-1 K >= I needs a <= k1^2/m2."""
        self._need()
        return self.k1**2 / self.m2

    def theta_paper(self, a: float) -> float:
        """theta as printed after eq. (8), for a given a."""
        self._need()
        m1, k2 = self.m1, self.k2
        return k2**2 / (a**2 * m1**2) * max(self.theta0, self.theta1, m1**2, k2**2, a**2 * m1**2,
                                            a * m1**2 / k2, self.theta2 * a**2 * m1**2 / k2**2)

    def kappa(self) -> float:
        """Lemma 2 constant: |x2'|^2 <= kappa (|x3|^2 + phi0 + phi1), kappa = 3 max(k2^2, theta0, theta1)/m1^2."""
        self._need()
        return 3 * max(self.k2**2, self.theta0, self.theta1) / self.m1**2

    def theta(self, a: float | None = None) -> float:
        """theta of Theorem 1 with the explicit psi's: max(paper theta, kappa)."""
        a = self.a_printed() if a is None else a
        return max(self.theta_paper(a), self.kappa())


def paper_case_constants(case: str) -> BacksteppingBounds:
    """Constants of the paper's single-link cases (Sec. 5) for the bounds of fjr_mujoco.paper.paper_bounds
    (case a: printed phi; case b: 'assumption3' phi).

    Paper form (2) is B q2'' - tau_c + f2 = u: B is the rotor inertia J and the motor damping B_m q2' is part of
    f2. theta0: |Mgl sin q1 + K q1|^2 <= (Mgl^2 + K^2)(sin^2 q1 + q1^2) (Cauchy-Schwarz); case b theta1 = 0.25
    (|0.5 cos q1|^2 <= 0.25 phi1, phi1 = 1), theta2 = 2 B_m^2 (|B_m q2' - 0.5 cos q2|^2 <= 2 B_m^2 q2'^2 + 0.5
    <= 2 B_m^2 (q2'^2 + 1) with phi2 = q2'^2 + 1); case a theta2 = B_m^2 (phi2 = q2'^2).
    """
    if case == "a":
        I, Mgl, K, J, Bm = 1.0, 3.0, 5.0, 1.0, 4.0
        th1, th2 = 0.0, Bm**2
    elif case == "b":
        I, Mgl, K, J, Bm = 0.5, 1.5, 2.5, 0.5, 2.0
        th1, th2 = 0.25, 2 * Bm**2
    else:
        raise ConfigError(f"case '{case}' is unknown; choose one of ('a', 'b')")
    return BacksteppingBounds(b2=J, m1=I, m2=I, k1=K, k2=K, b1=J, theta0=Mgl**2 + K**2, theta1=th1, theta2=th2)


def _phi_sum_coefficients(bounds: BoundingFunctions) -> tuple[float, ...]:
    if not (isinstance(bounds.phi0, PolynomialBounds) and isinstance(bounds.phi1, PolynomialBounds)):
        raise ConfigError("backstepping: phi0 and phi1 must be PolynomialBounds (their derivatives enter x4* and "
                          f"F3); got {type(bounds.phi0).__name__}, {type(bounds.phi1).__name__}")
    p0, p1 = bounds.phi0, bounds.phi1
    return (p0.const + p1.const, p0.q2 + p1.q2, p0.sin2 + p1.sin2, p0.v2 + p1.v2, p0.v4 + p1.v4)


class BacksteppingLaw:
    """The pure law: evaluates all generated pieces at one point (used by the controller and by the tests)."""

    def __init__(self, n: int, bounds: BoundingFunctions, constants: BacksteppingBounds,
                 gains: BacksteppingGains, law: str = "corrected", options: BacksteppingOptions | None = None,
                 *, backend: str = "auto"):
        """backend: ``"casadi"`` (automatic differentiation built at run time, any n) or ``"auto"`` (the same):
        the pieces have one source (module docstring)."""
        options = options if options is not None else BacksteppingOptions()
        if law not in LAWS:
            raise ConfigError(f"backstepping: law must be one of {LAWS}, got {law!r}")
        if backend == "generated":
            raise ConfigError("backstepping: backend 'generated' is gone: the sympy code (_bs_generated.py) is the "
                              f"tests' oracle for CasADi's pieces, not a backend; choose one of {BACKENDS}")
        if backend not in BACKENDS:
            raise ConfigError(f"backstepping: backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = "casadi"
        self.n, self.bounds, self.constants, self.gains, self.law = n, bounds, constants, gains, law
        self.options = options
        self.B = None
        if law == "knownB":
            if options.rotor_inertia is not None:
                if len(options.rotor_inertia) != n:
                    raise ConfigError(f"backstepping knownB: rotor_inertia has {len(options.rotor_inertia)} "
                                      f"entries, the robot {n} joints")
                self.B = np.asarray(options.rotor_inertia, float)
            elif constants.b1 is not None and constants.b1 == constants.b2:
                self.B = np.full(n, constants.b2)
            else:
                raise ConfigError("backstepping knownB: give BacksteppingOptions(rotor_inertia=...) or constants "
                                  "with b1 == b2 (B = J known; a departure from Assumption 2)")
        from fjr_mujoco.controllers._bs_casadi import CasadiPieces
        for name in ("spring_feedforward", "saturation_freeze", "bias_gain", "rotor_gain"):
            v = getattr(options, name)
            if isinstance(v, tuple) and len(v) not in (1, n):
                raise GainError(f"BacksteppingOptions: {name} has {len(v)} entries, the robot {n} joints")
        self.drive = options.adapts_bias  # the graph with the deflection estimate b-hat (_bs_casadi.build)
        self._fn = CasadiPieces(n, drive=self.drive)
        self._layout, self._shapes = self._fn.layout, self._fn.shapes
        g = gains
        self._ff = 1.0 if options.feedforward else 0.0
        self._p = (g.c1, g.c2, g.c3, g.delta1, g.k_omega1, g.gamma, g.sigma, g.nu,
                   -1.0 if law == "printed" else 1.0, 1.0 if options.cancel_a2 else 0.0,
                   *_phi_sum_coefficients(bounds), self._ff, *(float(w) for w in options.weights(n)))
        self.gamma_b = None
        if self.drive:
            self.gamma_b = np.broadcast_to(np.asarray(options.bias_gain, float), (n,)).copy()
            self._p = self._p + (float(options.bias_leakage), *(float(x) for x in self.gamma_b))
        self.k_spring = None if options.spring_feedforward is None else \
            np.broadcast_to(options.spring_feedforward, (n,)).copy()
        # c4, or c4_i per joint (BacksteppingOptions.rotor_gain): u's -(c4 + 1/2 + ...) z4 element by element
        self.c4 = gains.c4 if options.rotor_gain is None else np.broadcast_to(options.rotor_gain, (n,)).copy()

    def pieces(self, x1, x2, x3, x4, r0, r1, r2, r3, th: float, bh=None) -> dict[str, np.ndarray | float]:
        """All of CasADi's outputs (``_bs_casadi.OUTPUTS``) as arrays of their shapes; bh: b-hat (n,) when the
        deflection estimate is on (None: zeros)."""
        if self.drive and bh is None:
            bh = np.zeros(self.n)
        flat = self._fn(x1, x2, x3, x4, r0, r1, r2, r3, th, self._p, bh if self.drive else None)
        out, i = {}, 0
        for name, size in self._layout:
            shape = self._shapes[name]
            v = np.array(flat[i:i + size], dtype=float)
            out[name] = float(v[0]) if shape == () else v.reshape(shape) if name.startswith("J") else v
            i += size
        return out

    def evaluate(self, meas: Measurement, r: tuple, th: float, bh=None) -> dict:
        """The law at one point; bh: b-hat (n,) of the deflection estimate (None: zeros)."""
        g, b2 = self.gains, self.constants.b2
        x1, x2, x3, x4 = (np.asarray(v, float) for v in meas)
        P = self.pieces(x1, x2, x3, x4, *r, np.float64(th), bh)  # numpy's scalar: th**2 overflows to inf, where a
        # Python float raises OverflowError (a run whose theta-hat blows up is a divergence, not a crash)
        z3, dx3 = P["z3"], P["dx3s_dth"]
        z4 = x4 - P["x4s"]
        e = x1 - x3
        d3 = x3 - x1 if self._ff else x3  # |x2'|^2 <= kappa (|x3 - ff x1|^2 + phi0 + phi1) (Lemma 2)
        psi3 = b2**2 * float(np.sum(P["J4_x2"] ** 2)) * (float(d3 @ d3) + P["Phi"]) / (2 * g.nu)
        omega2 = float(e @ e) / (2 * g.eps1) + self.bounds.phi2(x3, x4) / (2 * g.eps2) + psi3
        Psi = P["Psi2"] + g.gamma * omega2 * float(z4 @ z4)
        thdot = Psi - g.sigma * th
        cross = float(z3 @ dx3)
        if self.law == "corrected":
            w = P["A3"] + P["dx4s_dth"] * thdot
            psi4 = b2**2 * float(w @ w) / (2 * g.nu)
            u = -(self.c4 + 0.5 + psi4 + omega2 * th - g.gamma * omega2 * cross) * z4
        elif self.law == "knownB":
            # B known: -z4^T B (A3 + dx4*/dth th') is cancelled, only -z4^T B J4 x2' is dominated (psi3 theta)
            psi4 = 0.0
            u = -(self.c4 + 0.5 + omega2 * th - g.gamma * omega2 * cross) * z4 \
                + self.B * (P["A3"] + P["dx4s_dth"] * thdot)
        else:
            psi4 = b2**2 * float(P["A3"] @ P["A3"]) / (2 * g.nu)
            psi3bar = psi3 - g.gamma * psi3 * cross
            u = -(self.c4 + 0.5 + psi3bar + omega2 * th) * z4 - P["dx4s_dth"] * thdot
        if self.k_spring is not None:  # BacksteppingOptions.spring_feedforward: the spring torque K^ (x3 - x1)
            u = u + self.k_spring * (x3 - x1)
        return {**P, "z4": z4, "psi3": psi3, "psi4": psi4, "omega2": omega2, "Psi": Psi, "u": u}


class BacksteppingController(Controller):
    """Adaptive backstepping (Theorem 1) for n flexible joints. State: theta_hat (scalar).

    x4* contains psi2, which contains q_d'': the law needs q_d''' and declares ``reference_order = 3``, so the
    simulation loop hands it ``RefSample.d3qd``. ``reference`` (optional) is only a fallback for callers that
    hand a bare (q_d, q_d', q_d'') sample; given, it is checked to provide the jerk.
    """

    name = "backstepping"
    model_reads = "b2 (Assumption 2's rotor-inertia bound) and its bounds phi0, phi1, phi2"
    reference_order = 3

    def __init__(self, n: int, bounds: BoundingFunctions, constants: BacksteppingBounds,
                 gains: BacksteppingGains | None = None, *, reference: Reference | None = None,
                 law: str = "corrected",
                 options: BacksteppingOptions | None = None, backend: str = "auto"):
        super().__init__(n)
        self.gains = gains if gains is not None else BacksteppingGains()
        self.options = options if options is not None else BacksteppingOptions()
        self.law = BacksteppingLaw(self.n, bounds, constants, self.gains, law, self.options, backend=backend)
        if reference is not None:
            if reference.n != self.n:
                raise ConfigError(f"backstepping: reference has {reference.n} joints, controller {self.n}")
            try:
                reference.derivatives(0.0, 3)
            except ConfigError as exc:
                raise ConfigError(f"backstepping needs q_d''' from its reference: {exc}") from None
        self.reference = reference
        self.theta_hat = float(self.gains.theta_hat0)
        self.bias_hat = np.zeros(self.n)
        o = self.options
        self._u_rated = None if o.saturation_freeze is None else np.broadcast_to(o.saturation_freeze, (self.n,)).copy()
        self._pending: tuple | None = None

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        self.theta_hat = float(self.gains.theta_hat0)
        self.bias_hat = np.zeros(self.n)
        o = self.options
        if o.adapts_bias and o.bias_init == "deflection":  # b-hat(0) = the measured deflection, within its bound
            d = np.asarray(meas.q2, float) - np.asarray(meas.q1, float)
            self.bias_hat = d if o.bias_bound is None else np.clip(d, -o.bias_bound, o.bias_bound)
        self._pending = None

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        r3 = ref.d3qd
        if r3 is None:
            if self.reference is None:
                raise ConfigError("backstepping needs q_d''': hand it reference.sample(t, 3) (RefSample.d3qd)")
            r3 = self.reference.derivatives(t, 3)[3]
        ev = self.law.evaluate(meas, (ref.qd, ref.dqd, ref.ddqd, r3), self.theta_hat,
                               self.bias_hat if self.law.drive else None)
        u = ev["u"]
        saturated = self._u_rated is not None and bool(np.any(np.abs(u) >= self._u_rated))
        self._pending = (ev["Psi"], ev["z2"], saturated)
        sig = {"z1": ev["z1"], "z2": ev["z2"], "z3": ev["z3"], "z4": ev["z4"], "x3_star": ev["x3s"],
               "x4_star": ev["x4s"], "theta_hat": self.theta_hat, "omega1": ev["omega1"], "omega2": ev["omega2"],
               "psi1": ev["psi1"], "psi2": ev["psi2"], "psi3": ev["psi3"], "psi4": ev["psi4"], "Psi": ev["Psi"]}
        if self.law.drive:
            sig["bias_hat"] = self.bias_hat.copy()
        if self._u_rated is not None:
            sig["adaptation_frozen"] = float(saturated)
        return ControlOutput(u, sig)

    def advance(self, dt: float) -> None:
        """theta-hat' = Psi - sigma theta-hat with Psi held over dt: exact exponential solution; likewise b-hat'
        = -gamma_b z2 - sigma_b b-hat with z2 held. Neither moves in a period whose command reached the rating
        (``saturation_freeze``)."""
        if self._pending is None:
            raise RuntimeError("advance() called before compute()")
        Psi, z2, frozen = self._pending
        self._pending = None
        if frozen:  # BacksteppingOptions.saturation_freeze: no adaptation in a period whose command hit the rating
            return
        s = self.gains.sigma
        decay = np.exp(-s * dt)
        self.theta_hat = float(self.theta_hat * decay + Psi * (1 - decay) / s)
        o = self.options
        if o.theta_bounds is not None:
            lo, hi = o.theta_bounds
            self.theta_hat = min(max(self.theta_hat, lo), hi)
        if self.law.drive:  # b' = -gamma_b z2 - sigma_b b, exact with z2 held (as DSCController.advance)
            gb = self.law.gamma_b
            if o.bias_leakage > 0:
                db = np.exp(-o.bias_leakage * dt)
                self.bias_hat = self.bias_hat * db - gb * z2 * ((1 - db) / o.bias_leakage)
            else:
                self.bias_hat = self.bias_hat - gb * z2 * dt
            if o.bias_bound is not None:
                self.bias_hat = np.clip(self.bias_hat, -o.bias_bound, o.bias_bound)

    @property
    def state(self) -> dict[str, np.ndarray]:
        out = {"theta_hat": np.array(self.theta_hat)}
        if self.law.drive:
            out["bias_hat"] = self.bias_hat.copy()
        return out

    def knowledge(self) -> str:
        reads = self.options.reads()
        if self.law.law == "knownB":
            base = "B (the rotor inertias, known: law knownB) and its bounds phi0, phi1, phi2"
        else:
            base = self.model_reads
        return base if reads == "none" else f"{reads}; {base}"

    def describe(self) -> dict:
        return {"name": self.name, "law": self.law.law, "backend": self.law.backend,
                "options": asdict(self.options), "law_reads": self.options.reads(), "gains": asdict(self.gains),
                "constants": asdict(self.law.constants), "bounds": self.law.bounds.description}
