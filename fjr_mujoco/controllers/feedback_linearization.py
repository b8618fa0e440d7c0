"""Exact feedback linearisation of the reduced flexible-joint model (Spong 1987; De Luca and Lucibello 1998).

M. W. Spong, "Modeling and control of elastic joint robots", ASME J. Dyn. Sys. Meas. Control 109, 310-319,
1987; A. De Luca and P. Lucibello, "A general algorithm for dynamic feedback linearization of robots with
elastic joints", ICRA 1998 (for the reduced model the static feedback below already linearises; their
dynamic algorithm is needed for the complete model, not implemented here).

Derivation (docs/theory/baselines.md has it in full). With tau(q, v, a) = M(q) a + C(q, v) v + h(q) (the RNEA) and
the spring torque tau_s = K (q2 - q1), the link equation is tau(q1, q1', q1'') + D1 q1' = tau_s. The link
angle y = q1 has relative degree 4: differentiating along the motion,

    q1''   = M^-1 (tau_s - C q1' - h - D1 q1')                                         (from the states)
    tau_s' = K (q2' - q1') = T_q q1' + T_v q1'' + M q1''' + D1 q1''                   => q1''' (from the states)
    tau_s'' = K (q2'' - q1'') = N2 + M q1'''' + D1 q1'''

with T_q = d tau/d q, T_v = d tau/d v (Pinocchio's analytical ``computeRNEADerivatives``) and
N2 = d/dt (T_q q1' + T_v q1'' + T_a q1''') - M q1'''' (everything in tau'' but the snap). The motor equation
J q2'' + Bm q2' + tau_s = u then gives the linearising law for a desired snap w:

    u = J (q1'' + K^-1 (M w + N2 + D1 q1''')) + Bm q2' + tau_s
    w = qd'''' - k3 e''' - k2 e'' - k1 e' - k0 e,   e = q1 - qd                      (closed loop: e'''' = -...)

so that e'''' + k3 e''' + k2 e'' + k1 e' + k0 e = 0 on the exact model; with one bandwidth lambda the four poles
sit at -lambda (k3 = 4 lambda, k2 = 6 lambda^2, k1 = 4 lambda^3, k0 = lambda^4).

N2 needs second derivatives of the RNEA, which Pinocchio's Python bindings (pin 4.1) do not expose. N2 is
computed as d/ds of the *analytical* first-order term T_q v + T_v a + M j along the cubic Taylor path
q(s) = q1 + s q1' + s^2/2 q1'' + s^3/6 q1''' (snap zero, so the derivative at s = 0 is exactly N2) by a central
difference with step h (``second_order_step``): truncation O(h^2), checked against finite differences of the
plain RNEA in tests/test_baselines.py. Model-based throughout: M, C, h, K, J, Bm, D1 are the nominal model's
(kept under a perturbed plant), and the reference must provide derivatives up to the snap
(``reference_order = 4``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nominal import NominalModel, check_gains
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.reference import RefSample


@dataclass(frozen=True)
class FeedbackLinearizationGains:
    """bandwidth lambda [rad/s] of the linear error dynamics (four poles at -lambda), > 0."""

    rule_reads = "M_ii(0), K, J"  # what ``for_robot`` (the stated default gains) reads of the model

    bandwidth: float = 1.0

    def __post_init__(self):
        check_gains(self)
        if not isinstance(self.bandwidth, float):
            raise GainError(f"FeedbackLinearizationGains: bandwidth must be a single number, got {self.bandwidth!r}")

    @classmethod
    def for_robot(cls, robot, *, ratio: float = 0.5) -> FeedbackLinearizationGains:
        """lambda = ratio min_i omega_i, omega_i = sqrt(K_i (1/J_i + 1/M_ii(q0))) the spring modes
        (``RobotModel.fastest_mode``'s formula per joint, q0 = 0): the error dynamics are set well below the
        slowest spring mode, so the torque stays of the order of the spring torques (the loop itself is exact
        for any lambda; the ratio sets the effort and what the zero-order hold at dt must resolve)."""
        nominal = NominalModel(robot)
        return cls(bandwidth=float(f"{ratio * float(np.min(nominal.spring_modes())):.6g}"))


class FeedbackLinearizationController(Controller):
    """Static feedback linearisation of the reduced model on the nominal model. No internal states."""

    name = "feedback_linearization"
    description = "exact feedback linearisation"
    source = "Spong 1987; De Luca and Lucibello 1998"
    model_reads = "M(q), C(q, q') q', h(q) and their derivatives, K, J, Bm, D1"
    reference_order = 4

    def __init__(self, nominal: NominalModel, gains: FeedbackLinearizationGains, *,
                 second_order_step: float = 1e-4):
        super().__init__(nominal.n)
        if not (np.isfinite(second_order_step) and second_order_step > 0):
            raise ConfigError(f"feedback_linearization: second_order_step must be > 0 rad, got {second_order_step}")
        self.nominal = nominal
        self.gains = gains
        lam = float(gains.bandwidth)
        self.k = (lam**4, 4 * lam**3, 6 * lam**2, 4 * lam)  # k0, k1, k2, k3: (s + lambda)^4
        self.second_order_step = float(second_order_step)

    @classmethod
    def from_robot(cls, robot, gains: FeedbackLinearizationGains | None = None, *,
                   second_order_step: float = 1e-4) -> FeedbackLinearizationController:
        """Nominal model (Pinocchio link side + drive constants) from ``robot``; gains default ``for_robot``."""
        gains = gains if gains is not None else FeedbackLinearizationGains.for_robot(robot)
        return cls(NominalModel(robot), gains, second_order_step=second_order_step)

    # -- the model's time derivatives along the motion ---------------------------------------------
    def link_derivatives(self, q: np.ndarray, v: np.ndarray, q2: np.ndarray, dq2: np.ndarray):
        """(a, j, N2, M): q1'' and q1''' [rad/s^2, rad/s^3] implied by the state on the nominal model, the
        snap-free part N2 of tau_s'' [N m/s^2] and M(q1) [kg m^2]."""
        nm, dyn = self.nominal, self.nominal.dyn
        tau_s = nm.K * (q2 - q)
        M = dyn.M(q)
        a = np.linalg.solve(M, tau_s - dyn.bias(q, v) - nm.D1 * v)
        Tq, Tv, _ = dyn.inverse_dynamics_derivatives(q, v, a)
        j = np.linalg.solve(M, nm.K * (dq2 - v) - Tq @ v - Tv @ a - nm.D1 * a)
        return a, j, self.snap_free_term(q, v, a, j), M

    def snap_free_term(self, q, v, a, j) -> np.ndarray:
        """N2 = d^2/dt^2 tau(q, q', q'') with q'''' = 0 (see the module docstring), (n,) [N m/s^2]."""
        dyn = self.nominal.dyn
        scale = max(1.0, float(np.max(np.abs(v))), float(np.max(np.abs(a))) ** 0.5)
        mj = float(np.max(np.abs(j)))
        if mj > scale * scale * scale:  # only then can max|j|^(1/3) raise the scale, and only then is the root taken
            scale = max(scale, mj ** (1 / 3))  # (the compiled law's pow costs ~30 ns a call)
        h = self.second_order_step / scale  # [s]: the path moves ~second_order_step rad per step

        def first(s):
            qs = q + s * v + s**2 / 2 * a + s * s * s / 6 * j
            vs = v + s * a + s**2 / 2 * j
            as_ = a + s * j
            Tq, Tv, M = dyn.inverse_dynamics_derivatives(qs, vs, as_)
            return Tq @ vs + Tv @ as_ + M @ j

        return (first(h) - first(-h)) / (2 * h)

    # -- Controller interface ------------------------------------------------------------------------
    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        if ref.d4qd is None or ref.d3qd is None:
            raise ConfigError("feedback_linearization needs the reference up to its 4th derivative "
                              "(RefSample.d3qd, d4qd: reference.sample(t, 4))")

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        if ref.d4qd is None or ref.d3qd is None:
            raise ConfigError("feedback_linearization needs RefSample.d3qd and d4qd (reference.sample(t, 4))")
        nm = self.nominal
        q, v = meas.q1, meas.dq1
        a, j, N2, M = self.link_derivatives(q, v, meas.q2, meas.dq2)
        e0, e1, e2, e3 = q - ref.qd, v - ref.dqd, a - ref.ddqd, j - ref.d3qd
        k0, k1, k2, k3 = self.k
        w = ref.d4qd - k3 * e3 - k2 * e2 - k1 * e1 - k0 * e0
        ddq2 = a + (M @ w + N2 + nm.D1 * j) / nm.K
        u = nm.J * ddq2 + nm.Bm * meas.dq2 + nm.K * (meas.q2 - q)
        return ControlOutput(u, {"z1": e0, "e1": e1, "e2": e2, "e3": e3})

    def advance(self, dt: float) -> None:
        pass

    def describe(self) -> dict:
        return {"name": self.name, "source": self.source, "gains": asdict(self.gains),
                "second_order": f"central difference of Pinocchio's analytical RNEA derivatives along the Taylor "
                                f"path, step {self.second_order_step:g} rad",
                **self.nominal.describe()}
