"""Command-filtered backstepping (Farrell, Polycarpou, Sharma and Dong 2009) for the reduced flexible-joint model.

J. A. Farrell, M. Polycarpou, M. Sharma and W. Dong, "Command filtered backstepping", IEEE Trans. Automatic
Control 54(6), 1391-1395, 2009. Like the paper's DSC it replaces the analytic derivatives of the virtual
controls by filters; unlike DSC it adds compensating signals xi_i that remove the filtering error from the
Lyapunov analysis.

Which variant: this is the **known-model** (non-adaptive) command-filtered backstepping. The strict-feedback
form of the flexible-joint model needs f_2 and G_2 = M^-1 K, so the law uses the nominal M, C, h, K, J, Bm, D1
(model-based, kept under a perturbed plant), reads the same sensors as the paper's law (q1, q1', q2, q2') and
the reference up to qd'. It is *not* an adaptive competitor: Farrell et al.'s adaptive version (approximated
f_i with parameter update laws) is not implemented.

With x1 = q1, x2 = q1', x3 = q2, x4 = q2' the model is
    x1' = x2,  x2' = f2 + G2 x3,  x3' = x4,  x4' = f4 + G4 u,
    f2 = -M^-1 (C x2 + h + D1 x2 + K x1),  G2 = M^-1 K,  f4 = -J^-1 (Bm x4 + K (x3 - x1)),  G4 = J^-1.
Step i (x1c = qd, x1c' = qd'), with z_i = x_i - x_ic and the compensated errors v_i = z_i - xi_i:
    alpha1 = -k1 z1 + x1c'                                 x2^0 = alpha1
    alpha2 = G2^-1 (-k2 z2 + x2c' - f2 - v1)               x3^0 = alpha2
    alpha3 = -k3 z3 + x3c' - w G2^T v2                     x4^0 = alpha3
    u      = G4^-1 (-k4 z4 + x4c' - f4 - v3)
command filters (x_{i+1}c, x_{i+1}c') from x_{i+1}^0:  xc'' = -2 zeta wn xc' + wn^2 (x^0 - xc)
compensators ("cascade", default):
    xi1' = -k1 xi1 + xi2 + (x2c - x2^0),  xi2' = -k2 xi2 + G2 xi3 + G2 (x3c - x3^0),  xi3' = -k3 xi3 + (x4c - x4^0)
and xi4 = 0. Then v1' = -k1 v1 + v2, v2' = -k2 v2 - v1 + G2 v3, v3' = -k3 v3 - G2^T v2 + v4, v4' = -k4 v4 - v3,
so V = 1/2 sum |v_i|^2 has V' = -sum k_i |v_i|^2 (re-derived here; docs/theory/baselines.md).

Coupling weight w (a gain): the printed law has w = 1 (V = 1/2 sum |v_i|^2). For a flexible joint G2 = M^-1 K is
of the order of the squared spring mode (10^2..10^6 1/s^2 on the shipped models), and w = 1 makes alpha3 carry
G2^T v2: rotor-rate commands of 10^3 rad/s for a 0.1 rad error, and the loop diverges on two_link_planar at
any dt tried (down to 2e-4 s). With V = 1/2 (|v1|^2 + |v2|^2) + 1/(2w) (|v3|^2 + |v4|^2) the cross terms cancel
when alpha3 carries w G2^T v2 (u unchanged), V' = -k1 |v1|^2 - k2 |v2|^2 - (k3 |v3|^2 + k4 |v4|^2)/w; the
default w = (lambda / lambda_max(G2(home)))^2 puts the v2-v3 coupling frequency sqrt(w) G2 near lambda.
This weighting is a departure from the printed (unweighted) law, reported in ``describe()``.

The other form found in the command-filter literature, ``compensator="filter_input"``: x_{i+1}^0 = alpha_i -
xi_{i+1} and xi_i' = -k_i xi_i + g_i (x_{i+1}c - x_{i+1}^0), gives the same v-dynamics, but xi then feeds back
through the filters; on single_link with the default gains it diverges (xi grows while v stays small; measured
at dt = 1e-3 and 1e-4 s). The printed form of Farrell et al. 2009 could not be checked here (no access to the
text); both are offered, "cascade" by default. In "cascade" the xi are a stable triangular linear system
driven by the filtering errors alone. G2 is held at its value of the current sample (zero-order hold).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.nominal import NominalModel, check_gains, per_joint
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.reference import RefSample

COMPENSATORS = ("cascade", "filter_input")


@dataclass(frozen=True)
class CommandFilteredGains:
    """k1..k4 [1/s] (per joint or one number), filter natural frequency wn [rad/s] and damping zeta [-]."""

    rule_reads = "M_ii(0), M(q) at home, K, J"  # what ``for_robot`` (the stated default gains) reads of the model

    k1: float | tuple[float, ...] = 1.0
    k2: float | tuple[float, ...] = 1.0
    k3: float | tuple[float, ...] = 1.0
    k4: float | tuple[float, ...] = 1.0
    wn: float = 10.0
    zeta: float = 1.0
    w: float = 1.0

    def __post_init__(self):
        check_gains(self)
        for k in ("wn", "zeta", "w"):
            if not isinstance(getattr(self, k), float):
                raise GainError(f"CommandFilteredGains: {k} must be a single number, got {getattr(self, k)!r}")

    @classmethod
    def for_robot(cls, robot, *, ratio: float = 0.5, filter_ratio: float = 30.0) -> CommandFilteredGains:
        """k1 = k2 = k3 = k4 = lambda = ratio min_i omega_i (the spring modes sqrt(K_i (1/J_i + 1/M_ii(0))),
        the same scale as feedback linearisation's bandwidth), command filters critically damped (zeta = 1)
        at wn = filter_ratio lambda: the filters must be faster than the loop they feed for the filtering
        error (and hence xi) to stay small. Coupling weight w = (lambda / lambda_max(M(home)^-1 K))^2 (module
        docstring; w = 1 is the printed law)."""
        from fjr_mujoco.controllers.nominal import home

        nominal = NominalModel(robot)
        lam = float(f"{ratio * float(np.min(nominal.spring_modes())):.6g}")
        g2 = float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(nominal.dyn.M(home(robot)), np.diag(nominal.K))))))
        return cls(k1=lam, k2=lam, k3=lam, k4=lam, wn=float(f"{filter_ratio * lam:.6g}"), zeta=1.0,
                   w=float(f"{(lam / g2) ** 2:.6g}"))


class CommandFilteredController(Controller):
    """Known-model command-filtered backstepping. State: three command filters (x2c, x3c, x4c and their
    rates, (n,) each) and the compensators xi1, xi2, xi3 (n,)."""

    name = "command_filtered"
    description = "command-filtered backstepping, known model"
    source = "Farrell, Polycarpou, Sharma and Dong 2009"
    model_reads = "M(q), C(q, q') q', h(q), K, J, Bm, D1"

    def __init__(self, nominal: NominalModel, gains: CommandFilteredGains, *, compensator: str = "cascade"):
        super().__init__(nominal.n)
        if compensator not in COMPENSATORS:
            raise ConfigError(f"command_filtered: compensator must be one of {COMPENSATORS}, got {compensator!r}")
        self.compensator = compensator
        self.nominal = nominal
        self.gains = gains
        self.k = [per_joint("CommandFilteredGains", f"k{i}", getattr(gains, f"k{i}"), self.n) for i in (1, 2, 3, 4)]
        n = self.n
        self.xc = np.zeros((3, n))   # x2c, x3c, x4c
        self.dxc = np.zeros((3, n))  # their rates
        self.xi = np.zeros((3, n))   # xi1, xi2, xi3
        self._pending = None
        self._filter_dt = None
        self._phi = None

    @classmethod
    def from_robot(cls, robot, gains: CommandFilteredGains | None = None, *,
                   compensator: str = "cascade") -> CommandFilteredController:
        """Nominal model (Pinocchio link side + drive constants) from ``robot``; gains default ``for_robot``."""
        return cls(NominalModel(robot), gains if gains is not None else CommandFilteredGains.for_robot(robot),
                   compensator=compensator)

    def _virtual(self, meas: Measurement, ref: RefSample, xc, dxc, xi):
        """x^0 for the three filters, the torque and the signals, from the state and the filter outputs."""
        nm, dyn = self.nominal, self.nominal.dyn
        k1, k2, k3, k4 = self.k
        x1, x2, x3, x4 = meas.q1, meas.dq1, meas.q2, meas.dq2
        M = dyn.M(x1)
        f2 = -np.linalg.solve(M, dyn.bias(x1, x2) + nm.D1 * x2 + nm.K * x1)
        G2 = np.linalg.solve(M, np.diag(nm.K))
        sub = 1.0 if self.compensator == "filter_input" else 0.0  # x^0 = alpha - xi in the other form
        z1 = x1 - ref.qd
        v1 = z1 - xi[0]
        x2_0 = -k1 * z1 + ref.dqd - sub * xi[1]
        z2 = x2 - xc[0]
        v2 = z2 - xi[1]
        x3_0 = M @ (-k2 * z2 + dxc[0] - f2 - v1) / nm.K - sub * xi[2]  # G2^-1 = K^-1 M: no solve, no cond(G2)
        z3 = x3 - xc[1]
        v3 = z3 - xi[2]
        x4_0 = -k3 * z3 + dxc[1] - self.gains.w * (G2.T @ v2)
        z4 = x4 - xc[2]
        f4 = -(nm.Bm * x4 + nm.K * (x3 - x1)) / nm.J
        u = nm.J * (-k4 * z4 + dxc[2] - f4 - v3)
        return np.stack([x2_0, x3_0, x4_0]), G2, u, {"z1": z1, "z2": z2, "z3": z3, "z4": z4, "v1": v1,
                                                    "xi1": xi[0].copy()}

    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        """Filters start at their inputs and at rest, compensators at zero (the filtering error is zero at t0)."""
        self.xi = np.zeros((3, self.n))
        self.dxc = np.zeros((3, self.n))
        self.xc = np.zeros((3, self.n))
        # x^0 depends on the filter outputs of the earlier stages: fill them stage by stage
        for i in range(3):
            x0, _, _, _ = self._virtual(meas, ref, self.xc, self.dxc, self.xi)
            self.xc[i] = x0[i]
        self._pending = None

    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        x0, G2, u, sig = self._virtual(meas, ref, self.xc, self.dxc, self.xi)
        self._pending = (x0, G2)
        return ControlOutput(u, sig)

    def _filter_map(self, dt: float) -> np.ndarray:
        if self._filter_dt != dt:
            from scipy.linalg import expm  # here: importing scipy.linalg costs every command that loads the laws

            g = self.gains
            A = np.array([[0.0, 1.0, 0.0], [-g.wn**2, -2 * g.zeta * g.wn, g.wn**2], [0.0, 0.0, 0.0]])
            self._phi = expm(A * dt)  # exact zero-order-hold map of (xc, xc', x^0)
            self._filter_dt = dt
        return self._phi

    def advance(self, dt: float) -> None:
        """Filters: exact zero-order-hold integration over dt. Compensators: exact in their own decay k_i, with
        their inputs (filtering errors and, in "cascade", the next xi) held at the start of the period."""
        if self._pending is None:
            raise RuntimeError("advance() called before compute()")
        x0, G2 = self._pending
        phi = self._filter_map(dt)
        w = np.stack([self.xc[0] - x0[0], G2 @ (self.xc[1] - x0[1]), self.xc[2] - x0[2]])
        if self.compensator == "cascade":
            w[0] += self.xi[1]
            w[1] += G2 @ self.xi[2]
        for i in range(3):
            k = self.k[i]
            e = np.exp(-k * dt)
            self.xi[i] = w[i] / k + (self.xi[i] - w[i] / k) * e
        xc = phi[0, 0] * self.xc + phi[0, 1] * self.dxc + phi[0, 2] * x0
        dxc = phi[1, 0] * self.xc + phi[1, 1] * self.dxc + phi[1, 2] * x0
        self.xc, self.dxc = xc, dxc
        self._pending = None

    @property
    def state(self) -> dict[str, np.ndarray]:
        return {"xc": self.xc.copy(), "dxc": self.dxc.copy(), "xi": self.xi.copy()}

    def describe(self) -> dict:
        return {"name": self.name, "source": self.source,
                "variant": "known nominal model (not adaptive)",
                "compensator": self.compensator,
                "coupling_weight": "printed (w = 1)" if self.gains.w == 1.0 else
                f"weighted Lyapunov function (departure), w = {self.gains.w:g}",
                "gains": asdict(self.gains),
                **self.nominal.describe()}
