"""The single-link MuJoCo model against an independent scipy integration of the paper's ODE (Sec. 5).

    I q1'' + Mgl sin q1 + K (q1 - q2) + f1 = 0,   J q2'' + B q2' + K (q2 - q1) + f2 = u

under an open-loop torque held constant over each step (zero-order hold, as the simulation applies it).
"""

import copy

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fjr_mujoco.paper import paper_case

PARAMS = {"a": (1.0, 3.0, 5.0, 1.0, 4.0, 0.0), "b": (0.5, 1.5, 2.5, 0.5, 2.0, -0.5)}
T_END = 5.0


def u_of(t):
    return 0.5 * np.sin(2.0 * t) + 0.3


def mujoco_run(case: str, dt: float, integrator: str):
    pc = paper_case(case)
    m = copy.deepcopy(pc.robot.model)
    m.opt.timestep = dt
    m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    d = mujoco.MjData(m)
    r = pc.robot
    steps = int(round(T_END / dt))
    for k in range(steps):
        t = k * dt
        d.ctrl[r.actuator_id] = u_of(t)
        if pc.disturbance is not None:
            d.qfrc_applied[r.link_dof] = -pc.disturbance.f1(t, d.qpos[r.link_qpos], d.qvel[r.link_dof])
            d.qfrc_applied[r.rotor_dof] = -pc.disturbance.f2(t, d.qpos[r.rotor_qpos], d.qvel[r.rotor_dof])
        mujoco.mj_step(m, d)
    return np.array([d.qpos[r.link_qpos[0]], d.qvel[r.link_dof[0]], d.qpos[r.rotor_qpos[0]], d.qvel[r.rotor_dof[0]]])


def ode_run(case: str, dt: float):
    I, Mgl, K, J, B, a = PARAMS[case]
    x = np.zeros(4)
    for k in range(int(round(T_END / dt))):  # zero-order hold of u (and of the disturbances' time argument)
        uk = u_of(k * dt)

        def rhs(t, s, uk=uk):
            q1, v1, q2, v2 = s
            f1, f2 = a * np.cos(q1), a * np.cos(q2)
            return [v1, (-Mgl * np.sin(q1) - K * (q1 - q2) - f1) / I, v2, (uk - B * v2 - K * (q2 - q1) - f2) / J]

        x = solve_ivp(rhs, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return x


@pytest.fixture(scope="module")
def reference_states():
    return {case: ode_run(case, 0.01) for case in "ab"}


@pytest.mark.parametrize("case", ["a", "b"])
def test_rk4_matches_ode(case, reference_states):
    # RK4 at dt = 0.01 s has global error O(dt^4): with omega <= 3.2 rad/s (dt*omega = 0.03) about
    # (dt*omega)^4 * T*omega ~ 1e-5 relative, i.e. ~1e-9 rad here (measured 1.6e-9): tolerance 1e-8.
    # In case b the state-dependent disturbance is held over the step in MuJoCo (qfrc_applied, zero-order hold)
    # but not in the ODE: an O(dt) difference of about |df/dq| |q'| dt T ~ 0.5 * 0.5 * 0.01 * 5 ~ 1e-2 N m s
    # of impulse, i.e. ~1e-3 rad (measured 3e-4): tolerance 1e-3.
    x = mujoco_run(case, 0.01, "rk4")
    tol = 1e-8 if case == "a" else 1e-3
    np.testing.assert_allclose(x, reference_states[case], atol=tol)


@pytest.mark.parametrize("case", ["a", "b"])
def test_euler_converges_first_order(case):
    # The shipped integrator (semi-implicit Euler) is first order: the error must be small at the model's dt
    # (measured 7.6e-5 rad for case a and 2.2e-4 rad for case b at 1 ms after 5 s; the first-order estimate
    # dt * T * max|q''| / 2 ~ 1e-3 * 5 * 0.1 / 2 ~ 3e-4 bounds both) and halve when dt halves.
    ref = ode_run(case, 5e-4)
    e1 = np.max(np.abs(mujoco_run(case, 1e-3, "euler") - ode_run(case, 1e-3)))
    e2 = np.max(np.abs(mujoco_run(case, 5e-4, "euler") - ref))
    assert e1 < 3e-4
    assert 1.6 < e1 / e2 < 2.5, (e1, e2)  # first order: ratio 2, within the O(dt^2) remainder
