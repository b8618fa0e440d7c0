"""Motor PD with joint-torque feedback and gravity compensation (Albu-Schaeffer, Ott and Hirzinger 2007).

A. Albu-Schaeffer, C. Ott and G. Hirzinger, "A unified passivity-based control framework for position, torque
and impedance control of flexible joint robots", Int. J. Robotics Research 26(1), 23-39, 2007: the joint-level
controller of the DLR light-weight robot (and, in the same form, of torque-sensing arms such as the Franka).
The measured joint torque tau_J = K (q2 - q1) is fed back to shape the rotor inertia from J to J_theta < J:

    u = J J_theta^-1 u_theta + (I - J J_theta^-1) tau_J          (torque feedback, gain kt = J/J_theta - 1)
    u_theta = Kp (q2d - q2) - Kd q2' + h(qd),   q2d = qd + K^-1 h(qd)   (motor PD, gravity + pre-deflection)

which leaves  J_theta q2'' + (J_theta/J) Bm q2' + tau_J = u_theta  on the motor side. The torque-derivative
term D K^-1 tau_J' of the paper's torque controller is not included (D = 0). Passivity: with a constant qd the
storage function

    V = 1/2 q1'^T M q1' + 1/2 q2'^T J_theta q2' + 1/2 (q2 - q1)^T K (q2 - q1) + 1/2 (q2d - q2)^T Kp (q2d - q2)
        + U(q1) - h(qd)^T q2                                      (U: gravity potential, dU/dq1 = h)

has V' = -q1'^T D1 q1' - q2'^T (Kd + (J_theta/J) Bm) q2' <= 0 (docs/theory/baselines.md; tests/test_baselines.py
checks the balance on a free-motion run). The joint torque is *not* read from a torque sensor here: the
testbed's sensors are the two encoders, so tau_J = K_nominal (q2 - q1) (deflection-based torque sensing, as
series-elastic drives do). Under a perturbed stiffness this measurement is mis-scaled by K_nominal / K_plant,
and the inertia shaping and the storage balance above no longer hold exactly. Model-based: h, K, J nominal.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nominal import NominalModel, best_motor_damping, check_gains, home, per_joint, rounded
from fjr_mujoco.reference import RefSample


@dataclass(frozen=True)
class TorquePDGains:
    """kp [N m/rad], kd [N m s/rad], kt = J/J_theta - 1 [-] (torque feedback gain): per joint or one number."""

    rule_reads = "M_ii(q) at home, K, J, Bm, D1"  # what ``for_robot`` (the stated default gains) reads of the model

    kp: float | tuple[float, ...] = 10.0
    kd: float | tuple[float, ...] = 5.0
    kt: float | tuple[float, ...] = 2.0

    def __post_init__(self):
        check_gains(self)

    @classmethod
    def for_robot(cls, robot, *, kp_ratio: float = 1.0, kt: float = 2.0) -> TorquePDGains:
        """kt = 2 (rotor inertia shaped to J_theta = J/3, a moderate reduction); kp_i = kp_ratio K_i; kd_i the
        motor damping that maximises the decay rate of joint i's linearised loop with the shaped rotor
        J_theta,i and damping (J_theta/J) Bm (:func:`fjr_mujoco.controllers.nominal.best_motor_damping`, link
        inertia M_ii at 'home' or q = 0)."""
        nominal = NominalModel(robot)
        I = np.diag(nominal.dyn.M(home(robot)))
        jt = nominal.J / (1 + kt)
        kp = kp_ratio * nominal.K
        kd = [best_motor_damping(I[i], nominal.K[i], jt[i], nominal.Bm[i] / (1 + kt), nominal.D1[i], kp[i])[0]
              for i in range(robot.n)]
        return cls(kp=rounded(kp), kd=rounded(np.maximum(kd, 1e-9 * np.sqrt(kp * jt))), kt=float(kt))


class TorquePDController(Controller):
    """Joint-torque-feedback PD of the DLR light-weight robot on the nominal model. No internal states."""

    name = "torque_pd"
    description = "motor PD with joint-torque feedback and gravity compensation"
    source = "Albu-Schaeffer, Ott and Hirzinger 2007"
    model_reads = "h(q) at q_d (gravity), K (joint torque from the deflection)"

    def __init__(self, nominal: NominalModel, gains: TorquePDGains):
        super().__init__(nominal.n)
        self.nominal = nominal
        self.gains = gains
        self.kp = per_joint("TorquePDGains", "kp", gains.kp, self.n)
        self.kd = per_joint("TorquePDGains", "kd", gains.kd, self.n)
        self.kt = per_joint("TorquePDGains", "kt", gains.kt, self.n)

    @classmethod
    def from_robot(cls, robot, gains: TorquePDGains | None = None) -> TorquePDController:
        """Nominal model (Pinocchio link side + drive constants) from ``robot``; gains default ``for_robot``."""
        return cls(NominalModel(robot), gains if gains is not None else TorquePDGains.for_robot(robot))

    @property
    def shaped_rotor_inertia(self) -> np.ndarray:
        """(n,) J_theta = J / (1 + kt) [kg m^2]."""
        return self.nominal.J / (1 + self.kt)

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        pass

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        nm = self.nominal
        g = nm.dyn.h(ref.qd)
        q2d = ref.qd + g / nm.K
        tau_j = nm.K * (meas.q2 - meas.q1)  # deflection-based joint torque "measurement"
        u_theta = self.kp * (q2d - meas.q2) - self.kd * meas.dq2 + g
        u = (1 + self.kt) * u_theta - self.kt * tau_j
        return ControlOutput(u, {"z1": meas.q1 - ref.qd, "tau_J": tau_j, "u_theta": u_theta})

    def advance(self, dt: float) -> None:
        pass

    def storage(self, q1, dq1, q2, dq2, qd) -> float:
        """The storage function V of the module docstring [J] at one state (each (n,)) for a constant qd."""
        nm = self.nominal
        g = nm.dyn.h(qd)
        q2d = qd + g / nm.K
        d = q2 - q1
        return float(0.5 * dq1 @ nm.dyn.M(q1) @ dq1 + 0.5 * dq2 @ (self.shaped_rotor_inertia * dq2)
                     + 0.5 * d @ (nm.K * d) + 0.5 * (q2d - q2) @ (self.kp * (q2d - q2))
                     + nm.dyn.potential_energy(q1) - g @ q2)

    def dissipation(self, dq1, dq2) -> float:
        """-V' [W] at one state: q1'^T D1 q1' + q2'^T (Kd + (J_theta/J) Bm) q2'."""
        nm = self.nominal
        return float(dq1 @ (nm.D1 * dq1) + dq2 @ ((self.kd + nm.Bm / (1 + self.kt)) * dq2))

    def describe(self) -> dict:
        return {"name": self.name, "source": self.source,
                "joint_torque": "tau_J = K_nominal (q2 - q1) from the encoders (deflection-based sensing)",
                "gains": asdict(self.gains), **self.nominal.describe()}
