"""Modified adaptive dynamic surface controller of Theorem 2 (eqs. 36-37, 41, 45, 54; single link eqs. 59-62).

For n joints, with x1 = q1, x2 = q1', x3 = q2, x4 = q2' and one scalar estimate theta-hat:

    z1 = x1 - qd,  z2 = z1' + (c1 + 1) z1                                        (36)
    omega1 = (phi0 + phi1) / delta1 + 1/(2 delta2) + c1 + (c1 + 1)^4 / 2 + 2     (16)
    x3* = -(c2 + 1/2 + omega1 theta-hat) z2                                      (41)
    tau3 x3bar' + x3bar = x3*,   rho1 = x3bar - x3*,   z3 = x3 - x3bar           (37)
    x4* = -(3/2 + c3) z3 - rho1 / tau3                                           (45)
    tau4 x4bar' + x4bar = x4*,   rho2 = x4bar - x4*,   z4 = x4 - x4bar           (37)
    omega2 = |x1 - x3|^2 / (2 eps1) + phi2 / (2 eps2)                             (51)
    u = -(1/2 + 1/(eps3 tau4^2) + c4 + omega2 theta-hat) z4                       (54)
    theta-hat' = gamma (omega1 |z2|^2 + omega2 |z4|^2) - sigma theta-hat          (54), Lambda of (53)

Checked against the derivation: -rho1/tau3 = x3bar' (so x4* carries the filtered derivative, the DSC
feed-forward); theta-hat' = Lambda - sigma theta-hat with Lambda = gamma omega1 |z2|^2 + gamma omega2 |z4|^2 is
the single-link law (62). Neither M, C, h nor B enter the law; phi0, phi1, phi2 are inputs.

Departures from the printed law are options (:class:`DSCOptions`), all off by default except where the
printed text is ambiguous (the filter initial values, see ``filter_init``). ``DSCOptions.law`` names the variant
of the first virtual control (derived in docs/theory/derivations.md, "Theorem 2 variants"):

    printed             x3* = -G1 z2,                 G1 = c2 + 1/2 + omega1 theta-hat                   (41)
    feedforward         x3* = x1 - G1 z2              (K x1 leaves Assumption 3's phi0: phi0 bounds C x2 + h)
    scaled              x3* = -W G1 z2                (W = link_weight [s^2], ~ 1/lambda_max(M^-1 K): G1 in rad/s;
                                                       a number or a per-joint diagonal, tuning.link_modes)
    feedforward_scaled  x3* = x1 - W G1 z2

Gains for the variants from an affordable time step: :func:`fjr_mujoco.tuning.suggest_law`.

Command limits (``DSCOptions.deflection_limit``, ``rotor_speed_limit``, ``filter_rate_limit``; derived in
docs/theory/derivations.md, "Command limits"): the filters' inputs are limited to what a rated drive can do,
x3c = x1 + sat_D(x3* - x1) and x4c = sat_V(x4*), each filter optionally rate-limited,
x_bar' = sat_R((x_c - x_bar) / tau), and the adaptation (and the deflection estimate) read the compensated error
v2 = z2 - xi2 of command-filtered backstepping (Farrell et al. 2009) instead of z2:

    xi1' = -(c1 + 1) xi1 + xi2,   xi2' = -G1 xi2 + W^-1 (x3c - x3*) + (c1 + 1) xi1'
    xi3' = -(3/2 + c3) xi3 + (x4c - x4*)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.bounds import BoundingFunctions
from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement, check_theta_bounds, validate_positive
from fjr_mujoco.controllers.virtual_control import LAWS as FIRST_LAWS
from fjr_mujoco.controllers.virtual_control import FirstVirtualControl
from fjr_mujoco.errors import GainError
from fjr_mujoco.reference import RefSample


@dataclass(frozen=True)
class DSCGains:
    """Design parameters of Theorem 2; defaults are the paper's Sec. 5 values."""

    c1: float = 1.5
    c2: float = 3.0
    c3: float = 2.5
    c4: float = 3.0
    delta1: float = 0.005
    delta2: float = 0.04
    tau3: float = 0.001
    tau4: float = 0.03
    eps1: float = 0.1
    eps2: float = 0.01
    eps3: float = 8.5
    sigma: float = 0.0004
    gamma: float = 0.00055
    theta_hat0: float = 0.1

    def __post_init__(self):
        validate_positive(self)


