"""Tests of fjr_mujoco.flexify on tiny inline rigid arms, and of the shipped Panda files it produced."""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjr_mujoco.flexify import flexify  # noqa: E402

RIGID_2LINK = """
<mujoco model="rigid2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler"/>
  <worldbody>
    <body name="base" pos="0 0 1">
      <body name="link1">
        <joint name="j1" axis="0 1 0" armature="0.3" damping="0.2"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="0.1 0.1 0.01"/>
        <body name="link2" pos="0 0 -1" euler="0 0.3 0">
          <joint name="j2" axis="0 1 0" pos="0 0 0.1"/>
          <inertial pos="0 0 -0.5" mass="1" diaginertia="0.1 0.1 0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="a1" joint="j1"/>
    <motor name="a2" joint="j2"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.1 0.5"/>
  </keyframe>
</mujoco>
"""

RIGID_SLIDE_BALL = """
<mujoco>
  <worldbody>
    <body name="b1">
      <joint name="s1" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
      <body name="b2">
        <joint name="ball" type="ball"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="0.1 0.1 0.1"/>
        <body name="b3" pos="0 0 -1">
          <joint name="h3" axis="0 1 0"/>
          <inertial pos="0 0 -0.5" mass="1" diaginertia="0.1 0.1 0.1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

URDF_2LINK = """<?xml version="1.0"?>
<robot name="urdf2">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 1"/><axis xyz="0 1 0"/></joint>
  <joint name="j2" type="continuous"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 -1"/><axis xyz="0 1 0"/></joint>
