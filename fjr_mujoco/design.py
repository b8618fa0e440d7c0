"""Automatic design of the constants of Assumption 2 and the bounding functions of Assumption 3.

Assumption 2: m1 <= lambda(M(q1)) <= m2, b1 <= lambda(B) <= b2, k1 <= lambda(K) <= k2.
Assumption 3: |C q1' + h + K q1|^2 <= theta0 phi0(q1, q1'), |f1|^2 <= theta1 phi1(q1, q1'),
|f2|^2 <= theta2 phi2(q2, q2').

Everything is computed on samples of a *design box*: link angles in the joint range where ``jnt_limited``, else
[-pi, pi]; link rates |q1'_i| <= v_max; rotor angles in the same box and rotor rates |q2'_i| <= rotor_v_max.
M, C q1', h come from Pinocchio (:mod:`fjr_mujoco.dynamics`), K and B = diag(rotor inertia) from the model.

f1 and f2 are bounded componentwise from what the model says about the friction, plus optional extra bounds:
|f1_i| <= d_i |q1'_i| + c_i + s_i |q1_i - q1ref_i| + e1_i (link ``dof_damping`` d, ``frictionloss`` c,
``jnt_stiffness`` s, extra disturbance bound e1) and |f2_i| <= D_i |q2'_i| + C_i + e2_i (motor damping D, rotor
frictionloss C, extra e2). The squared norm of that componentwise bound is the left-hand side fitted.

The phi_i are in the :class:`fjr_mujoco.bounds.PolynomialBounds` family
phi = a + b |q|^2 + s |sin q|^2 + c |q'|^2 + e |q'|^4 (C q' is quadratic in q', h is bounded, K q is linear).
``method="lp"`` (default) fits the coefficients by a linear programme: minimise the mean relative excess
sum_s (theta phi(x_s) - g(x_s)) / (g(x_s) + eps) subject to theta phi(x_s) >= g(x_s) on every sample and
coefficients >= 0; this is tight on the box, and certified on the box only (e.g. the |q'|^4 coefficient may come
out 0 when |q'|^2 covers C q' up to v_max; states outside the box are not covered).
``method="split"`` uses the structural bound
|C q' + h + K q|^2 <= 3 (max|C(q,u)u|^2 |q'|^4 + max|h|^2 + k2^2 |q|^2) (valid for all q' and, for revolute
joints, all q; looser). The scale is split as theta_i * phi_i with the largest phi_i coefficient equal to 1.

``spring_mode_sq`` = (1 + margin)/(1 - margin) max_s lambda_max(M(q_s)^-1 K) on the link samples: the square of
the fastest spring mode with the link-side inertia (<= k2/m1), used by :mod:`fjr_mujoco.tuning`.
``q_range``: restricts the angle box to a workspace (the default is the whole joint range).

Margins: the fitted theta_i and m2, k2, b2 are multiplied by (1 + margin), m1, k1, b1 by (1 - margin); the
margin covers both sampling (the box is sampled, not enumerated) and plant uncertainty. :func:`check_bounds`
evaluates the worst ratio lhs / rhs of every inequality for any (e.g. a perturbed) plant, on samples or states.

The paper's theta (text after eq. 8, OCR read as):
    a = m2 / k1^2,  theta = k2^2 / (a^2 m1^2) * max{theta0, theta1, m1^2, k2^2, a^2 m1^2, a m1^2 / k2,
                                                   theta2 a^2 m1^2 / k2^2}.
Checked against the derivation: each entry of the max reproduces one Young's-inequality step (eq. 102:
theta0, theta1; eq. 107: m1^2 -> k2^2/a^2; eq. 112: a m1^2/k2 -> k2/a and m1^2 -> k2^2/a^2; eq. 122: k2^2 ->
k2^4/(a^2 m1^2); eq. 189: a^2 m1^2 -> k2^2; eq. 194: theta2). But eq. (144),
(1/a) z2' K M^-1 K x3* <= -(c2 + 1/2 + omega1 theta-hat)|z2|^2, needs (1/a) lambda_min(K M^-1 K) >= 1, i.e.
a <= k1^2 / m2, while the printed a = m2 / k1^2 satisfies that only when m2 <= k1^2. We report the printed
theta (``theta``, a = m2/k1^2) and the one with the largest admissible a = k1^2/m2 (``theta_consistent``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fjr_mujoco.bounds import BoundingFunctions, PolynomialBounds, polynomial_bounds
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.robot import RobotModel

if TYPE_CHECKING:  # imported where used: a memoized design (fjr_mujoco.memo) needs no Pinocchio
    from fjr_mujoco.dynamics import LinkDynamics

METHODS = ("lp", "split")
PHI_TERMS = ("const", "q2", "sin2", "v2", "v4")


@dataclass(frozen=True)
class DesignBox:
    """Sampled region: q in [q_lo, q_hi] (n,) [rad], |q1'| <= v_max, |q2'| <= rotor_v_max (n,) [rad/s]."""

    q_lo: tuple[float, ...]
    q_hi: tuple[float, ...]
    v_max: tuple[float, ...]
    rotor_v_max: tuple[float, ...]

    def contains(self, q: np.ndarray, v: np.ndarray, *, rotor: bool = False, tol: float = 1e-9) -> np.ndarray:
        """(N,) bool: rows of q, v (N, n) inside the box."""
        q, v = np.atleast_2d(q), np.atleast_2d(v)
        vm = np.asarray(self.rotor_v_max if rotor else self.v_max)
        return (np.all(q >= np.asarray(self.q_lo) - tol, axis=1) & np.all(q <= np.asarray(self.q_hi) + tol, axis=1)
                & np.all(np.abs(v) <= vm + tol, axis=1))

    def sample(self, n_samples: int, rng: np.random.Generator, *, rotor: bool = False):
        """(q, v) each (N, n): half uniform (the first eighth of them at rest, the very first at q = 0 clipped to
        the box), a quarter with rates at box vertices, a quarter at full corners.

        The rest states matter: gravity makes |h(q)|^2 > 0 at v = 0 (and at q = 0 for an arm that starts
        horizontal), which the constant and sin^2 terms must cover; pure random sampling may miss them.
        """
        lo, hi = np.asarray(self.q_lo), np.asarray(self.q_hi)
        vm = np.asarray(self.rotor_v_max if rotor else self.v_max)
        n = lo.size
        q = rng.uniform(lo, hi, (n_samples, n))
        v = rng.uniform(-vm, vm, (n_samples, n))
        k1, k2 = n_samples // 2, (3 * n_samples) // 4
        v[k1:] = vm * rng.choice([-1.0, 1.0], (n_samples - k1, n))
        q[k2:] = np.where(rng.random((n_samples - k2, n)) < 0.5, lo, hi)
        v[: max(1, n_samples // 8)] = 0.0
        q[0] = np.clip(0.0, lo, hi)
        return q, v


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ConfigError(f"{name} must be finite and >= 0 (scalar or one per joint), got {x}")
    return a


def design_box(robot: RobotModel, *, v_max=3.0, rotor_v_max=None, q_range=None) -> DesignBox:
    """The design box; ``q_range`` = (lo, hi) [rad] (scalars or (n,) each) restricts the angles to a workspace
    (intersected with the joint range where ``jnt_limited``); None: the joint range, else [-pi, pi]."""
    m = robot.model
    lo, hi = np.full(robot.n, -np.pi), np.full(robot.n, np.pi)
    for i, d in enumerate(robot.link_dof):
        j = int(m.dof_jntid[d])
        if m.jnt_limited[j]:
            lo[i], hi[i] = m.jnt_range[j]
    if q_range is not None:
        try:
            rlo, rhi = (np.broadcast_to(np.asarray(x, dtype=float), (robot.n,)) for x in q_range)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"q_range must be (lo, hi), scalars or one per joint, got {q_range}") from e
        if not (np.all(np.isfinite(rlo)) and np.all(np.isfinite(rhi)) and np.all(rlo < rhi)):
            raise ConfigError(f"q_range must be finite with lo < hi, got {q_range}")
        lo, hi = np.maximum(lo, rlo), np.minimum(hi, rhi)
        if np.any(lo >= hi):
            raise ConfigError(f"q_range {q_range} does not intersect the joint ranges of {robot.source}")
    vm = _vec(v_max, robot.n, "v_max")
    rvm = vm if rotor_v_max is None else _vec(rotor_v_max, robot.n, "rotor_v_max")
    if np.any(vm <= 0) or np.any(rvm <= 0):
        raise ConfigError(f"v_max and rotor_v_max must be > 0 rad/s, got {v_max}, {rotor_v_max}")
    return DesignBox(tuple(lo), tuple(hi), tuple(vm), tuple(rvm))


def _features(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 5) values of the PolynomialBounds terms const, |q|^2, |sin q|^2, |v|^2, |v|^4."""
    vv = np.sum(v * v, axis=1)
    s = np.sin(q)
    return np.column_stack([np.ones(len(q)), np.sum(q * q, axis=1), np.sum(s * s, axis=1), vv, vv * vv])