FILTER_INITS = ("eq37", "printed")
LAWS = FIRST_LAWS  # controllers/virtual_control.py, shared with backstepping


@dataclass(frozen=True)
class DSCOptions(FirstVirtualControl):
    """Named choices where the paper is silent or ambiguous, and departures from the printed law.

    filter_init: ``"eq37"`` sets x3bar(0) = x3*(0), x4bar(0) = x4*(0) as eq. (37) prescribes; ``"printed"``
        uses the Sec. 5 values as OCR'd ("x3bar(0) = 1.5 and x3bar(0) = 3.5", read as x3bar(0) = 1.5,
        x4bar(0) = 3.5).
    theta_bounds: ``None`` (printed law) or ``(lo, hi)``: projection of theta-hat onto [lo, hi] after each
        update, a standard robustification (not in the paper).
    law: the first virtual control, one of ``LAWS`` (module docstring): ``"printed"`` is eq. (41);
        ``"feedforward"`` adds the measured link angle x1 to x3* (the bounds' phi0 must then bound
        |C q1' + h|^2 without K q1, see :func:`fjr_mujoco.tuning.feedforward_design`); ``"scaled"`` multiplies
        the feedback part by ``link_weight``; ``"feedforward_scaled"`` does both.
    link_weight: W [s^2] for the scaled laws (required there, refused otherwise): the link velocity loop's
        poles are G1 lambda_i(W M^-1 K), so W = 1 / max lambda(M^-1 K) makes G1 the loop bandwidth in rad/s. A
        tuple of n positive numbers is a per-joint (diagonal) weight (:func:`fjr_mujoco.tuning.link_modes`).
    x4bar_feedforward: ``None`` (the printed (54)) or b2 [kg m^2], the rotor-inertia bound of Assumption 2: a named
        reading of (50)/(54) in which u also cancels the term z4^T B x4bar' of (50) with b2, u += b2 x4bar'
        (x4bar' = (x4* - x4bar) / tau4 = -rho2 / tau4), instead of dominating it by (52)'s 1/(eps3 tau4^2) z4.
        Not the printed law; the single-link report calls it "x4bar' in u".
    deflection_limit: None or per-joint D [rad] (> 0, inf: none): the rotor filter's input is limited to
        x3c = x1 + sat_D(x3* - x1), the deflection a rated motor can hold (``fjr run`` sets D = margin x
        rating / K). rotor_speed_limit: None or per-joint V [rad/s]: x4c = sat_V(x4*). filter_rate_limit: None or
        (R3 [rad/s], R4 [rad/s^2]) (inf: none): x3bar' and x4bar' limited in magnitude. Any of them turns on the
        compensated errors xi1, xi2, xi3 (module docstring; a scaled law is needed: W^-1 is the link's nominal
        input gain); ``compensated=False`` keeps the limits and drops the compensation (z2 drives the adaptation:
        the ablation).
    """

    filter_init: str = "eq37"
    theta_bounds: tuple[float, float] | None = None
    law: str = "printed"
    link_weight: float | tuple[float, ...] | None = None
    x4bar_feedforward: float | None = None
    spring_feedforward: tuple[float, ...] | None = None
    gravity_feedforward: bool = False
    bias_gain: float | tuple[float, ...] = 0.0
    bias_leakage: float = 0.0
    bias_bound: float | None = None
    saturation_freeze: tuple[float, ...] | None = None
    deflection_limit: tuple[float, ...] | None = None
    rotor_speed_limit: tuple[float, ...] | None = None
    filter_rate_limit: tuple[float, float] | None = None
    compensated: bool = True

    @property
    def limits_commands(self) -> bool:
        """The command limits (deflection, rotor speed or filter rate; docs/theory/derivations.md, "Command
        limits") are on."""
        return (self.deflection_limit is not None or self.rotor_speed_limit is not None
                or self.filter_rate_limit is not None)

    @property
    def adds_drive_terms(self) -> bool:
        """Any of the real-drive elements (docs/theory/derivations.md, "Real-drive elements") is on."""
        return (self.spring_feedforward is not None or self.gravity_feedforward or self.adapts_bias
                or self.saturation_freeze is not None)

    @property
    def adapts_bias(self) -> bool:
        """The per-joint deflection estimate b-hat is on (bias_gain > 0)."""
        return isinstance(self.bias_gain, tuple) or self.bias_gain > 0

    def reads(self) -> str:
        """What the law reads of the model at run time, beyond the bounds and the Assumption 2 constants."""
        parts = []
        if self.spring_feedforward is not None:
            parts.append("K (spring torque feed-forward)")
        if self.gravity_feedforward:
            parts.append("h(q), K (nominal gravity feed-forward)")
        if self.x4bar_feedforward is not None:
            parts.append("b2 (x4bar' feed-forward)")
        if self.saturation_freeze is not None:
            parts.append("the torque rating")
        if self.deflection_limit is not None:
            parts.append("rating / K (deflection limit)")
        return ", ".join(parts) if parts else "none"

    def __post_init__(self):
        if self.filter_init not in FILTER_INITS:
            raise GainError(f"DSCOptions: filter_init must be one of {FILTER_INITS}, got {self.filter_init!r}")
        check_theta_bounds(self)
        self.check_first_virtual_control()
        b2 = self.x4bar_feedforward
        if b2 is not None and not (isinstance(b2, (int, float)) and not isinstance(b2, bool) and np.isfinite(b2)
                                   and b2 > 0):
            raise GainError(f"DSCOptions: x4bar_feedforward must be None or b2 > 0 [kg m^2], got {b2!r}")
        for name in ("spring_feedforward", "saturation_freeze"):
            v = getattr(self, name)
            if v is not None:
                vals = tuple(v) if isinstance(v, (tuple, list)) else (v,)
                ok = (lambda x: _positive(x) or x == np.inf) if name == "saturation_freeze" else _positive
                if not vals or not all(ok(x) for x in vals):
                    raise GainError(f"DSCOptions: {name} must be None or a tuple of per-joint values > 0, got {v!r}")
                object.__setattr__(self, name, tuple(float(x) for x in vals))
        if not isinstance(self.gravity_feedforward, bool):
            raise GainError(f"DSCOptions: gravity_feedforward must be True or False, got {self.gravity_feedforward!r}")
        bg = self.bias_gain
        if isinstance(bg, (tuple, list)):
            if not bg or not all(_positive(x) for x in bg):
                raise GainError(f"DSCOptions: bias_gain must be a number >= 0 or a tuple of per-joint values > 0 "
                                f"[rad/(rad/s) per s], got {bg!r}")
            object.__setattr__(self, "bias_gain", tuple(float(x) for x in bg))
        elif not (isinstance(bg, (int, float)) and not isinstance(bg, bool) and np.isfinite(bg) and bg >= 0):
            raise GainError(f"DSCOptions: bias_gain must be a finite number >= 0 or a tuple of per-joint values, "
                            f"got {bg!r}")
        v = self.bias_leakage
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0):
            raise GainError(f"DSCOptions: bias_leakage must be a finite number >= 0 [1/s], got {v!r}")
        if self.bias_bound is not None and not _positive(self.bias_bound):
            raise GainError(f"DSCOptions: bias_bound must be None or > 0 [rad], got {self.bias_bound!r}")
        if not self.adapts_bias and (self.bias_leakage != 0 or self.bias_bound is not None):
            raise GainError("DSCOptions: bias_leakage and bias_bound apply only with bias_gain > 0")
        for name in ("deflection_limit", "rotor_speed_limit"):
            v = getattr(self, name)
            if v is not None:
                vals = tuple(v) if isinstance(v, (tuple, list)) else (v,)
                if not vals or not all(_positive(x) or x == np.inf for x in vals):
                    raise GainError(f"DSCOptions: {name} must be None or a tuple of per-joint values > 0 (inf: "
                                    f"none), got {v!r}")
                object.__setattr__(self, name, tuple(float(x) for x in vals))
        r = self.filter_rate_limit
        if r is not None:
            if not (isinstance(r, (tuple, list)) and len(r) == 2 and all(_positive(x) or x == np.inf for x in r)):
                raise GainError(f"DSCOptions: filter_rate_limit must be None or (R3 [rad/s], R4 [rad/s^2]), each > 0 "
                                f"(inf: none), got {r!r}")
            object.__setattr__(self, "filter_rate_limit", (float(r[0]), float(r[1])))
        if not isinstance(self.compensated, bool):
            raise GainError(f"DSCOptions: compensated must be True or False, got {self.compensated!r}")
        if self.limits_commands:
            if not self.scaled:
                raise GainError(f"DSCOptions: the command limits need a scaled law (their compensated errors use "
                                f"W^-1, the link's nominal input gain), got law {self.law!r}")
            if self.filter_init != "eq37":
                raise GainError("DSCOptions: the command limits start the filters at the limited commands "
                                "(filter_init 'eq37'), got 'printed'")
        elif not self.compensated:
            raise GainError("DSCOptions: compensated=False applies only with a command limit")


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x)) and x > 0