</robot>
"""

K = {"j1": 100.0, "j2": 50.0}
J_ROTOR = {"j1": 0.5, "j2": 0.25}
B_MOTOR = 0.1


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture()
def rigid(tmp_path: Path) -> Path:
    return _write(tmp_path, "rigid2.xml", RIGID_2LINK)


@pytest.fixture()
def flexed(rigid: Path, tmp_path: Path) -> mujoco.MjModel:
    out = flexify(rigid, tmp_path / "flex2.xml", stiffness=K, rotor_inertia=J_ROTOR, motor_damping=B_MOTOR)
    return mujoco.MjModel.from_xml_path(str(out))


def _id(m: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    return mujoco.mj_name2id(m, obj, name)


def test_output_has_the_convention(flexed: mujoco.MjModel) -> None:
    m = flexed
    assert m.nq == 4 and m.nu == 2 and m.ntendon == 2 and m.nsensor == 8
    for j in ("j1", "j2"):
        jl = _id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        jr = _id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor")
        assert jr >= 0
        assert m.body_parentid[m.jnt_bodyid[jr]] == m.body_parentid[m.jnt_bodyid[jl]]
        assert m.body(m.jnt_bodyid[jr]).name == f"{j}_rotor_body"
        assert m.dof_armature[m.jnt_dofadr[jr]] == pytest.approx(J_ROTOR[j])
        assert m.dof_damping[m.jnt_dofadr[jr]] == pytest.approx(B_MOTOR)
        assert m.dof_armature[m.jnt_dofadr[jl]] == 0.0  # rigid armature removed from the link joint
        t = _id(m, mujoco.mjtObj.mjOBJ_TENDON, f"{j}_spring")
        assert m.tendon_stiffness[t] == K[j]
        a = _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_motor")
        assert m.actuator_trnid[a, 0] == jr and m.actuator_gear[a, 0] == 1.0 and m.actuator_ctrllimited[a] == 0
        for suffix in ("pos", "vel", "rotor_pos", "rotor_vel"):
            assert _id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{j}_{suffix}") >= 0
    # the rigid model's actuators are gone; link friction stays on the link joint
    assert _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "a1") == -1 and _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "a2") == -1
    assert m.dof_damping[m.jnt_dofadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, "j1")]] == pytest.approx(0.2)
    assert m.names.split(b"\0")[0] == b"flex2"  # renamed after the output file


def test_rotors_are_coaxial_and_keyframe_extended(flexed: mujoco.MjModel) -> None:
    m = flexed
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    for j in ("j1", "j2"):
        jl = _id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        jr = _id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor")
        assert d.qpos[m.jnt_qposadr[jr]] == d.qpos[m.jnt_qposadr[jl]]  # key: zero spring deflection
        np.testing.assert_allclose(d.xaxis[jr], d.xaxis[jl], atol=1e-12)
        np.testing.assert_allclose(d.xanchor[jr], d.xanchor[jl], atol=1e-12)
    np.testing.assert_allclose(d.qpos[m.jnt_qposadr[[0, 1]]], [0.1, 0.5])
    np.testing.assert_allclose(d.qfrc_passive, 0.0, atol=1e-12)


def test_tendon_exerts_k_times_deflection(flexed: mujoco.MjModel) -> None:
    m = flexed
    d = mujoco.MjData(m)
    d.qpos[:] = np.random.default_rng(0).uniform(-1.0, 1.0, m.nq)  # displaced state, zero velocity
    mujoco.mj_forward(m, d)
    for j in ("j1", "j2"):
        jl = _id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        jr = _id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor")
        tau = K[j] * (d.qpos[m.jnt_qposadr[jl]] - d.qpos[m.jnt_qposadr[jr]])
        assert abs(d.qfrc_passive[m.jnt_dofadr[jl]] + tau) < 1e-12
        assert abs(d.qfrc_passive[m.jnt_dofadr[jr]] - tau) < 1e-12


def test_link_dynamics_unchanged(rigid: Path, flexed: mujoco.MjModel) -> None:
    """Link-side M and bias forces equal the rigid model's (without its armature), rotors at rest."""
    spec = mujoco.MjSpec.from_file(str(rigid))
    spec.joint("j1").armature = 0.0
    r = spec.compile()
    dr, df = mujoco.MjData(r), mujoco.MjData(flexed)
    q = np.array([0.3, -0.7])
    qd = np.array([0.5, 1.1])
    dr.qpos[:], dr.qvel[:] = q, qd
    links = [flexed.jnt_dofadr[_id(flexed, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ("j1", "j2")]
    df.qpos[links], df.qvel[links] = q, qd
    mujoco.mj_forward(r, dr)
    mujoco.mj_forward(flexed, df)
    Mr, Mf = np.zeros((2, 2)), np.zeros((4, 4))
    mujoco.mj_fullM(r, dr, Mr)
    mujoco.mj_fullM(flexed, df, Mf)
    # the 1e-6 kg rotor body of j2 rides on link 1, 1 m from j1: it adds about 1e-6 kg m^2 (and its weight)
    np.testing.assert_allclose(Mf[np.ix_(links, links)], Mr, atol=2e-6)
    np.testing.assert_allclose(df.qfrc_bias[links], dr.qfrc_bias, atol=2e-5)


def test_subset_of_joints_and_float_parameters(rigid: Path, tmp_path: Path) -> None:
    out = flexify(rigid, tmp_path / "flex_j2.xml", stiffness=80.0, rotor_inertia=0.1, joints=["j2"],
                  weld_rigid=False)
    m = mujoco.MjModel.from_xml_path(str(out))
    assert _id(m, mujoco.mjtObj.mjOBJ_JOINT, "j2_rotor") >= 0
    assert _id(m, mujoco.mjtObj.mjOBJ_JOINT, "j1_rotor") == -1
    assert _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "a1") >= 0  # untouched joint keeps its actuator
    assert _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "a2") == -1


def test_joints_not_chosen_are_welded_by_default(rigid: Path, tmp_path: Path) -> None:
    """The default welds j1 (and its actuator a1): the output is a complete flexible-joint model for fjr run."""
    from fjr_mujoco.flexify import build_flexible
    from fjr_mujoco.robot import load_robot

    rep = build_flexible(rigid, tmp_path / "flex_j2.xml", stiffness=80.0, rotor_inertia=0.1, joints=["j2"])
    assert rep.joints == ("j2",) and rep.rigid == (("j1", "not chosen by --joints"),)
    m = mujoco.MjModel.from_xml_path(str(rep.path))
    assert _id(m, mujoco.mjtObj.mjOBJ_JOINT, "j1") == -1 and _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "a1") == -1
    assert load_robot(rep.path).joint_names == ("j2",)


def test_timestep_and_header(rigid: Path, tmp_path: Path) -> None:
    out = flexify(rigid, tmp_path / "f.xml", stiffness=K, rotor_inertia=J_ROTOR, timestep=2e-4, header="made here")
    assert out.read_text().startswith("<!--\nmade here\n-->")
    assert mujoco.MjModel.from_xml_path(str(out)).opt.timestep == 2e-4


