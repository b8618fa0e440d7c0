"""Singular-perturbation composite control (Spong 1987): rigid computed torque plus fast damping of the spring.

M. W. Spong, "Modeling and control of elastic joint robots", ASME J. Dyn. Sys. Meas. Control 109, 310-319,
1987 (also Spong, Khorasani and Kokotovic, IEEE J. Robotics and Automation 3(4), 1987, "An integral manifold
approach to the feedback control of flexible joint robots"). Writing K = K0 / eps^2 and z = K (q2 - q1), the
reduced model is singularly perturbed; as eps -> 0 (infinitely stiff joints, q2 -> q1) the slow model is the
rigid robot with the rotor inertia added to the links:

    (M(q1) + J) q1'' + C(q1, q1') q1' + h(q1) + (D1 + Bm) q1' = u_s

and the composite control is u = u_s + u_f with

    u_s = (M(q1) + J) (qd'' - Kd e' - Kp e) + C(q1, q1') q1' + h(q1) + (D1 + Bm) q1'     (computed torque)
    u_f = Kv (q1' - q2')                                                                 (fast damping)

e = q1 - qd. u_f vanishes on the slow manifold (q2' = q1') and damps the fast spring oscillation (the boundary
layer J eps^2 z'' = ... - Kv eps z'/K0 ...); Spong shows the tracking error is O(eps), i.e. it shrinks as the
stiffness grows (tests/test_baselines.py checks the direction). The O(eps^2) integral-manifold corrections of
Spong, Khorasani and Kokotovic are not included (the first-order composite law only). Model-based: M, C, h, J,
Bm, D1 are the nominal model's; K is used only to scale the default gains.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nominal import NominalModel, check_gains, home, per_joint, rounded
from fjr_mujoco.reference import RefSample


@dataclass(frozen=True)
class CompositeGains:
    """Slow loop: kp [1/s^2], kd [1/s] (per joint or one number); fast damping kv [N m s/rad] (per joint)."""

    rule_reads = "M_ii(q) at home, K, J"  # what ``for_robot`` (the stated default gains) reads of the model

    kp: float | tuple[float, ...] = 1.0
    kd: float | tuple[float, ...] = 2.0
    kv: float | tuple[float, ...] = 1.0

    def __post_init__(self):
        check_gains(self)

    @classmethod
    def for_robot(cls, robot, *, slow_ratio: float = 0.1, zeta_fast: float = 1.0) -> CompositeGains:
        """Slow loop critically damped at omega_c = slow_ratio min_i omega_i (kp = omega_c^2, kd = 2 omega_c),
        omega_i = sqrt(K_i (1/J_i + 1/M_ii(home))) the spring modes: the slow design stays well below the fast
        modes, as the two-time-scale argument requires. Fast damping kv_i = 2 zeta_fast sqrt(K_i J_i M_ii /
        (J_i + M_ii)): damping ratio zeta_fast of joint i's spring mode (rotor and link inertia in series).
        Defaults (slow_ratio, zeta_fast) = (0.1, 1.0): of the pairs tried on panda_flex (standard sinusoid, up
        to 1 s) -- (0.2, 0.7), (0.2, 1.0), (0.15, 0.7), (0.2, 1.5), (0.1, 0.7), (0.1, 1.0) -- only this one
        decays; the others grow (at 0.2/0.7 |u| passes 1e8 N m at 0.47 s; (0.1, 0.7) grows alike at
        dt = 2.5e-5 and 1.25e-5 s, so a property of the continuous loop, not of the sampling): the two time
        scales are not separated enough there. docs/theory/baselines.md gives the numbers."""
        nominal = NominalModel(robot)
        I = np.diag(nominal.dyn.M(home(robot)))
        wc = slow_ratio * float(np.min(nominal.spring_modes(home(robot))))
        mu = nominal.J * I / (nominal.J + I)
        return cls(kp=float(f"{wc**2:.6g}"), kd=float(f"{2 * wc:.6g}"),
                   kv=rounded(2 * zeta_fast * np.sqrt(nominal.K * mu)))


class CompositeController(Controller):
    """u = (M + J)(qd'' - kd e' - kp e) + C q1' + h + (D1 + Bm) q1' + kv (q1' - q2'). No internal states."""

    name = "composite"
    description = "singular-perturbation composite control"
    source = "Spong 1987"
    model_reads = "M(q), C(q, q') q', h(q) (one RNEA), J, Bm, D1"

    def __init__(self, nominal: NominalModel, gains: CompositeGains):
        super().__init__(nominal.n)
        self.nominal = nominal
        self.gains = gains
        self.kp = per_joint("CompositeGains", "kp", gains.kp, self.n)
        self.kd = per_joint("CompositeGains", "kd", gains.kd, self.n)
        self.kv = per_joint("CompositeGains", "kv", gains.kv, self.n)

    @classmethod
    def from_robot(cls, robot, gains: CompositeGains | None = None) -> CompositeController:
        """Nominal model (Pinocchio link side + drive constants) from ``robot``; gains default ``for_robot``."""
        return cls(NominalModel(robot), gains if gains is not None else CompositeGains.for_robot(robot))

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        pass

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        nm = self.nominal
        q, v = meas.q1, meas.dq1
        e, de = q - ref.qd, v - ref.dqd
        acc = ref.ddqd - self.kd * de - self.kp * e
        u_s = nm.dyn.inverse_dynamics(q, v, acc) + nm.J * acc + (nm.D1 + nm.Bm) * v  # M acc + C v + h: one RNEA
        u_f = self.kv * (v - meas.dq2)
        return ControlOutput(u_s + u_f, {"z1": e, "u_slow": u_s, "u_fast": u_f})

    def advance(self, dt: float) -> None:
        pass

    def describe(self) -> dict:
        return {"name": self.name, "source": self.source, "gains": asdict(self.gains), **self.nominal.describe()}