def _poly(c: np.ndarray) -> PolynomialBounds:
    return PolynomialBounds(**{k: float(x) for k, x in zip(PHI_TERMS, c, strict=True)})


def _phi_values(p: PolynomialBounds, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return _features(q, v) @ np.array([getattr(p, k) for k in PHI_TERMS])


# ---- left-hand sides of Assumption 3 ----------------------------------------------------------------------
@dataclass(frozen=True)
class FrictionModel:
    """Componentwise friction bounds (n,) read from the model plus extra disturbance bounds e1, e2 [N m]."""

    link_damping: np.ndarray
    link_frictionloss: np.ndarray
    link_stiffness: np.ndarray
    link_springref: np.ndarray
    motor_damping: np.ndarray
    rotor_frictionloss: np.ndarray
    f1_extra: np.ndarray
    f2_extra: np.ndarray

    @classmethod
    def of(cls, robot: RobotModel, f1_extra=0.0, f2_extra=0.0) -> FrictionModel:
        m, n = robot.model, robot.n
        lj = m.dof_jntid[robot.link_dof]
        return cls(m.dof_damping[robot.link_dof].copy(), m.dof_frictionloss[robot.link_dof].copy(),
                   m.jnt_stiffness[lj].copy(), m.qpos_spring[robot.link_qpos].copy(),
                   m.dof_damping[robot.rotor_dof].copy(), m.dof_frictionloss[robot.rotor_dof].copy(),
                   _vec(f1_extra, n, "f1_extra"), _vec(f2_extra, n, "f2_extra"))

    def f1_sq(self, q1, dq1) -> np.ndarray:
        b = (self.link_damping * np.abs(dq1) + self.link_frictionloss
             + self.link_stiffness * np.abs(q1 - self.link_springref) + self.f1_extra)
        return np.sum(b * b, axis=-1)

    def f2_sq(self, q2, dq2) -> np.ndarray:
        b = self.motor_damping * np.abs(dq2) + self.rotor_frictionloss + self.f2_extra
        return np.sum(b * b, axis=-1)


def lhs_phi0(dyn: LinkDynamics, K: np.ndarray, q1: np.ndarray, dq1: np.ndarray) -> np.ndarray:
    """(N,) |C(q1, q1') q1' + h(q1) + K q1|^2 for rows of q1, dq1 (N, n)."""
    out = np.empty(len(q1))
    for s in range(len(q1)):
        r = dyn.bias(q1[s], dq1[s]) + K * q1[s]
        out[s] = r @ r
    return out


def _mass_eigs(dyn: LinkDynamics, q1: np.ndarray) -> np.ndarray:
    """(N, 2) min and max eigenvalue of M(q1) on rows of q1."""
    out = np.empty((len(q1), 2))
    for s in range(len(q1)):
        w = np.linalg.eigvalsh(dyn.M(q1[s]))
        out[s] = w[0], w[-1]
    return out


# ---- fitting -------------------------------------------------------------------------------------------
def fit_lp(F: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Coefficients c >= 0 (5,) with F c >= g on every row, minimising the mean relative excess."""
    from scipy.optimize import linprog  # here: a memoized design (fjr_mujoco.memo) never needs scipy.optimize

    if not np.any(g > 0):
        return np.zeros(F.shape[1])
    scale = np.max(np.abs(F), axis=0)
    scale[scale == 0] = 1.0
    Fs = F / scale
    gmax = float(np.max(g))
    w = 1.0 / (g + 1e-3 * gmax)
    res = linprog(c=(w @ Fs) / len(g), A_ub=-Fs, b_ub=-g / gmax, bounds=(0, None), method="highs")
    if res.status != 0:
        raise ConfigError(f"bound design: the linear programme failed ({res.message})")
    c = np.maximum(res.x, 0.0) * gmax / scale
    return c * float(np.max(g / np.maximum(F @ c, 1e-300)))  # touches: max ratio on the samples = 1


def _normalise(c: np.ndarray) -> tuple[float, PolynomialBounds]:
    top = float(np.max(c))
    return (0.0, _poly(np.zeros_like(c))) if top <= 0 else (top, _poly(c / top))


def paper_theta(m1: float, m2: float, k1: float, k2: float, theta0: float, theta1: float, theta2: float,
                *, a: float | None = None) -> tuple[float, float]:
    """(a, theta) of the text after eq. (8); ``a`` defaults to the printed m2 / k1^2."""
    a = m2 / k1**2 if a is None else a
    inner = max(theta0, theta1, m1**2, k2**2, a**2 * m1**2, a * m1**2 / k2, theta2 * a**2 * m1**2 / k2**2)
    return a, k2**2 / (a**2 * m1**2) * inner


@dataclass(frozen=True)
class BoundDesign:
    """Assumption 2 constants, Assumption 3 theta_i and phi_i, the paper's theta, settings and tightness.

    tightness[phi_i]: max over fresh validation samples (other seed, same box) of lhs / (theta_i phi_i) before
    the margin (1 = the fit touches; > 1 would be a sampling miss, covered by the margin). mean_ratio: the mean
    of that ratio (how much of the bound is used on average).
    """

    model_reads = "M(q), C(q, q') q', h(q), K, B, damping and friction over the design box"  # what the design reads

    source: str
    n: int
    m1: float
    m2: float
    k1: float
    k2: float
    b1: float
    b2: float
    theta0: float
    theta1: float
    theta2: float
    phi0: PolynomialBounds
    phi1: PolynomialBounds
    phi2: PolynomialBounds
    a: float
    theta: float
    a_consistent: float
    theta_consistent: float
    box: DesignBox
    friction: dict
    settings: dict
    tightness: dict = field(default_factory=dict)
    mean_ratio: dict = field(default_factory=dict)
    spring_mode_sq: float = float("nan")  # (1 + margin)/(1 - margin) max_s lambda_max(M(q_s)^-1 K) [1/s^2], <= k2/m1

    def bounding_functions(self) -> BoundingFunctions:
        return polynomial_bounds(self.phi0, self.phi1, self.phi2, source="fjr_mujoco.design",
                                 theta=[self.theta0, self.theta1, self.theta2])

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("source", "n", "m1", "m2", "k1", "k2", "b1", "b2", "theta0", "theta1",
                                            "theta2", "a", "theta", "a_consistent", "theta_consistent",
                                            "spring_mode_sq")}
        d.update(phi0=self.phi0.as_dict(), phi1=self.phi1.as_dict(), phi2=self.phi2.as_dict(),
                 box={k: list(v) for k, v in asdict(self.box).items()}, friction=self.friction,
                 settings=self.settings, tightness=self.tightness, mean_ratio=self.mean_ratio)
        return d

    def summary(self) -> str:
        """One line for reports."""
        b = self.box
        box = (f"q in [{min(b.q_lo):.3g}, {max(b.q_hi):.3g}] rad, |q1'| <= {max(b.v_max):g} rad/s, "
               f"|q2'| <= {max(b.rotor_v_max):g} rad/s")
        return (f"bounds designed on {self.settings['n_samples']} samples ({box}, method {self.settings['method']}, "
                f"margin {self.settings['margin']:g}): theta0 = {self.theta0:.4g}, theta1 = {self.theta1:.4g}, "
                f"theta2 = {self.theta2:.4g}, theta = {self.theta:.4g} (printed a), "
                f"{self.theta_consistent:.4g} (a = k1^2/m2)")


def design_bounds(robot: RobotModel, *, v_max=3.0, rotor_v_max=None, n_samples: int = 4000, seed: int = 0,
                  margin: float = 0.2, method: str = "lp", f1_extra=0.0, f2_extra=0.0,
                  q_range=None) -> BoundDesign:
    """Design Assumption 2-3 constants and phi_i for ``robot`` on its design box (see the module docstring).

    v_max, rotor_v_max: rate box [rad/s] (scalar or (n,)); q_range: workspace (lo, hi) [rad] of the angles (see
    :func:`design_box`; the bounds are certified on that box only); f1_extra, f2_extra: extra bounds on |f1_i|, |f2_i|
    [N m]; margin in [0, 1). Deterministic given ``seed``: the result is kept on disk (:func:`fjr_mujoco.memo.memo`,
    keyed by the compiled model, the arguments and the package's code), so a later process with the same model
    reads it instead of sampling again.
    """
    if method not in METHODS:
        raise ConfigError(f"bound design: method '{method}' is unknown; choose one of {METHODS}")
    if not (0.0 <= margin < 1.0):
        raise ConfigError(f"bound design: margin must be in [0, 1), got {margin}")
    if int(n_samples) != n_samples or n_samples < 16:
        raise ConfigError(f"bound design: n_samples must be an integer >= 16, got {n_samples}")
    box = design_box(robot, v_max=v_max, rotor_v_max=rotor_v_max, q_range=q_range)  # checks the box's arguments
    from fjr_mujoco.memo import memo, robot_ident
    ident = {"robot": robot_ident(robot), "box": [list(box.q_lo), list(box.q_hi), list(box.v_max),
                                                  list(box.rotor_v_max)], "n_samples": int(n_samples),
             "seed": int(seed), "margin": float(margin), "method": method, "q_range": q_range is not None,
             "f1_extra": np.asarray(f1_extra, dtype=float).tolist(),
             "f2_extra": np.asarray(f2_extra, dtype=float).tolist()}
    return memo("design", ident, lambda: _design_bounds(robot, box, n_samples, seed, margin, method, f1_extra,
                                                        f2_extra, q_range))


def _design_bounds(robot: RobotModel, box: DesignBox, n_samples, seed, margin, method, f1_extra, f2_extra,
                   q_range) -> BoundDesign:
    from fjr_mujoco.dynamics import LinkDynamics

    fr = FrictionModel.of(robot, f1_extra, f2_extra)
    dyn = LinkDynamics(robot)
    K = robot.stiffness
    B = robot.rotor_inertia
    rng = np.random.default_rng(seed)
    q1, dq1 = box.sample(n_samples, rng)
    q2, dq2 = box.sample(n_samples, rng, rotor=True)
    g0, g1, g2 = lhs_phi0(dyn, K, q1, dq1), fr.f1_sq(q1, dq1), fr.f2_sq(q2, dq2)
    F1, F2 = _features(q1, dq1), _features(q2, dq2)
    eig = _mass_eigs(dyn, q1)
    lam_kM = max(float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(dyn.M(q), np.diag(K)))))) for q in q1)

    if method == "lp":
        c0 = fit_lp(F1, g0)
    else:
        h_max = max(float(np.linalg.norm(dyn.h(q))) for q in q1)
        cc = 0.0
        for q, v in zip(q1, dq1, strict=True):
            vv = float(v @ v)
            if vv > 0:
                r = dyn.Cqdot(q, v)
                cc = max(cc, float(r @ r) / vv**2)
        c0 = 3.0 * np.array([h_max**2, float(np.max(K)) ** 2, 0.0, 0.0, cc])
    c1, c2 = fit_lp(F1, g1), fit_lp(F2, g2)
    (t0, p0), (t1, p1), (t2, p2) = _normalise(c0), _normalise(c1), _normalise(c2)

    # validation on fresh samples (seed + 1), before the margin
    vr = np.random.default_rng(seed + 1)
    vq1, vdq1 = box.sample(n_samples // 2, vr)
    vq2, vdq2 = box.sample(n_samples // 2, vr, rotor=True)
    tight, mean = {}, {}
    for nm, th, p, g, (q, v) in (("phi0", t0, p0, lhs_phi0(dyn, K, vq1, vdq1), (vq1, vdq1)),
                                 ("phi1", t1, p1, fr.f1_sq(vq1, vdq1), (vq1, vdq1)),
                                 ("phi2", t2, p2, fr.f2_sq(vq2, vdq2), (vq2, vdq2))):
        r = _ratio(g, th * _phi_values(p, q, v))
        tight[nm], mean[nm] = float(np.max(r)), float(np.mean(r))

    up, dn = 1.0 + margin, 1.0 - margin
    m1, m2 = dn * float(eig[:, 0].min()), up * float(eig[:, 1].max())
    k1, k2 = dn * float(K.min()), up * float(K.max())
    th0, th1, th2 = up * t0, up * t1, up * t2
    a, theta = paper_theta(m1, m2, k1, k2, th0, th1, th2)
    ac, theta_c = paper_theta(m1, m2, k1, k2, th0, th1, th2, a=k1**2 / m2)
    return BoundDesign(
        source=robot.source, n=robot.n, m1=m1, m2=m2, k1=k1, k2=k2, b1=dn * float(B.min()), b2=up * float(B.max()),
        theta0=th0, theta1=th1, theta2=th2, phi0=p0, phi1=p1, phi2=p2, a=a, theta=theta, a_consistent=ac,
        theta_consistent=theta_c, box=box,
        friction={k: np.asarray(v).tolist() for k, v in asdict(fr).items()},
        settings={"n_samples": int(n_samples), "seed": int(seed), "margin": float(margin), "method": method,
                  "v_max": list(box.v_max), "rotor_v_max": list(box.rotor_v_max),
                  "q_range": None if q_range is None else [list(box.q_lo), list(box.q_hi)]},
        tightness=tight, mean_ratio=mean, spring_mode_sq=up / dn * lam_kM)


def _ratio(lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """lhs / rhs with 0/0 = 0 and x/0 = inf for x > 0 (tiny lhs below 1e-24 counts as 0)."""
    lhs = np.where(lhs < 1e-24, 0.0, lhs)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(rhs > 0, lhs / np.where(rhs > 0, rhs, 1.0), np.where(lhs > 0, np.inf, 0.0))
    return r


def check_bounds(design: BoundDesign, robot: RobotModel, states=None, *, n_samples: int = 2000, seed: int = 1,
                 f1_extra=None, f2_extra=None, in_box_only: bool = True) -> dict:
    """Worst ratio lhs / rhs of every inequality of Assumptions 2-3 for ``robot`` (<= 1: the bound holds).

    states: None (fresh samples of the design box, ``seed``) or (q1, dq1, q2, dq2), each (N, n), e.g. a
    trajectory; with ``in_box_only`` only rows inside the design box count (link rows for phi0, phi1 and M,
    rotor rows for phi2). f1_extra/f2_extra: the disturbance bounds of the plant checked (default: the design's).
    Keys: phi0, phi1, phi2, m1 (= m1 / min eig M), m2 (= max eig M / m2), k1, k2, b1, b2 likewise, and the
    numbers of rows used (n_link, n_rotor).
    """
    box = design.box
    if states is None:
        rng = np.random.default_rng(seed)
        q1, dq1 = box.sample(n_samples, rng)
        q2, dq2 = box.sample(n_samples, rng, rotor=True)
    else:
        q1, dq1, q2, dq2 = (np.atleast_2d(np.asarray(x, dtype=float)) for x in states)
    if in_box_only:
        keep1, keep2 = box.contains(q1, dq1), box.contains(q2, dq2, rotor=True)
        q1, dq1, q2, dq2 = q1[keep1], dq1[keep1], q2[keep2], dq2[keep2]
    fr_d = design.friction
    fr = FrictionModel.of(robot, fr_d["f1_extra"] if f1_extra is None else f1_extra,
                          fr_d["f2_extra"] if f2_extra is None else f2_extra)
    from fjr_mujoco.dynamics import LinkDynamics

    dyn = LinkDynamics(robot)
    K, B = robot.stiffness, robot.rotor_inertia

    def worst(lhs, theta, p, q, v):
        return float(np.max(_ratio(lhs, theta * _phi_values(p, q, v)))) if len(lhs) else 0.0

    out = {"phi0": worst(lhs_phi0(dyn, K, q1, dq1), design.theta0, design.phi0, q1, dq1),
           "phi1": worst(fr.f1_sq(q1, dq1), design.theta1, design.phi1, q1, dq1),
           "phi2": worst(fr.f2_sq(q2, dq2), design.theta2, design.phi2, q2, dq2)}
    if len(q1):
        eig = _mass_eigs(dyn, q1)
        out["m1"], out["m2"] = design.m1 / float(eig[:, 0].min()), float(eig[:, 1].max()) / design.m2
    out.update(k1=design.k1 / float(K.min()), k2=float(K.max()) / design.k2, b1=design.b1 / float(B.min()),
               b2=float(B.max()) / design.b2, n_link=int(len(q1)), n_rotor=int(len(q2)))
    return out
