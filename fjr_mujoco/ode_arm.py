"""Continuous-time reference of the DSC closed loop on an n-link arm, independent of MuJoCo and of the controller.

The arm's counterpart of :mod:`fjr_mujoco.ode_reference` (the single link). The plant is Spong's reduced model

    M(q1) q1'' + C(q1, q1') q1' + g(q1) + D1 q1' = K (q2 - q1)       (link side: Pinocchio's ABA)
    J q2'' + B q2' + K (q2 - q1) = u                                  (rotor side)

with M, C, g from the Pinocchio link-side model of the MJCF (:func:`fjr_mujoco.dynamics.build_link_model`), and K,
J, B, D1 (the link joints' viscous damping, 0 on the shipped arms) read from the compiled MuJoCo model. The law is
Theorem 2's DSC with the first virtual control of docs/theory/derivations.md ("Theorem 2 variants"), written here
again from the equations, without :mod:`fjr_mujoco.controllers.dsc`:

    z1 = q1 - qd,   z2 = z1' + (c1 + 1) z1                                              (36)
    omega1 = (phi0(q1, q1') + phi1(q1, q1')) / delta1 + 1/(2 delta2) + c1 + (c1 + 1)^4 / 2 + 2
    G1 = c2 + 1/2 + omega1 theta-hat
    x3* = ff q1 - W G1 z2      (ff = 1 for the feed-forward laws, W = diag(link_weight) for the scaled ones)
    tau3 x3bar' = x3* - x3bar,   z3 = q2 - x3bar                                        (37)
    x4* = -(3/2 + c3) z3 + x3bar'                                                       (45), -rho1/tau3 = x3bar'
    tau4 x4bar' = x4* - x4bar,   z4 = q2' - x4bar                                       (37)
    omega2 = |q1 - q2|^2 / (2 eps1) + phi2(q2, q2') / (2 eps2)                          (51)
    u = -(1/2 + 1/(eps3 tau4^2) + c4 + omega2 theta-hat) z4   [+ b2 x4bar' with the x4bar' feed-forward]
    theta-hat' = gamma (omega1 |z2|^2 + omega2 |z4|^2) - sigma theta-hat                (54)

phi0, phi1, phi2 are the family a + b |q|^2 + s |sin q|^2 + c |q'|^2 + e |q'|^4 of :mod:`fjr_mujoco.bounds`,
evaluated here from their coefficients. The filters start per eq. (37): x3bar(0) = x3*(0), then x4bar(0) =
x4*(0) (so x3bar'(0) = 0). The state is s = (q1, q1', q2, q2', x3bar, x4bar, theta-hat), 6 n + 1 numbers,
integrated by :func:`scipy.integrate.solve_ivp` (DOP853, rtol 1e-10 unless told).

What it is for: the MuJoCo loop (semi-implicit Euler, the controller sampled with a zero-order hold) must
converge to this solution, roughly first order in dt, as the step (and with it the control period) shrinks
(tests/test_ode_arm.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import solve_ivp

from fjr_mujoco.errors import ConfigError

GAIN_NAMES = ("c1", "c2", "c3", "c4", "delta1", "delta2", "tau3", "tau4", "eps1", "eps2", "eps3", "sigma", "gamma",
              "theta_hat0")
LAWS = {"printed": (0.0, False), "feedforward": (1.0, False), "scaled": (0.0, True),
        "feedforward_scaled": (1.0, True)}  # law -> (ff, scaled)
PHI_KEYS = ("const", "q2", "sin2", "v2", "v4")


def phi(coef: dict, q: np.ndarray, v: np.ndarray) -> float:
    """a + b |q|^2 + s |sin q|^2 + c |v|^2 + e |v|^4 for coef = {const: a, q2: b, sin2: s, v2: c, v4: e}."""
    vv = float(v @ v)
    s = np.sin(q)
    return (coef.get("const", 0.0) + coef.get("q2", 0.0) * float(q @ q) + coef.get("sin2", 0.0) * float(s @ s)
            + coef.get("v2", 0.0) * vv + coef.get("v4", 0.0) * vv * vv)


@dataclass(frozen=True)
class ArmLoop:
    """One closed loop: the plant ``robot`` (a RobotModel), the law's ``gains`` (name -> value, :data:`GAIN_NAMES`),
    the bounds' coefficients ``phi0``, ``phi1``, ``phi2`` (dicts of :data:`PHI_KEYS`), the first virtual control
    ``law`` (:data:`LAWS`) with ``link_weight`` (scalar or (n,) [s^2], the scaled laws), ``x4bar_feedforward``
    (None or b2 [kg m^2]), ``theta_bounds`` (None or (lo, hi): theta-hat' set to 0 where it would leave), and the
    ``reference`` t -> (qd (n,), qd' (n,)) [rad, rad/s]."""

    robot: object
    gains: tuple[tuple[str, float], ...]
    phi0: dict
    phi1: dict
    phi2: dict
    reference: Callable[[float], tuple[np.ndarray, np.ndarray]]
    law: str = "feedforward_scaled"
    link_weight: float | tuple[float, ...] | None = None
    x4bar_feedforward: float | None = None
    theta_bounds: tuple[float, float] | None = None

    def __post_init__(self):
        g = dict(self.gains)
        missing = [k for k in GAIN_NAMES if k not in g]
        if missing:
            raise ConfigError(f"ArmLoop: gains lack {', '.join(missing)}")
        if self.law not in LAWS:
            raise ConfigError(f"ArmLoop: law '{self.law}' is unknown; choose one of {', '.join(LAWS)}")
        if LAWS[self.law][1] and self.link_weight is None:
            raise ConfigError(f"ArmLoop: law '{self.law}' needs a link_weight")

    @property
    def g(self) -> dict[str, float]:
        return dict(self.gains)

    def with_gains(self, **kw: float) -> ArmLoop:
        """The same loop with some gains changed (e.g. a mutated law for a test)."""
        return replace(self, gains=tuple(sorted({**self.g, **kw}.items())))


def from_plan(plan) -> ArmLoop:
    """The :class:`ArmLoop` of a DSC run planned by :func:`fjr_mujoco.run.plan_run`: its nominal robot, gains,
    bounds (polynomial coefficients), law options and reference (the run's reference object, an input as the
    bounds are)."""
    from dataclasses import asdict
    if plan.dsc_options is None:
        raise ConfigError(f"ode_arm: controller '{plan.spec.controller}' is not the DSC")
    opt = plan.dsc_options
    if opt.filter_init != "eq37":
        raise ConfigError("ode_arm: only the eq. (37) filter start is written here")
    desc = plan.bounds.description
    try:
        coefs = [dict(desc[k]) for k in ("phi0", "phi1", "phi2")]
    except (KeyError, TypeError):
        raise ConfigError("ode_arm: the run's bounds are not of the polynomial family (no coefficients)") from None
    w = opt.link_weight
    ref = plan.reference

    def reference(t: float):
        r = ref(t)
        return np.asarray(r.qd, float), np.asarray(r.dqd, float)

    return ArmLoop(robot=plan.robot, gains=tuple(sorted(asdict(plan.gains).items())), phi0=coefs[0],
                   phi1=coefs[1], phi2=coefs[2], reference=reference, law=opt.law,
                   link_weight=tuple(w) if isinstance(w, (tuple, list)) else w,
                   x4bar_feedforward=opt.x4bar_feedforward, theta_bounds=opt.theta_bounds)


class _Plant:
    """Spong's reduced model of ``robot``: Pinocchio ABA on the link side, K, J, B, D1 from the MjModel."""

    def __init__(self, robot):
        import pinocchio as pin

        from fjr_mujoco.dynamics import build_link_model
        m = robot.model
        self.pin = pin
        self.model, self.perm = build_link_model(robot)
        self.data = self.model.createData()
        self.n = robot.n
        self.K = np.asarray(robot.stiffness, float)
        self.J = np.asarray(robot.rotor_inertia, float)
        self.B = np.asarray(robot.motor_damping, float)
        self.D1 = np.asarray(m.dof_damping[robot.link_dof], float)
        if np.any(m.dof_armature[robot.link_dof] != 0) or np.any(m.dof_frictionloss[robot.link_dof] != 0) or \
                np.any(m.dof_frictionloss[robot.rotor_dof] != 0):
            raise ConfigError(f"{robot.source}: ode_arm models viscous damping only (link armature and friction "
                              "loss must be 0)")

    def link_acc(self, q1, v1, tau):
        qp, vp, tp = (np.empty(self.n) for _ in range(3))
        qp[self.perm], vp[self.perm], tp[self.perm] = q1, v1, tau
        a = self.pin.aba(self.model, self.data, qp, vp, tp)
        return np.asarray(a)[self.perm]


def _make_law(loop: ArmLoop):
    """law(t, s) -> (u, x3bar', x4bar', theta-hat', x3*, x4*) at state s (6n + 1,)."""
    g = loop.g
    n = loop.robot.n
    c1, c2, c3, c4 = g["c1"], g["c2"], g["c3"], g["c4"]
    delta1, tau3, tau4, eps1, eps2, gamma, sigma = (g[k] for k in ("delta1", "tau3", "tau4", "eps1", "eps2",
                                                                    "gamma", "sigma"))
    ff, scaled = LAWS[loop.law]
    W = np.broadcast_to(np.asarray(loop.link_weight if scaled else 1.0, float), (n,))
    k_omega1 = 1 / (2 * g["delta2"]) + c1 + (c1 + 1) ** 4 / 2 + 2
    k_u = 0.5 + 1 / (g["eps3"] * tau4**2) + c4
    b2 = loop.x4bar_feedforward
    lo, hi = loop.theta_bounds if loop.theta_bounds is not None else (-np.inf, np.inf)

    def law(t, s):
        q1, v1, q2, v2, x3b, x4b = (s[i * n:(i + 1) * n] for i in range(6))
        th = s[6 * n]
        qd, dqd = loop.reference(t)
        z1 = q1 - qd
        z2 = (v1 - dqd) + (c1 + 1) * z1
        omega1 = (phi(loop.phi0, q1, v1) + phi(loop.phi1, q1, v1)) / delta1 + k_omega1
        x3s = ff * q1 - W * (c2 + 0.5 + omega1 * th) * z2
        dx3b = (x3s - x3b) / tau3
        z3 = q2 - x3b
        x4s = -(1.5 + c3) * z3 + dx3b
        dx4b = (x4s - x4b) / tau4
        z4 = v2 - x4b
        e = q1 - q2
        omega2 = float(e @ e) / (2 * eps1) + phi(loop.phi2, q2, v2) / (2 * eps2)
        u = -(k_u + omega2 * th) * z4
        if b2 is not None:
            u = u + b2 * dx4b
        dth = gamma * (omega1 * float(z2 @ z2) + omega2 * float(z4 @ z4)) - sigma * th
        if (th >= hi and dth > 0) or (th <= lo and dth < 0):
            dth = 0.0
        return u, dx3b, dx4b, dth, x3s, x4s

    return law


def initial_vector(loop: ArmLoop, x0) -> np.ndarray:
    """s(0) (6n + 1,) from the plant state x0 = (q1, q1', q2, q2') (each (n,)) and the eq. (37) filter start."""
    n = loop.robot.n
    parts = [np.asarray(x, float).reshape(n) for x in x0]
    s = np.concatenate([*parts, np.zeros(2 * n), [loop.g["theta_hat0"]]])
    law = _make_law(loop)
    s[4 * n:5 * n] = law(0.0, s)[4]  # x3bar(0) = x3*(0)
    s[5 * n:6 * n] = law(0.0, s)[5]  # then x3bar'(0) = 0 and x4bar(0) = x4*(0)
    return s


@dataclass(frozen=True)
class ArmRun:
    """t (N,) [s]; s (N, 6n + 1) states; u (N, n) [N m]; message from solve_ivp; n joints."""

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    n: int
    message: str

    @property
    def q1(self) -> np.ndarray:
        return self.s[:, :self.n]

    @property
    def q2(self) -> np.ndarray:
        return self.s[:, 2 * self.n:3 * self.n]

    @property
    def theta_hat(self) -> np.ndarray:
        return self.s[:, 6 * self.n]


def integrate(loop: ArmLoop, x0, t_eval: np.ndarray, *, rtol: float = 1e-10, atol: float = 1e-12,
              method: str = "DOP853") -> ArmRun:
    """Integrate the closed loop from the plant state ``x0`` = (q1, q1', q2, q2') at t = 0 over [0, t_eval[-1]],
    reported at ``t_eval`` [s]. Raises ConfigError when the integrator cannot reach the end (a finite escape)."""
    t_eval = np.asarray(t_eval, float)
    if t_eval.size < 2 or t_eval[0] != 0.0 or np.any(np.diff(t_eval) <= 0):
        raise ConfigError("ode_arm: t_eval must start at 0 and increase")
    plant = _Plant(loop.robot)
    law = _make_law(loop)
    n = loop.robot.n
    K, J, B, D1 = plant.K, plant.J, plant.B, plant.D1

    def rhs(t, s):
        q1, v1, q2, v2 = (s[i * n:(i + 1) * n] for i in range(4))
        u, dx3b, dx4b, dth, _, _ = law(t, s)
        spring = K * (q2 - q1)
        a1 = plant.link_acc(q1, v1, spring - D1 * v1)
        a2 = (u - B * v2 - spring) / J
        return np.concatenate([v1, a1, v2, a2, dx3b, dx4b, [dth]])

    sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), initial_vector(loop, x0), method=method, t_eval=t_eval,
                    rtol=rtol, atol=atol)
    if sol.status != 0:
        raise ConfigError(f"ode_arm: the integration stopped at t = {sol.t[-1]:.4g} s ({sol.message})")
    s = sol.y.T
    u = np.array([law(t, x)[0] for t, x in zip(sol.t, s, strict=True)])
    return ArmRun(sol.t, s, u, n, str(sol.message))


__all__ = ["GAIN_NAMES", "LAWS", "ArmLoop", "ArmRun", "from_plan", "initial_vector", "integrate", "phi"]