def test_urdf_input(tmp_path: Path) -> None:
    src = _write(tmp_path, "arm.urdf", URDF_2LINK)
    out = flexify(src, tmp_path / "arm_flex.xml", stiffness=K, rotor_inertia=J_ROTOR)
    m = mujoco.MjModel.from_xml_path(str(out))
    for j in ("j1", "j2"):
        assert _id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_rotor") >= 0
        assert _id(m, mujoco.mjtObj.mjOBJ_TENDON, f"{j}_spring") >= 0
    d = mujoco.MjData(m)
    d.qpos[:] = np.random.default_rng(1).uniform(-1.0, 1.0, m.nq)
    mujoco.mj_forward(m, d)
    jl, jr = (_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ("j1", "j1_rotor"))
    tau = K["j1"] * (d.qpos[m.jnt_qposadr[jl]] - d.qpos[m.jnt_qposadr[jr]])
    assert abs(d.qfrc_passive[m.jnt_dofadr[jl]] + tau) < 1e-12


# ------------------------------------------------------------------------------------------------ invalid inputs


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"input file '.*nope\.xml' does not exist"):
        flexify(tmp_path / "nope.xml", tmp_path / "o.xml", stiffness=1.0, rotor_inertia=1.0)


def test_not_xml(tmp_path: Path) -> None:
    src = _write(tmp_path, "arm.txt", "just text, no xml")
    with pytest.raises(ValueError, match=r"arm\.txt' is not an XML file.*MJCF.*URDF"):
        flexify(src, tmp_path / "o.xml", stiffness=1.0, rotor_inertia=1.0)


def test_xml_but_not_mjcf_or_urdf(tmp_path: Path) -> None:
    src = _write(tmp_path, "page.xml", "<html><body/></html>")
    with pytest.raises(ValueError, match=r"page\.xml' has root element <html>; expected MJCF"):
        flexify(src, tmp_path / "o.xml", stiffness=1.0, rotor_inertia=1.0)


