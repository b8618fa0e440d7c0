"""Rigid computed torque on the motor angles: the naive baseline that ignores the joint flexibility.

The textbook inverse-dynamics ("computed torque") controller of a rigid robot (M. W. Spong, S. Hutchinson and
M. Vidyasagar, "Robot Modeling and Control", Wiley 2006, ch. 8, inverse dynamics control), applied to a
flexible-joint arm as an industrial drive with motor encoders only would apply it: the motor angle q2 is taken
for the link angle and the rotor inertia J, motor damping Bm and link damping D1 are lumped into the rigid
model (q1 = q2: the two equations of the reduced model added together),

    (M(q) + J) q'' + C(q, q') q' + h(q) + (D1 + Bm) q' = u,

so that with e = q2 - qd

    u = (M(q2) + J) (qd'' - Kd e' - Kp e) + C(q2, q2') q2' + h(q2) + (D1 + Bm) q2'.

On the rigid model this makes e'' + kd e' + kp e = 0. On the flexible plant the link hangs behind the rotor on
the spring, which carries the link's inverse-dynamics torque R = M q1'' + C q1' + h + D1 q1': q1 - q2 ~ -K^-1 R,
and the same deflection drives the motor error, (M + J)(e'' + kd e' + kp e) = R(q2, ...) - R(q1, ...) (the
law's rigid R evaluated at the wrong angles). Both are O(1/K): the link error z1 = q1 - qd vanishes as K grows,
at the rate 1/K; at a set point it is z1* = -(h(qd)/K)(1 - h'(qd)/((M + J) kp)) + O(1/K^2) for one joint. And
the spring mode is left with the damping it gets through the rotor: nothing in the law damps it. Both are what
Spong 1987 (M. W. Spong, "Modeling and control of elastic joint robots", ASME J. Dyn. Sys. Meas. Control 109,
310-319) shows the rigid design misses: it is the eps -> 0 slow model alone, without the fast damping of the
composite law (:mod:`fjr_mujoco.controllers.composite`, which also feeds back the link angle). No link encoder
is read.

Model-based: M, C, h, J, Bm, D1 are the nominal model's, kept under a perturbed plant; K only scales the default
gains.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nominal import NominalModel, check_gains, home, per_joint
from fjr_mujoco.errors import GainError
from fjr_mujoco.reference import RefSample


@dataclass(frozen=True)
class RigidCTGains:
    """kp [1/s^2], kd [1/s] of the motor-side error dynamics e'' + kd e' + kp e = 0: one number or one per
    joint, each > 0."""

    rule_reads = "M_ii(q) at home, K, J"  # what ``for_robot`` (the stated default gains) reads of the model

    kp: float | tuple[float, ...] = 1.0
    kd: float | tuple[float, ...] = 2.0

    def __post_init__(self):
        check_gains(self)

    @classmethod
    def for_robot(cls, robot, *, ratio: float = 0.1) -> RigidCTGains:
        """A critically damped pair kp = omega_c^2, kd = 2 omega_c at omega_c = ratio min_i omega_i, with
        omega_i = sqrt(K_i (1/J_i + 1/M_ii(home))) the spring modes: the rigid design is only meaningful below
        the slowest of them, where link and rotor move together (ratio 0.1, as the composite law's slow loop).
        Raises GainError unless 0 < ratio < 1."""
        if not (isinstance(ratio, (int, float)) and np.isfinite(ratio) and 0 < ratio < 1):
            raise GainError(f"RigidCTGains.for_robot: ratio must be in (0, 1), got {ratio!r}")
        nominal = NominalModel(robot)
        wc = ratio * float(np.min(nominal.spring_modes(home(robot))))
        return cls(kp=float(f"{wc**2:.6g}"), kd=float(f"{2 * wc:.6g}"))


class RigidCTController(Controller):
    """u = (M(q2) + J)(qd'' - kd e' - kp e) + C(q2, q2') q2' + h(q2) + (D1 + Bm) q2', e = q2 - qd. No states."""

    name = "rigid_ct"
    description = "rigid computed torque on the motor angles"
    source = "Spong, Hutchinson and Vidyasagar 2006; Spong 1987"
    model_reads = "M(q), C(q, q') q', h(q) at the motor angles (one RNEA), J, Bm, D1"

    def __init__(self, nominal: NominalModel, gains: RigidCTGains):
        super().__init__(nominal.n)
        self.nominal = nominal
        self.gains = gains
        self.kp = per_joint("RigidCTGains", "kp", gains.kp, self.n)
        self.kd = per_joint("RigidCTGains", "kd", gains.kd, self.n)

    @classmethod
    def from_robot(cls, robot, gains: RigidCTGains | None = None) -> RigidCTController:
        """Nominal model (Pinocchio link side + drive constants) from ``robot``; gains default ``for_robot``."""
        return cls(NominalModel(robot), gains if gains is not None else RigidCTGains.for_robot(robot))

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        pass

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        nm = self.nominal
        q, v = meas.q2, meas.dq2
        e, de = q - ref.qd, v - ref.dqd
        acc = ref.ddqd - self.kd * de - self.kp * e
        u = nm.dyn.inverse_dynamics(q, v, acc) + nm.J * acc + (nm.D1 + nm.Bm) * v  # M acc + C v + h: one RNEA
        return ControlOutput(u, {"z1": meas.q1 - ref.qd, "e_motor": e})

    def advance(self, dt: float) -> None:
        pass

    def describe(self) -> dict:
        return {"name": self.name, "source": self.source, "gains": asdict(self.gains), **self.nominal.describe()}
