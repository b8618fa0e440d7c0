"""Continuous-time reference of the single-link DSC closed loop (paper Sec. 5), independent of MuJoCo.

The plant of eqs. (1)-(3) for one link, cases a and b of Sec. 5 (the paper writes f1, f2 on the left-hand side):

    I q1'' + Mgl sin q1 + K (q1 - q2) + f1 = 0,      J q2'' + B q2' + K (q2 - q1) + f2 = u

with f1 = f2 = 0 (case a) or f1 = -0.5 cos q1, f2 = -0.5 cos q2 (case b), and the controller's own states as
ODE states: x3bar, x4bar (first-order filters, eq. 37) and theta-hat (eq. 54/62). The law is written here again,
directly from eqs. (36)-(54) for n = 1, without :class:`fjr_mujoco.controllers.DSCController`:

    z1 = q1 - qd,   z2 = z1' + (c1 + 1) z1,   phi0 = sin^2 q1 + q1^2,  phi1 = 0 (printed) or 1 (Assumption 3)
    omega1 = (phi0 + phi1)/delta1 + 1/(2 delta2) + c1 + (c1 + 1)^4/2 + 2
    x3* = -(c2 + 1/2 + omega1 theta-hat) z2;      tau3 x3bar' = x3* - x3bar;     z3 = q2 - x3bar
    x4* = -(3/2 + c3) z3 + x3bar'   (-rho1/tau3 = x3bar');   tau4 x4bar' = x4* - x4bar;   z4 = q2' - x4bar
    omega2 = (q1 - q2)^2/(2 eps1) + phi2/(2 eps2),  phi2 = q2'^2 (printed) or q2'^2 + 1 (Assumption 3)
    u = -(1/2 + 1/(eps3 tau4^2) + c4 + omega2 theta-hat) z4
    theta-hat' = gamma (omega1 z2^2 + omega2 z4^2) - sigma theta-hat

integrated by :func:`scipy.integrate.solve_ivp` (DOP853, rtol 1e-11 unless told). The reference qd = 0.5 sin(0.5 t)
[rad] is the paper's. The state vector is s = (q1, q1', q2, q2', x3bar, x4bar, theta-hat).

What it is for: the MuJoCo loop (semi-implicit Euler, zero-order hold of u and of the filters' inputs over dt)
must converge to this solution as dt -> 0; a divergence that this ODE does not show is a sampling effect. A
divergence here (``t_diverged``) is a property of the continuous closed loop from that initial state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from fjr_mujoco.errors import ConfigError

#: Sec. 5 plant constants: I [kg m^2], Mgl [N m], K [N m/rad], J [kg m^2], B [N m s/rad], disturbance amplitude
#: a in f1 = a cos q1, f2 = a cos q2 [N m].
PLANTS = {"a": dict(I=1.0, Mgl=3.0, K=5.0, J=1.0, B=4.0, dist=0.0),
          "b": dict(I=0.5, Mgl=1.5, K=2.5, J=0.5, B=2.0, dist=-0.5)}
#: Sec. 5 gains as printed (written out here, not imported from the controller, so a mutation there is caught).
PAPER_GAINS = dict(c1=1.5, c2=3.0, c3=2.5, c4=3.0, delta1=0.005, delta2=0.04, tau3=0.001, tau4=0.03, eps1=0.1,
                   eps2=0.01, eps3=8.5, sigma=0.0004, gamma=0.00055, theta_hat0=0.1)
AMPLITUDE, OMEGA = 0.5, 0.5  # qd = 0.5 sin(0.5 t) [rad]
#: Same thresholds as the simulation's default DivergenceLimits: |q| [rad], |q'| [rad/s].
ANGLE_LIMIT, RATE_LIMIT = 1e3, 1e5


@dataclass(frozen=True)
class LoopSpec:
    """One closed loop: case 'a'/'b', bounds 'printed'/'assumption3', filter_init 'eq37'/'printed', initial
    state 'rest' (all zero) or 'reference' (q1 = qd(0), q1' = qd'(0), q2 = q1 + Mgl sin(q1)/K, q2' = 0) or a
    tuple (q1, q1', q2, q2'); ``gains`` overrides entries of :data:`PAPER_GAINS`; ``theta_bounds`` (lo, hi)
    clips theta-hat (projection: theta-hat' is set to 0 when it would leave [lo, hi])."""

    case: str = "a"
    bounds: str = "printed"
    filter_init: str = "eq37"
    initial: str | tuple[float, float, float, float] = "reference"
    gains: tuple[tuple[str, float], ...] = ()
    theta_bounds: tuple[float, float] | None = None

    def __post_init__(self):
        if self.case not in PLANTS:
            raise ConfigError(f"case '{self.case}' is unknown; choose one of {tuple(PLANTS)}")
        if self.bounds not in ("printed", "assumption3"):
            raise ConfigError(f"bounds '{self.bounds}' is unknown; choose 'printed' or 'assumption3'")
        if self.filter_init not in ("eq37", "printed"):
            raise ConfigError(f"filter_init '{self.filter_init}' is unknown; choose 'eq37' or 'printed'")
        if isinstance(self.initial, str) and self.initial not in ("rest", "reference"):
            raise ConfigError(f"initial '{self.initial}' is unknown; choose 'rest', 'reference' or 4 numbers")
        for k, _ in self.gains:
            if k not in PAPER_GAINS:
                raise ConfigError(f"gain '{k}' is unknown; choose from {sorted(PAPER_GAINS)}")

    def with_gains(self, **kw: float) -> LoopSpec:
        return replace(self, gains=tuple(sorted({**dict(self.gains), **kw}.items())))

    @property
    def g(self) -> dict[str, float]:
        return {**PAPER_GAINS, **dict(self.gains)}


def _ref(t: float):
    return AMPLITUDE * np.sin(OMEGA * t), AMPLITUDE * OMEGA * np.cos(OMEGA * t)


#: The constants of one closed loop, in the order of the array that the compiled law and right-hand side read
#: (:func:`_constants`): the gains, the bound terms phi1 and the constant of phi2, omega1's and u's constant parts,
#: the projection interval of theta-hat and the plant.
CONSTANTS = ("c1", "c2", "c3", "delta1", "tau3", "tau4", "eps1", "eps2", "gamma", "sigma", "ph1", "ph2c", "k_omega1",
             "k_u", "lo", "hi", "I", "Mgl", "K", "J", "B", "dist")
_C1, _C2, _C3, _DELTA1, _TAU3, _TAU4, _EPS1, _EPS2, _GAMMA, _SIGMA, _PH1, _PH2C, _KOM1, _KU, _LO, _HI, _I, _MGL, _K, \
    _J, _B, _DIST = range(len(CONSTANTS))


def _constants(spec: LoopSpec) -> np.ndarray:
    """The loop's constants (len(CONSTANTS),) in CONSTANTS order."""
    g, p = spec.g, PLANTS[spec.case]
    c1 = g["c1"]
    ph1, ph2c = (0.0, 0.0) if spec.bounds == "printed" or spec.case == "a" else (1.0, 1.0)
    lo, hi = spec.theta_bounds if spec.theta_bounds is not None else (-np.inf, np.inf)
    named = dict(c1=c1, c2=g["c2"], c3=g["c3"], delta1=g["delta1"], tau3=g["tau3"], tau4=g["tau4"], eps1=g["eps1"],
                 eps2=g["eps2"], gamma=g["gamma"], sigma=g["sigma"], ph1=ph1, ph2c=ph2c,
                 k_omega1=1 / (2 * g["delta2"]) + c1 + (c1 + 1) ** 4 / 2 + 2,
                 k_u=0.5 + 1 / (g["eps3"] * g["tau4"] ** 2) + g["c4"], lo=lo, hi=hi, I=p["I"], Mgl=p["Mgl"], K=p["K"],
                 J=p["J"], B=p["B"], dist=p["dist"])
    return np.array([float(named[k]) for k in CONSTANTS])


def _law_of(t, s, k):
    """(u, x3bar', x4bar', theta-hat', x3*, x4*) at time t [s] and state s (7,), constants k (CONSTANTS order).
    Written once, run in plain Python floats or compiled (:data:`_law`): the same operations in the same order."""
    c1 = k[_C1]
    q1, v1, q2, v2, x3b, x4b, th = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    qd, dqd = AMPLITUDE * math.sin(OMEGA * t), AMPLITUDE * OMEGA * math.cos(OMEGA * t)
    z1 = q1 - qd
    z2 = (v1 - dqd) + (c1 + 1) * z1
    omega1 = (math.sin(q1) ** 2 + q1 * q1 + k[_PH1]) / k[_DELTA1] + k[_KOM1]
    x3s = -(k[_C2] + 0.5 + omega1 * th) * z2
    dx3b = (x3s - x3b) / k[_TAU3]
    z3 = q2 - x3b
    x4s = -(1.5 + k[_C3]) * z3 + dx3b
    dx4b = (x4s - x4b) / k[_TAU4]
    z4 = v2 - x4b
    omega2 = (q1 - q2) ** 2 / (2 * k[_EPS1]) + (v2 * v2 + k[_PH2C]) / (2 * k[_EPS2])
    u = -(k[_KU] + omega2 * th) * z4
    dth = k[_GAMMA] * (omega1 * z2 * z2 + omega2 * z4 * z4) - k[_SIGMA] * th
    if (th >= k[_HI] and dth > 0) or (th <= k[_LO] and dth < 0):
        dth = 0.0
    return u, dx3b, dx4b, dth, x3s, x4s


_law = njit(cache=True)(_law_of)


@njit(cache=True)
def _rhs(t, s, k):
    """ds/dt (7,) of the closed loop at time t [s], state s (7,), constants k."""
    q1, v1, q2, v2 = s[0], s[1], s[2], s[3]
    u, dx3b, dx4b, dth, _, _ = _law(t, s, k)
    a = k[_DIST]
    a1 = (-k[_MGL] * math.sin(q1) - k[_K] * (q1 - q2) - a * math.cos(q1)) / k[_I]
    a2 = (u - k[_B] * v2 - k[_K] * (q2 - q1) - a * math.cos(q2)) / k[_J]
    out = np.empty(7)
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = v1, a1, v2, a2, dx3b, dx4b, dth
    return out


@njit(cache=True)
def _torques(t, s, k):
    """u (N,) [N m] at times t (N,) and states s (N, 7)."""
    u = np.empty(t.size)
    for i in range(t.size):
        u[i] = _law(t[i], s[i], k)[0]
    return u


@njit(cache=True)
def _escape(s):
    return min(ANGLE_LIMIT - max(abs(s[0]), abs(s[2])), RATE_LIMIT - max(abs(s[1]), abs(s[3])))


def _make_law(spec: LoopSpec):
    """law(t, s) -> (u, x3bar', x4bar', theta-hat', x3*, x4*) at state s (7,), in plain Python floats."""
    k = tuple(_constants(spec).tolist())
    return lambda t, s: _law_of(t, s, k)


def _make_rhs(spec: LoopSpec):
    """rhs(t, s) -> ds/dt of the closed loop, (7,) (compiled)."""
    k = _constants(spec)
    return lambda t, s: _rhs(t, s, k)


def initial_vector(spec: LoopSpec) -> np.ndarray:
    """s(0) (7,): the plant's initial state and the filters per ``filter_init``."""
    p, g = PLANTS[spec.case], spec.g
    if spec.initial == "rest":
        x = (0.0, 0.0, 0.0, 0.0)
    elif spec.initial == "reference":
        qd, dqd = _ref(0.0)
        x = (qd, dqd, qd + p["Mgl"] * np.sin(qd) / p["K"], 0.0)
    else:
        x = tuple(float(v) for v in spec.initial)
        if len(x) != 4:
            raise ConfigError(f"initial state needs 4 numbers (q1, q1', q2, q2'), got {len(x)}")
    s = np.array([*x, 0.0, 0.0, g["theta_hat0"]])
    if spec.filter_init == "printed":
        s[4:6] = 1.5, 3.5
        return s
    # eq. (37): x3bar(0) = x3*(0), so x3bar'(0) = 0 and x4*(0) = -(3/2 + c3) z3(0); then x4bar(0) = x4*(0)
    law = _make_law(spec)
    s[4] = law(0.0, s)[4]
    s[5] = law(0.0, s)[5]
    return s


@dataclass(frozen=True)
class OdeRun:
    """t (N,) [s]; s (N, 7) states (q1, q1', q2, q2', x3bar, x4bar, theta-hat); u (N,) [N m];
    t_diverged [s] or None (first time |q| > 1e3 rad or |q'| > 1e5 rad/s, or where the integrator could not
    continue: a finite escape); message from solve_ivp."""

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    t_diverged: float | None
    message: str

    @property
    def q1(self) -> np.ndarray:
        return self.s[:, 0]

    @property
    def theta_hat(self) -> np.ndarray:
        return self.s[:, 6]


def integrate(spec: LoopSpec, t_end: float, *, t_eval: np.ndarray | None = None, rtol: float = 1e-11,
              atol: float = 1e-12, method: str = "DOP853") -> OdeRun:
    """Integrate the closed loop over [0, t_end] [s], states reported at ``t_eval`` (default: 1 ms grid).

    ``method``: DOP853 (default, for short horizons and tight tolerances) or a stiff solver (LSODA) for long runs
    where theta-hat grows and the loop stiffens before an escape."""
    if not (np.isfinite(t_end) and t_end > 0):
        raise ConfigError(f"t_end must be > 0 s, got {t_end}")
    if t_eval is None:
        t_eval = np.linspace(0.0, t_end, int(round(t_end / 1e-3)) + 1)

    def escape(t, s):
        return _escape(s)

    escape.terminal = True
    t_eval = np.asarray(t_eval, dtype=float)
    sol = solve_ivp(_make_rhs(spec), (0.0, t_end), initial_vector(spec), method=method, t_eval=t_eval,
                    rtol=rtol, atol=atol, events=escape)
    t_div = None
    if sol.status == 1:
        t_div = float(sol.t_events[0][0])
    elif sol.status == -1:  # step size underflow: the solution escapes in finite time (within one t_eval step)
        t_div = float(sol.t[-1]) if sol.t.size else 0.0
    t_eval, s = sol.t, sol.y.T
    u = _torques(t_eval, np.ascontiguousarray(s), _constants(spec))
    return OdeRun(t_eval, s, u, t_div, str(sol.message))