def test_mjcf_that_does_not_load(tmp_path: Path) -> None:
    src = _write(tmp_path, "bad.xml", "<mujoco><worldbody><body><joint type='nonsense'/></body></worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"MuJoCo could not load '.*bad\.xml'"):
        flexify(src, tmp_path / "o.xml", stiffness=1.0, rotor_inertia=1.0)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"stiffness": 0.0, "rotor_inertia": 1.0}, r"stiffness for joint 'j1' must be finite and > 0 \[N m/rad\]"),
        ({"stiffness": -5.0, "rotor_inertia": 1.0}, r"stiffness for joint 'j1' must be finite and > 0"),
        ({"stiffness": {"j1": 1.0, "j2": -1.0}, "rotor_inertia": 1.0}, r"stiffness for joint 'j2' must be"),
        ({"stiffness": float("nan"), "rotor_inertia": 1.0}, r"stiffness for joint 'j1' must be finite"),
        ({"stiffness": 1.0, "rotor_inertia": 0.0}, r"rotor_inertia for joint 'j1' must be finite and > 0 \[kg m"),
        ({"stiffness": 1.0, "rotor_inertia": 1.0, "motor_damping": -0.1}, r"motor_damping for joint 'j1'.*>= 0"),
        ({"stiffness": "100", "rotor_inertia": 1.0}, r"stiffness for joint 'j1' must be a number"),
        ({"stiffness": {"j1": 1.0}, "rotor_inertia": 1.0}, r"stiffness has no value for joint\(s\) \['j2'\]"),
        (
            {"stiffness": {"j1": 1.0, "j2": 1.0, "j9": 1.0}, "rotor_inertia": 1.0},
            r"stiffness names joint\(s\) \['j9'\]",
        ),
        ({"stiffness": 1.0, "rotor_inertia": 1.0, "joints": ["j3"]}, r"no joint named 'j3'; hinge joints are: j1, j2"),
        ({"stiffness": 1.0, "rotor_inertia": 1.0, "joints": ["j1", "j1"]}, r"joint 'j1' is listed twice"),
        ({"stiffness": 1.0, "rotor_inertia": 1.0, "joints": []}, r"joints is empty"),
        ({"stiffness": 1.0, "rotor_inertia": 1.0, "timestep": 0.0}, r"timestep must be a finite number > 0"),
    ],
)
def test_invalid_parameters(rigid: Path, tmp_path: Path, kwargs: dict, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        flexify(rigid, tmp_path / "o.xml", **kwargs)
    assert not (tmp_path / "o.xml").exists()


@pytest.mark.parametrize(("joint", "kind"), [("s1", "slide"), ("ball", "ball")])
def test_non_hinge_joint_rejected(tmp_path: Path, joint: str, kind: str) -> None:
    src = _write(tmp_path, "mixed.xml", RIGID_SLIDE_BALL)
    with pytest.raises(ValueError, match=rf"joint '{joint}' in '.*mixed\.xml' is a {kind} joint; only hinge"):
        flexify(src, tmp_path / "o.xml", stiffness=1.0, rotor_inertia=1.0, joints=[joint])
    # joints=None takes the hinge only
    out = flexify(src, tmp_path / "o.xml", stiffness=1.0, rotor_inertia=1.0)
    m = mujoco.MjModel.from_xml_path(str(out))
    assert [m.joint(i).name for i in range(m.njnt) if m.joint(i).name.endswith("_rotor")] == ["h3_rotor"]


def test_already_flexible_rejected(rigid: Path, tmp_path: Path) -> None:
    out = flexify(rigid, tmp_path / "flex.xml", stiffness=1.0, rotor_inertia=1.0)
    with pytest.raises(ValueError, match=r"already has a body named 'j1_rotor_body'"):
        flexify(out, tmp_path / "flex2.xml", stiffness=1.0, rotor_inertia=1.0, joints=["j1"])


# ---------------------------------------------------------------------------------------------- the shipped Panda

PANDA = ROOT / "models" / "panda_flex"


def test_shipped_panda_is_reproducible(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """panda_flex.xml is exactly what make_panda_flex.py writes from panda_rigid.xml."""
    sys.path.insert(0, str(PANDA))
    try:
        import make_panda_flex as maker
    finally:
        sys.path.remove(str(PANDA))
    out = tmp_path / "panda_flex.xml"
    flexify(
        PANDA / "panda_rigid.xml",
        out,
        stiffness=maker.STIFFNESS,
        rotor_inertia=maker.ROTOR_INERTIA,
        motor_damping=maker.MOTOR_DAMPING,
        joints=maker.JOINTS,
        timestep=maker.TIMESTEP,
        header=maker.HEADER,
        torque_limit=maker.TORQUE_LIMIT,
        control_rate=maker.CONTROL_RATE,
    )
    assert out.read_text() == (PANDA / "panda_flex.xml").read_text()


def test_shipped_panda_keeps_published_inertials() -> None:
    rigid = mujoco.MjModel.from_xml_path(str(PANDA / "panda_rigid.xml"))
    flex = mujoco.MjModel.from_xml_path(str(PANDA / "panda_flex.xml"))
    for i in range(1, 8):
        br = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_BODY, f"link{i}")
        bf = mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_BODY, f"link{i}")
        np.testing.assert_allclose(flex.body_mass[bf], rigid.body_mass[br], rtol=1e-5)
        np.testing.assert_allclose(flex.body_ipos[bf], rigid.body_ipos[br], rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(flex.body_inertia[bf], rigid.body_inertia[br], rtol=1e-5)
        jr = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
        jf = mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
        np.testing.assert_array_equal(flex.jnt_range[jf], rigid.jnt_range[jr])
        assert flex.jnt_limited[jf] == 1
        # the rigid model's armature is the flexible model's rotor inertia
        jrot = mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}_rotor")
        np.testing.assert_allclose(flex.dof_armature[flex.jnt_dofadr[jrot]], rigid.dof_armature[jr], rtol=1e-5)


# ------------------------------------------------------------------------------- time step, home, range checks