class DSCController(Controller):
    """Adaptive DSC for n flexible joints. State: x3bar, x4bar (n,), theta_hat (scalar)."""

    name = "dsc"
    model_reads = "none (its bounds phi0, phi1, phi2 only)"

    def __init__(self, n: int, bounds: BoundingFunctions, gains: DSCGains | None = None,
                 options: DSCOptions | None = None, *, nominal=None):
        super().__init__(n)
        self.gains = gains if gains is not None else DSCGains()
        self.options = options if options is not None else DSCOptions()
        self.bounds = bounds
        g = self.gains
        self._k_omega1 = 1.0 / (2 * g.delta2) + g.c1 + (g.c1 + 1) ** 4 / 2 + 2
        self._k_u = 0.5 + 1.0 / (g.eps3 * g.tau4**2) + g.c4
        self._feedforward = self.options.feedforward
        self._scaled = self.options.scaled
        w = self.options.link_weight
        if isinstance(w, tuple):
            if len(w) != self.n:
                raise GainError(f"DSCOptions: link_weight has {len(w)} entries, the robot {self.n} joints")
            w = np.asarray(w, float)
        self._link_weight = w
        o = self.options
        for name in ("spring_feedforward", "saturation_freeze", "bias_gain"):
            v = getattr(o, name)
            if isinstance(v, tuple) and len(v) not in (1, self.n):
                raise GainError(f"DSCOptions: {name} has {len(v)} entries, the robot {self.n} joints")
        self._k_spring = None if o.spring_feedforward is None else np.broadcast_to(o.spring_feedforward,
                                                                                    (self.n,)).copy()
        self._u_rated = None if o.saturation_freeze is None else np.broadcast_to(o.saturation_freeze, (self.n,)).copy()
        if o.gravity_feedforward and nominal is None:
            raise GainError("DSCOptions: gravity_feedforward needs the nominal model (DSCController(..., nominal=))")
        self.nominal = nominal if o.gravity_feedforward else None
        self._gamma_b = np.broadcast_to(np.asarray(o.bias_gain, float), (self.n,)).copy() if o.adapts_bias else None
        for name in ("deflection_limit", "rotor_speed_limit"):
            v = getattr(o, name)
            if isinstance(v, tuple) and len(v) not in (1, self.n):
                raise GainError(f"DSCOptions: {name} has {len(v)} entries, the robot {self.n} joints")
        self._limited = o.limits_commands
        inf = np.full(self.n, np.inf)
        self._d_lim = inf if o.deflection_limit is None else np.broadcast_to(o.deflection_limit, (self.n,)).copy()
        self._v_lim = inf if o.rotor_speed_limit is None else np.broadcast_to(o.rotor_speed_limit, (self.n,)).copy()
        self._rates = (np.inf, np.inf) if o.filter_rate_limit is None else o.filter_rate_limit
        self.x3bar = np.zeros(self.n)
        self.x4bar = np.zeros(self.n)
        self.theta_hat = g.theta_hat0
        self.bias_hat = np.zeros(self.n)
        self.xi = np.zeros((3, self.n))  # the compensated errors' xi1, xi2, xi3 (command limits)
        self._pending_limits = None
        self._pending: tuple[np.ndarray, np.ndarray, float, np.ndarray, bool] | None = None

    # -- the law ---------------------------------------------------------------------------------
    def _first_stage(self, meas: Measurement, ref: RefSample, theta_hat: float):
        g = self.gains
        z1 = meas.q1 - ref.qd
        z2 = (meas.dq1 - ref.dqd) + (g.c1 + 1) * z1
        omega1 = (self.bounds.phi0(meas.q1, meas.dq1) + self.bounds.phi1(meas.q1, meas.dq1)) / g.delta1 \
            + self._k_omega1
        x3s = -(g.c2 + 0.5 + omega1 * theta_hat) * z2
        if self._scaled:
            x3s = self._link_weight * x3s
        if self._feedforward:
            x3s = x3s + meas.q1
        if self.nominal is not None:  # DSCOptions.gravity_feedforward: the deflection that holds h(qd)
            x3s = x3s + self.nominal.dyn.h(ref.qd) / self.nominal.K
        if self._gamma_b is not None:  # DSCOptions.bias_gain: the learnt per-joint deflection
            x3s = x3s + self.bias_hat
        return z1, z2, omega1, x3s

    def _x4_star(self, meas: Measurement, x3s: np.ndarray, x3bar: np.ndarray):
        g = self.gains
        rho1 = x3bar - x3s
        z3 = meas.q2 - x3bar
        return rho1, z3, -(1.5 + g.c3) * z3 - rho1 / g.tau3

    def _x3_cmd(self, meas: Measurement, x3s: np.ndarray) -> np.ndarray:
        """x3c = x1 + sat_D(x3* - x1) (DSCOptions.deflection_limit; x3* itself where D is inf)."""
        return np.where(np.isinf(self._d_lim), x3s, meas.q1 + np.clip(x3s - meas.q1, -self._d_lim, self._d_lim))

    def _limited_stages(self, meas: Measurement, x3s: np.ndarray):
        """The rotor stages with the command limits: x3c, x3bar' (rate-limited), rho1 = x3bar - x3c, z3, x4* (the
        printed (45) with x3bar' of the limited filter), x4c = sat_V(x4*), x4bar', rho2 = x4bar - x4c."""
        g = self.gains
        r3, r4 = self._rates
        x3c = self._x3_cmd(meas, x3s)
        x3d = np.clip((x3c - self.x3bar) / g.tau3, -r3, r3)
        rho1 = self.x3bar - x3c
        z3 = meas.q2 - self.x3bar
        x4s = -(1.5 + g.c3) * z3 + x3d
        x4c = np.clip(x4s, -self._v_lim, self._v_lim)
        x4d = np.clip((x4c - self.x4bar) / g.tau4, -r4, r4)
        return x3c, x3d, rho1, z3, x4s, x4c, x4d, self.x4bar - x4c

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        self.theta_hat = float(self.gains.theta_hat0)
        self.bias_hat = np.zeros(self.n)
        self._pending = None
        if self.options.filter_init == "printed":
            self.x3bar = np.full(self.n, 1.5)
            self.x4bar = np.full(self.n, 3.5)
            return
        self.xi = np.zeros((3, self.n))
        _, _, _, x3s = self._first_stage(meas, ref, self.theta_hat)
        if self._limited:  # the filters start at the limited commands (inside their ranges)
            self.x3bar = self._x3_cmd(meas, x3s)
            self.x4bar = self._limited_stages(meas, x3s)[5]
            return
        self.x3bar = x3s.copy()
        _, _, x4s = self._x4_star(meas, x3s, self.x3bar)
        self.x4bar = x4s.copy()

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        g = self.gains
        th = self.theta_hat
        z1, z2, omega1, x3s = self._first_stage(meas, ref, th)
        if self._limited:  # DSCOptions' command limits
            x3c, x3d, rho1, z3, x4s, x4c, x4d, rho2 = self._limited_stages(meas, x3s)
        else:
            rho1, z3, x4s = self._x4_star(meas, x3s, self.x3bar)
            rho2 = self.x4bar - x4s
        z4 = meas.dq2 - self.x4bar
        e = meas.q1 - meas.q2
        omega2 = float(e @ e) / (2 * g.eps1) + self.bounds.phi2(meas.q2, meas.dq2) / (2 * g.eps2)
        u = -(self._k_u + omega2 * th) * z4
        if self.options.x4bar_feedforward is not None and self._limited:  # u += b2 x4bar' (the limited filter's)
            u = u + self.options.x4bar_feedforward * x4d
        elif self.options.x4bar_feedforward is not None:  # the named reading "x4bar' in u" (DSCOptions)
            u = u - self.options.x4bar_feedforward * rho2 / g.tau4
        if self._k_spring is not None:  # DSCOptions.spring_feedforward: the spring torque K^ (x3 - x1)
            u = u + self._k_spring * (meas.q2 - meas.q1)
        v2 = z2
        if self._limited and self.options.compensated:  # the compensated error drives the adaptation
            v2 = z2 - self.xi[1]
        lam = g.gamma * (omega1 * float(v2 @ v2) + omega2 * float(z4 @ z4))
        saturated = self._u_rated is not None and bool(np.any(np.abs(u) >= self._u_rated))
        self._pending = (x3s, x4s, lam, v2, saturated)
        if self._limited:
            self._pending_limits = (x3c, x4c, x3c - x3s, x4c - x4s, g.c2 + 0.5 + omega1 * th)
        signals = {
            "z1": z1, "z2": z2, "z3": z3, "z4": z4, "x3_star": x3s, "x4_star": x4s,
            "x3_bar": self.x3bar.copy(), "x4_bar": self.x4bar.copy(), "rho1": rho1, "rho2": rho2,
            "omega1": omega1, "omega2": omega2, "theta_hat": th,
        }
        if self._gamma_b is not None:
            signals["bias_hat"] = self.bias_hat.copy()
        if self._u_rated is not None:
            signals["adaptation_frozen"] = float(saturated)
        if self._limited:
            signals.update({"x3_cmd": x3c, "x4_cmd": x4c, "xi1": self.xi[0].copy(), "xi2": self.xi[1].copy(),
                            "xi3": self.xi[2].copy(), "v2": v2})
        return ControlOutput(u, signals)

    def advance(self, dt: float) -> None:
        """Exact integration over dt with x3*, x4* and Lambda held (zero-order hold).

        The filters are linear, so x_bar(t + dt) = x* + (x_bar - x*) exp(-dt/tau) is exact and stable for any
        dt (forward Euler would need dt < 2 tau3 = 2 ms); likewise theta-hat' = Lambda - sigma theta-hat.
        """
        if self._pending is None:
            raise RuntimeError("advance() called before compute()")
        g = self.gains
        x3s, x4s, lam, z2, frozen = self._pending
        if self._limited:
            self._advance_limited(dt)
        else:
            self.x3bar = x3s + (self.x3bar - x3s) * np.exp(-dt / g.tau3)
            self.x4bar = x4s + (self.x4bar - x4s) * np.exp(-dt / g.tau4)
        o = self.options
        self._pending = None
        if frozen:  # DSCOptions.saturation_freeze: no adaptation in a period whose command reached the rating
            return
        decay = np.exp(-g.sigma * dt)
        self.theta_hat = float(self.theta_hat * decay + lam * (1 - decay) / g.sigma)
        if o.theta_bounds is not None:
            lo, hi = o.theta_bounds
            self.theta_hat = min(max(self.theta_hat, lo), hi)
        if self._gamma_b is not None:  # b' = -gamma_b z2 - sigma_b b, exact with z2 held
            if o.bias_leakage > 0:
                db = np.exp(-o.bias_leakage * dt)
                self.bias_hat = self.bias_hat * db - self._gamma_b * z2 * ((1 - db) / o.bias_leakage)
            else:
                self.bias_hat = self.bias_hat - self._gamma_b * z2 * dt
            if o.bias_bound is not None:
                self.bias_hat = np.clip(self.bias_hat, -o.bias_bound, o.bias_bound)

    def _advance_limited(self, dt: float) -> None:
        """The limited filters (exact with their inputs held, :func:`limited_filter_step`) and the compensated
        errors over the period: xi3 exactly, (xi1, xi2) by one backward-Euler step (:func:`xi_link_step`), G1 and
        the limiting errors held."""
        g = self.gains
        x3c, x4c, d3, d4, g1 = self._pending_limits
        r3, r4 = self._rates
        a3, a4 = np.exp(-dt / g.tau3), np.exp(-dt / g.tau4)
        k3 = 1.5 + g.c3
        e3 = np.exp(-k3 * dt)
        w = np.broadcast_to(np.asarray(self._link_weight, dtype=float), (self.n,))
        for i in range(self.n):
            self.x3bar[i] = limited_filter_step(self.x3bar[i], x3c[i], a3, g.tau3, r3, dt)
            self.x4bar[i] = limited_filter_step(self.x4bar[i], x4c[i], a4, g.tau4, r4, dt)
            self.xi[0, i], self.xi[1, i] = xi_link_step(self.xi[0, i], self.xi[1, i], d3[i] / w[i], g1, g.c1 + 1, dt)
            self.xi[2, i] = self.xi[2, i] * e3 + d4[i] * ((1 - e3) / k3)
        self._pending_limits = None

    @property
    def state(self) -> dict[str, np.ndarray]:
        out = {"x3_bar": self.x3bar.copy(), "x4_bar": self.x4bar.copy(), "theta_hat": np.array(self.theta_hat)}
        if self._gamma_b is not None:
            out["bias_hat"] = self.bias_hat.copy()
        if self._limited:
            out["xi"] = self.xi.copy()
        return out

    def knowledge(self) -> str:
        """The class's declaration, refined by the options that read the model (DSCOptions.reads)."""
        reads = self.options.reads()
        return self.model_reads if reads == "none" else f"{reads}; its bounds phi0, phi1, phi2"

    def describe(self) -> dict:
        out = {"name": self.name, "gains": asdict(self.gains), "options": asdict(self.options),
               "bounds": self.bounds.description, "law_reads": self.options.reads()}
        if self.nominal is not None:
            out["nominal_model"] = self.nominal.source
        return out


