"""Invariant tests over every shipped flexible-joint model (models/*/scene.xml).

Each model must follow the project's flexible-joint convention (Spong's reduced model): for every link hinge
``<j>`` a co-axial rotor hinge ``<j>_rotor`` on a body hanging from the link body's parent, a fixed tendon
``<j>_spring`` = q_j - q_rotor with stiffness K and zero spring length, a motor ``<j>_motor`` on the rotor and
sensors ``<j>_pos``, ``<j>_vel``, ``<j>_rotor_pos``, ``<j>_rotor_vel``.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "models").glob("*/scene.xml"))
SCENE_IDS = [p.parent.name for p in SCENES]

DURATION = 1.0  # s of open-loop excitation
AMPLITUDE = 0.5  # N m, ctrl = AMPLITUDE sin(2 pi FREQUENCY t) on every motor
FREQUENCY = 1.0  # Hz
NEGLIGIBLE_INERTIA = 1e-6  # kg m^2, what a rotor body may add to its rotor dof besides the armature
MAX_DT_OMEGA = 0.2  # time step times the fastest spring mode


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    return mujoco.mj_name2id(model, obj, name)


def _link_joints(model: mujoco.MjModel) -> list[str]:
    names = [model.joint(i).name for i in range(model.njnt)]
    return [n for n in names if not n.endswith("_rotor")]


def _reset(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    else:
        mujoco.mj_resetData(model, data)


def _random_state(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
    """Random positions (inside joint ranges where limited) and zero velocities."""
    _reset(model, data)
    for i in range(model.njnt):
        adr = model.jnt_qposadr[i]
        if model.jnt_limited[i]:
            lo, hi = model.jnt_range[i]
            data.qpos[adr] = rng.uniform(lo, hi)
        else:
            data.qpos[adr] = rng.uniform(-np.pi, np.pi)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)


@pytest.fixture(scope="module", params=SCENES, ids=SCENE_IDS)
def model(request: pytest.FixtureRequest) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(request.param))


def test_scenes_found() -> None:
    names = set(SCENE_IDS)
    assert {"two_link_planar", "three_link", "panda_flex"} <= names, names


def test_scene_has_front_camera_and_offscreen_buffer(model: mujoco.MjModel) -> None:
    assert _id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front") >= 0
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (1280, 960)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def _simulate(model: mujoco.MjModel) -> tuple[np.ndarray, mujoco.MjData]:
    data = mujoco.MjData(model)
    _reset(model, data)
    nstep = int(round(DURATION / model.opt.timestep))
    for _ in range(nstep):
        data.ctrl[:] = AMPLITUDE * np.sin(2.0 * np.pi * FREQUENCY * data.time)
        mujoco.mj_step(model, data)
    return np.concatenate([data.qpos, data.qvel]), data


def test_open_loop_excitation_finite_without_warnings(model: mujoco.MjModel) -> None:
    state, data = _simulate(model)
    assert np.all(np.isfinite(state))
    assert np.all(np.isfinite(data.sensordata))
    warnings = {mujoco.mjtWarning(i).name: int(data.warning[i].number) for i in range(len(data.warning))}
    assert all(n == 0 for n in warnings.values()), warnings
    again, _ = _simulate(model)
    np.testing.assert_array_equal(state, again)  # deterministic


def test_convention_complete(model: mujoco.MjModel) -> None:
    links = _link_joints(model)
    assert links, "no link joints"
    data = mujoco.MjData(model)
    _random_state(model, data, np.random.default_rng(1))
    for j in links:
        jl = _id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        jr = _id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor")
        assert jr >= 0, f"{j}: no rotor joint"
        assert model.jnt_type[jl] == model.jnt_type[jr] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.jnt_limited[jr] == 0, f"{j}_rotor must not be limited"
        bl, br = model.jnt_bodyid[jl], model.jnt_bodyid[jr]
        assert model.body_jntnum[br] == 1
        assert model.body_parentid[br] == model.body_parentid[bl], f"{j}: rotor must hang from the link's parent"
        assert model.body_mass[br] <= 1e-6 and np.all(model.body_inertia[br] <= 1e-9), f"{j}: rotor body mass"
        # co-axial at a random state: same axis direction, rotor anchor on the link axis line
        np.testing.assert_allclose(data.xaxis[jr], data.xaxis[jl], atol=1e-12)
        offset = data.xanchor[jr] - data.xanchor[jl]
        np.testing.assert_allclose(np.cross(offset, data.xaxis[jl]), 0.0, atol=1e-12)

        t = _id(model, mujoco.mjtObj.mjOBJ_TENDON, f"{j}_spring")
        assert t >= 0, f"{j}: no tendon {j}_spring"
        assert model.tendon_num[t] == 2
        adr = model.tendon_adr[t]
        assert list(model.wrap_type[adr : adr + 2]) == [mujoco.mjtWrap.mjWRAP_JOINT] * 2
        wraps = dict(zip(model.wrap_objid[adr : adr + 2].tolist(), model.wrap_prm[adr : adr + 2].tolist(), strict=True))
        assert wraps == {jl: 1.0, jr: -1.0}
        assert model.tendon_stiffness[t] > 0
        np.testing.assert_array_equal(model.tendon_lengthspring[t], [0.0, 0.0])

        a = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_motor")
        assert a >= 0, f"{j}: no actuator {j}_motor"
        assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == jr
        np.testing.assert_array_equal(model.actuator_gear[a], [1, 0, 0, 0, 0, 0])
        assert model.actuator_ctrllimited[a] == 0
        assert model.actuator_gainprm[a, 0] == 1.0 and np.all(model.actuator_biasprm[a] == 0.0)

        for suffix, joint, stype in (
            ("pos", jl, mujoco.mjtSensor.mjSENS_JOINTPOS),
            ("vel", jl, mujoco.mjtSensor.mjSENS_JOINTVEL),
            ("rotor_pos", jr, mujoco.mjtSensor.mjSENS_JOINTPOS),
            ("rotor_vel", jr, mujoco.mjtSensor.mjSENS_JOINTVEL),
        ):
            s = _id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{j}_{suffix}")
            assert s >= 0, f"{j}: no sensor {j}_{suffix}"
            assert model.sensor_type[s] == stype and model.sensor_objid[s] == joint
    # every actuator is a rotor motor
    assert model.nu == len(links)


def test_tendon_is_linear_joint_spring(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    _random_state(model, data, np.random.default_rng(2))
    for j in _link_joints(model):
        jl = _id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        jr = _id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor")
        k = model.tendon_stiffness[_id(model, mujoco.mjtObj.mjOBJ_TENDON, f"{j}_spring")]
        q1, q2 = data.qpos[model.jnt_qposadr[jl]], data.qpos[model.jnt_qposadr[jr]]
        tau = k * (q1 - q2)
        np.testing.assert_allclose(data.qfrc_passive[model.jnt_dofadr[jl]], -tau, rtol=0, atol=1e-10)
        np.testing.assert_allclose(data.qfrc_passive[model.jnt_dofadr[jr]], tau, rtol=0, atol=1e-10)


def test_mass_matrix_reduced_model(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    _random_state(model, data, np.random.default_rng(3))
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    links = _link_joints(model)
    link_dofs = [model.jnt_dofadr[_id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in links]
    rotor_dofs = [model.jnt_dofadr[_id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor")] for j in links]
    M_link = M[np.ix_(link_dofs, link_dofs)]
    np.testing.assert_allclose(M_link, M_link.T, atol=1e-12)
    assert np.linalg.eigvalsh(M_link).min() > 0
    for d in rotor_dofs:
        assert model.dof_armature[d] > 0
        np.testing.assert_allclose(M[d, d], model.dof_armature[d], rtol=0, atol=NEGLIGIBLE_INERTIA)
        off = np.delete(M[d], d)
        assert np.abs(off).max() < NEGLIGIBLE_INERTIA  # no inertial coupling with the links
    for d in link_dofs:
        assert model.dof_armature[d] == 0.0  # rotor inertia only on the rotor joints


def test_time_step_resolves_fastest_spring_mode(model: mujoco.MjModel) -> None:
    """Euler integrates the springs explicitly: dt * omega_max, linearised at the reset state, stays small."""
    data = mujoco.MjData(model)
    _reset(model, data)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    K = np.zeros((model.nv, model.nv))
    for t in range(model.ntendon):
        J = np.asarray(data.ten_J[t]).reshape(-1)
        K += model.tendon_stiffness[t] * np.outer(J, J)
    omega_max = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real.max())
    assert model.opt.timestep * omega_max < MAX_DT_OMEGA, omega_max