def test_automatic_timestep_resolves_the_fastest_spring_mode(rigid: Path, tmp_path: Path) -> None:
    from fjr_mujoco.flexify import DT_OMEGA, build_flexible
    from fjr_mujoco.robot import load_robot, spring_mode_max

    rep = build_flexible(rigid, tmp_path / "f.xml", stiffness=K, rotor_inertia=J_ROTOR)
    robot = load_robot(rep.path)
    home = robot.model.key_qpos[0]
    omega = max(spring_mode_max(robot.model, home), robot.fastest_mode())
    assert rep.omega_max == pytest.approx(omega, rel=1e-6)  # 6 written digits
    # rounded down to 2 significant digits: dt * omega in (0.9, 1] * DT_OMEGA
    assert 0.9 * DT_OMEGA < robot.model.opt.timestep * omega <= DT_OMEGA * (1 + 1e-5)
    # a single joint's mode is sqrt(K (1/J + 1/I)): the linearised value agrees for one hinge (j2 welded)
    one = build_flexible(rigid, tmp_path / "g.xml", stiffness=K, rotor_inertia=J_ROTOR, joints=["j1"])
    m = mujoco.MjModel.from_xml_path(str(one.path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    link_inertia = full[0, 0] if m.joint(0).name == "j1" else full[1, 1]
    assert one.omega_max == pytest.approx(np.sqrt(K["j1"] * (1 / J_ROTOR["j1"] + 1 / link_inertia)), rel=1e-4)


def test_given_timestep_too_large_is_warned(rigid: Path, tmp_path: Path) -> None:
    from fjr_mujoco.flexify import build_flexible

    rep = build_flexible(rigid, tmp_path / "f.xml", stiffness=1e6, rotor_inertia=1e-3, timestep=0.01)
    assert any(n.startswith("WARNING: timestep 0.01 s is too large") for n in rep.notes)
    ok = build_flexible(rigid, tmp_path / "f.xml", stiffness=K, rotor_inertia=J_ROTOR, timestep=1e-5)
    assert not any("WARNING" in n for n in ok.notes)


def test_home_keyframe_given_kept_or_midpoints(rigid: Path, tmp_path: Path) -> None:
    from fjr_mujoco.errors import ModelError
    from fjr_mujoco.flexify import build_flexible

    kept = build_flexible(rigid, tmp_path / "a.xml", stiffness=K, rotor_inertia=J_ROTOR)
    assert kept.home_source == "the input's keyframe 'home'" and kept.home.tolist() == [0.1, 0.5]
    given = build_flexible(rigid, tmp_path / "b.xml", stiffness=K, rotor_inertia=J_ROTOR, home=[0.2, -0.3])
    m = mujoco.MjModel.from_xml_path(str(given.path))
    for j, v in (("j1", 0.2), ("j2", -0.3)):  # links and rotors at the same angles
        for name in (j, f"{j}_rotor"):
            assert m.key_qpos[0][m.jnt_qposadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] == pytest.approx(v)
    src = _write(tmp_path, "lim.xml", RIGID_2LINK.replace('axis="0 1 0" armature', 'axis="0 1 0" range="0.5 1.5" '
                                                          'armature').replace('<key name="home" qpos="0.1 0.5"/>',
                                                                              ''))
    mid = build_flexible(src, tmp_path / "c.xml", stiffness=K, rotor_inertia=J_ROTOR)
    assert mid.home.tolist() == [1.0, 0.0] and "midpoints" in mid.home_source
    with pytest.raises(ModelError, match=r"home angle 2 rad of joint 'j1' is outside its range \[0\.5, 1\.5\]"):
        build_flexible(src, tmp_path / "d.xml", stiffness=K, rotor_inertia=J_ROTOR, home=[2.0, 0.0])


def test_reference_leaving_ranges_is_refused(rigid: Path, tmp_path: Path) -> None:
    from fjr_mujoco.errors import ConfigError
    from fjr_mujoco.reference import Sinusoid
    from fjr_mujoco.robot import load_robot

    src = _write(tmp_path, "lim.xml", RIGID_2LINK.replace('axis="0 1 0" armature', 'axis="0 1 0" range="0.5 1.5" '
                                                          'armature').replace('qpos="0.1 0.5"', 'qpos="1.0 0.5"'))
    robot = load_robot(flexify(src, tmp_path / "f.xml", stiffness=K, rotor_inertia=J_ROTOR))
    with pytest.raises(ConfigError, match=r"leaves the range of joint 'j1': it visits \[-0\.5, 0\.5\] rad"):
        robot.check_reference_in_ranges(Sinusoid(2, amplitude=0.5), 10.0)
    centre, _ = robot.home_or_midpoints()
    robot.check_reference_in_ranges(Sinusoid(2, amplitude=0.4, offset=centre), 10.0)


def test_wide_radian_ranges_are_warned(tmp_path: Path) -> None:
    from fjr_mujoco.flexify import build_flexible

    src = _write(tmp_path, "wide.xml", RIGID_2LINK.replace('axis="0 1 0" armature', 'axis="0 1 0" range="-170 170" '
                                                           'armature'))
    rep = build_flexible(src, tmp_path / "f.xml", stiffness=K, rotor_inertia=J_ROTOR)
    assert any("joint 'j1' has range [-170, 170] rad, wider than 2 pi" in n for n in rep.notes)