def limited_filter_step(x: float, c: float, a: float, tau: float, rate: float, dt: float) -> float:
    """x(t + dt) of the rate-limited first-order filter x' = sat_rate((c - x) / tau) with c held, exactly: a ramp
    at the rate while |c - x| > rate tau, then the exponential x = c + (x - c) a, a = exp(-dt / tau) (with rate inf:
    that exponential alone, the unlimited filter's arithmetic). Scalar math only: the compiled law runs this
    function (fjr_mujoco/compiled/laws/dsc.py)."""
    e = c - x
    if not abs(e) > rate * tau:
        return c + (x - c) * a
    s = 1.0 if e > 0 else -1.0
    t1 = (abs(e) - rate * tau) / rate  # time to reach |c - x| = rate tau
    if dt <= t1:
        return x + s * rate * dt
    return c - s * rate * tau * math.exp(-(dt - t1) / tau)


def xi_link_step(xi1: float, xi2: float, w: float, g1: float, c: float, dt: float) -> tuple[float, float]:
    """One backward-Euler step over dt of the link stage's compensated errors (docs/theory/derivations.md, "Command
    limits"), with G1 = g1, c = c1 + 1 and w = W^-1 (x3c - x3*) held:

        xi1' = -c xi1 + xi2,   xi2' = -c^2 xi1 - (G1 - c) xi2 + w

    (x_new - x) / dt = A x_new + b solved in closed form; stable for every dt (det = 1 + G1 dt + c G1 dt^2 > 0 for
    G1 > 0). Scalar math only: the compiled law runs this function."""
    r2 = xi2 + dt * w
    det = (1 + c * dt) * (1 + (g1 - c) * dt) + c * c * dt * dt
    y1 = ((1 + (g1 - c) * dt) * xi1 + dt * r2) / det
    y2 = ((1 + c * dt) * r2 - c * c * dt * xi1) / det
    return y1, y2
