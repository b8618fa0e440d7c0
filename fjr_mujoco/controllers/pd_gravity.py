"""Motor-side PD with gravity compensation and spring pre-deflection (Tomei 1991), a model-based regulator.

P. Tomei, "A simple PD controller for robots with elastic joints", IEEE Trans. Automatic Control 36(10),
1208-1213, 1991. For a set point qd, with the nominal gravity h and stiffness K:

    q2d = qd + K^-1 h(qd)                       (rotor angle that holds the link at qd: the pre-deflection)
    u   = Kp (q2d - q2) - Kd q2' + h(qd)

The closed loop has the equilibrium q1 = qd, q2 = q2d for any Kp, Kd > 0 (at rest: K (q2d - qd) = h(qd) and
Kp (q2d - q2d) + h(qd) = K (q2d - qd)). Tomei's Lyapunov function
V = 1/2 q1'^T M q1' + 1/2 q2'^T J q2' + 1/2 (q1 - q2)^T K (q1 - q2) + 1/2 (q2d - q2)^T Kp (q2d - q2) + U(q1)
- h(qd)^T q2 + const makes it globally asymptotically stable when the smallest eigenvalue of
[[K, -K], [-K, K + Kp]] exceeds alpha = max_q ||dh/dq||; ``describe()`` reports that margin (estimated on
sampled configurations) but the law does not need it. With a time-varying qd(t) the same law is used with
qd = qd(t) (a set point that moves; no feed-forward): a regulator, not a tracking law.

Only q2, q2' and the reference enter (the link encoders are not used). Model-based: h and K are the nominal
model's, kept when the plant is perturbed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nominal import NominalModel, best_motor_damping, check_gains, home, per_joint, rounded
from fjr_mujoco.reference import RefSample


@dataclass(frozen=True)
class PDGravityGains:
    """kp [N m/rad], kd [N m s/rad]: one number for every joint or one per joint, each > 0."""

    rule_reads = "M_ii(q) at home, K, J, Bm, D1"  # what ``for_robot`` (the stated default gains) reads of the model

    kp: float | tuple[float, ...] = 10.0
    kd: float | tuple[float, ...] = 5.0

    def __post_init__(self):
        check_gains(self)

    @classmethod
    def for_robot(cls, robot, *, kp_ratio: float = 1.0) -> PDGravityGains:
        """Gains scaled to the drive: kp_i = kp_ratio K_i (default 1: the motor loop as stiff as the spring, so
        the link's static stiffness is K kp/(K + kp) = K/2), and kd_i the motor damping that maximises the
        decay rate of joint i's linearised loop (link inertia M_ii at the 'home' keyframe or q = 0, rotor J_i,
        spring K_i, the model's motor and link damping; gravity stiffness neglected):
        :func:`fjr_mujoco.controllers.nominal.best_motor_damping`."""
        K, J = robot.stiffness, robot.rotor_inertia
        nominal = NominalModel(robot)
        I = np.diag(nominal.dyn.M(home(robot)))
        kp = kp_ratio * K
        kd = [best_motor_damping(I[i], K[i], J[i], nominal.Bm[i], nominal.D1[i], kp[i])[0] for i in range(robot.n)]
        return cls(kp=rounded(kp), kd=rounded(np.maximum(kd, 1e-9 * np.sqrt(kp * J))))


def tomei_margin(nominal: NominalModel, kp: np.ndarray, robot=None, *, n_samples: int = 64,
                 seed: int = 0) -> dict:
    """lambda_min([[K, -K], [-K, K + Kp]]) and alpha = max ||dh/dq||_2 over sampled configurations (about
    'home', +-pi, seeded); Tomei's sufficient condition for global stability is lambda_min > alpha."""
    n = nominal.n
    K = np.diag(nominal.K)
    A = np.block([[K, -K], [-K, K + np.diag(kp)]])
    lam = float(np.linalg.eigvalsh(A)[0])
    rng = np.random.default_rng(seed)
    centre = home(robot) if robot is not None else np.zeros(n)
    alpha = max(float(np.linalg.norm(nominal.dyn.gravity_derivative(centre + rng.uniform(-np.pi, np.pi, n)), 2))
                for _ in range(n_samples))
    return {"lambda_min": lam, "alpha_sampled": alpha, "global_condition_met": bool(lam > alpha)}


class PDGravityController(Controller):
    """u = Kp (qd + K^-1 h(qd) - q2) - Kd q2' + h(qd). No internal states."""

    name = "pd_gravity"
    description = "motor-side PD with gravity compensation"
    source = "Tomei 1991"
    model_reads = "h(q) at q_d (gravity), K"

    def __init__(self, nominal: NominalModel, gains: PDGravityGains, *, margin: dict | None = None):
        super().__init__(nominal.n)
        self.nominal = nominal
        self.gains = gains
        self.kp = per_joint("PDGravityGains", "kp", gains.kp, self.n)
        self.kd = per_joint("PDGravityGains", "kd", gains.kd, self.n)
        self.margin = margin

    @classmethod
    def from_robot(cls, robot, gains: PDGravityGains | None = None) -> PDGravityController:
        """Nominal model from ``robot`` (Pinocchio link side, drive constants), gains default ``for_robot``."""
        gains = gains if gains is not None else PDGravityGains.for_robot(robot)
        nominal = NominalModel(robot)
        c = cls(nominal, gains)
        c.margin = tomei_margin(nominal, c.kp, robot)
        return c

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        pass

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        g = self.nominal.dyn.h(ref.qd)
        q2d = ref.qd + g / self.nominal.K
        u = self.kp * (q2d - meas.q2) - self.kd * meas.dq2 + g
        return ControlOutput(u, {"z1": meas.q1 - ref.qd, "q2d": q2d})

    def advance(self, dt: float) -> None:
        pass

    def describe(self) -> dict:
        return {"name": self.name, "source": self.source, "gains": asdict(self.gains),
                **self.nominal.describe(), "tomei_margin": self.margin}
