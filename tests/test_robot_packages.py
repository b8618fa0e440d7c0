"""Real arms from robot packages (issue 13): `fjr flexify` on the URDFs of example-robot-data.

Each failure a new user met is a test here: package:// meshes, .dae meshes, finger joints, no time step, no
`home`, ranges in degrees, silent default drive values. The flexified UR5 and Panda are checked against Pinocchio's
rigid model built from the same URDF (rotors locked), and a short `fjr run` on each exits 0 with finite metrics.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fjr_mujoco.cli import main
from fjr_mujoco.errors import ConfigError, ModelError
from fjr_mujoco.flexify import DT_OMEGA, ROBOTS_TOML, build_flexible, load_drives
from fjr_mujoco.packages import PackageNotFoundError, package_folders, resolve_uri
from fjr_mujoco.robot import index_robot, load_robot, spring_mode_max
from fjr_mujoco.simulate import check_timestep

try:
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - it is in the test extra
    pytest.skip("example-robot-data is not installed (pip install 'fjr_mujoco[test]')", allow_module_level=True)

ERD = "package://example-robot-data/robots"
UR5_URDF = f"{ERD}/ur_description/urdf/ur5_robot.urdf"
PANDA_URDF = f"{ERD}/panda_description/urdf/panda.urdf"
KINOVA_URDF = f"{ERD}/kinova_description/robots/kinova.urdf"
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def _urdf(uri: str) -> Path:
    return resolve_uri(uri, Path("."), package_folders())


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict[str, Path]:
    """`fjr flexify --robot NAME OUT` for ur5, panda and z1: the scene.xml of each (no hand edits)."""
    out = {}
    for name in ("ur5", "panda", "z1"):
        folder = tmp_path_factory.mktemp(name)
        assert main(["flexify", "--robot", name, str(folder / f"{name}.xml")]) == 0
        out[name] = folder / "scene.xml"
    return out


# ------------------------------------------------------------------------------------ package:// resolution


def test_installed_distribution_share_folder_resolves_example_robot_data() -> None:
    path = _urdf(UR5_URDF)
    assert path.is_file() and path.parts[-4:] == ("robots", "ur_description", "urdf", "ur5_robot.urdf")


def test_package_path_ros_package_path_and_ament_prefix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "src" / "my_arm" / "meshes").mkdir(parents=True)
    (tmp_path / "src" / "my_arm" / "meshes" / "a.stl").write_text("solid a\nendsolid a\n")
    (tmp_path / "prefix" / "share" / "other_arm").mkdir(parents=True)
    (tmp_path / "prefix" / "share" / "other_arm" / "b.stl").write_text("solid b\nendsolid b\n")
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    with pytest.raises(PackageNotFoundError, match=r"mesh 'package://my_arm/meshes/a\.stl': package 'my_arm' has no"
                                                   r" such file in any searched folder: .*cmeel\.prefix/share/my_arm"):
        resolve_uri("package://my_arm/meshes/a.stl", tmp_path, package_folders())
    found = resolve_uri("package://my_arm/meshes/a.stl", tmp_path, package_folders([tmp_path / "src"]))
    assert found == tmp_path / "src" / "my_arm" / "meshes" / "a.stl"
    # the folder named like the package works too, as with ROS_PACKAGE_PATH
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "src" / "my_arm"))
    assert resolve_uri("package://my_arm/meshes/a.stl", tmp_path, package_folders()) == found
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    assert resolve_uri("package://other_arm/b.stl", tmp_path, package_folders()).name == "b.stl"


def test_flexify_reports_an_unresolvable_mesh_uri(tmp_path: Path) -> None:
    text = _urdf(UR5_URDF).read_text().replace("package://example-robot-data/", "package://no_such_pkg/")
    src = tmp_path / "ur5_moved.urdf"
    src.write_text(text)
    argv = ["flexify", str(src), str(tmp_path / "o" / "ur5.xml"), "--robot", "ur5"]
    with pytest.raises(PackageNotFoundError, match=r"package://no_such_pkg/robots/ur_description/meshes/ur5/"
                                                   r"collision/\w+\.stl'.*searched folder"):
        build_flexible(src, tmp_path / "o" / "ur5.xml", stiffness=1e4, rotor_inertia=1.0)
    assert main(argv) == 2


# ---------------------------------------------------------------------------------------------------- meshes


def test_dae_meshes_are_converted_and_the_arm_loads(tmp_path: Path) -> None:
    """Kinova names only .dae meshes (MuJoCo: 'no decoder found'): they are converted to STL beside the output."""
    rep = build_flexible(_urdf(KINOVA_URDF), tmp_path / "kinova.xml", stiffness=1e4, rotor_inertia=1.0, scene=True)
    note = next(n for n in rep.notes if n.startswith("converted"))
    assert "base.dae" in note
    stls = sorted((tmp_path / "kinova_meshes").glob("*.stl"))
    assert len(stls) >= 6
    robot = load_robot(rep.scene)
    assert robot.n == 6
    assert robot.model.nmesh == len(stls)  # the converted meshes are the ones used


def test_unreadable_mesh_is_replaced_and_inertials_are_kept(tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "broken.dae").write_text("<COLLADA>not a mesh")
    urdf = """<robot name="one"><link name="base"/>
      <link name="l1"><inertial><origin xyz="0 0 -0.5"/><mass value="2"/>
        <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.01"/></inertial>
        <collision><geometry><mesh filename="m/broken.dae"/></geometry></collision></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    src = tmp_path / "one.urdf"
    src.write_text(urdf)
    rep = build_flexible(src, tmp_path / "out" / "one.xml", stiffness=100.0, rotor_inertia=0.1)
    assert any(n.startswith("WARNING: replaced") and "m/broken.dae" in n for n in rep.notes)
    m = mujoco.MjModel.from_xml_path(str(rep.path))
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "l1")
    assert m.body_mass[b] == 2.0 and m.nmesh == 0  # dynamics from <inertial>, geometry a placeholder


# -------------------------------------------------------------------------------------- joints left rigid


def test_panda_fingers_are_left_rigid_by_default(made: dict[str, Path]) -> None:
    robot = load_robot(made["panda"])  # fjr run used to refuse: "joint 'panda_finger_joint1' is a slide joint"
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    for f in PANDA_FINGERS:
        assert mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_JOINT, f) == -1
    assert robot.model.neq == 0  # the finger mimic constraint went with the fingers


def test_cli_joints_and_exclude_patterns(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "p" / "panda.xml"
    # robots.toml's values for the excluded joints are not used
    assert main(["flexify", "--robot", "panda", str(out), "--exclude", "panda_joint[67]"]) == 0
    assert "panda_joint6 (excluded by 'panda_joint[67]')" in capsys.readouterr().out
    assert load_robot(out.parent).joint_names == tuple(f"panda_joint{i}" for i in range(1, 6))
    assert main(["flexify", "--robot", "panda", str(out), "--joints", "panda_joint[1-5]", "--stiffness", "2e4",
                 "--rotor-inertia", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "left rigid" in text and "panda_joint6 (not chosen by --joints)" in text and "panda_finger_joint1" in text
    assert load_robot(out.parent).joint_names == tuple(f"panda_joint{i}" for i in range(1, 6))
    assert main(["flexify", "--robot", "panda", str(out), "--joints", "elbow*", "--stiffness", "1",
                 "--rotor-inertia", "1"]) == 2
    assert "joints pattern 'elbow*' matches no joint" in capsys.readouterr().err


# --------------------------------------------------------------------------------- ready to run: dt, home, scene


@pytest.mark.parametrize("name", ["ur5", "panda", "z1"])
def test_output_has_time_step_from_fastest_mode_and_home_inside_ranges(made: dict[str, Path], name: str) -> None:
    robot = load_robot(made[name])
    dt = robot.model.opt.timestep
    home, source = robot.home_or_midpoints()
    assert source == "the model's keyframe 'home'"
    r = robot.ranges()
    assert np.all((home >= r[:, 0]) & (home <= r[:, 1]))
    qpos = robot.model.key_qpos[mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_KEY, "home")]
    omega = max(spring_mode_max(robot.model, qpos), robot.fastest_mode())
    # dt = DT_OMEGA / omega rounded down to 2 significant digits: within 10 % below the bound (6 digits written)
    assert 0.9 * DT_OMEGA <= dt * omega <= DT_OMEGA * (1 + 1e-5)
    assert check_timestep(robot) <= 0.2  # what fjr run checks
    assert dt != 0.002  # MuJoCo's default, which the URDFs had


def test_scene_front_camera_frames_the_arm(made: dict[str, Path]) -> None:
    """Every body of the UR5 at 'home' projects inside the front camera's image (fovy 45 deg, 4:3 frame)."""
    m = mujoco.MjModel.from_xml_path(str(made["ur5"]))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(m, d)
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "front")
    assert cam >= 0
    rot = d.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards)
    tan_y = math.tan(math.radians(m.cam_fovy[cam] / 2))
    heights = []
    for b in range(1, m.nbody):
        p = rot.T @ (d.xpos[b] - d.cam_xpos[cam])
        depth = -p[2]
        assert depth > 0
        assert abs(p[1] / depth) < tan_y and abs(p[0] / depth) < tan_y * 4 / 3
        heights.append(p[1] / depth / tan_y)  # -1 bottom edge, +1 top edge
    widths = [(rot.T @ (d.xpos[b] - d.cam_xpos[cam]))[0] for b in range(1, m.nbody)]
    # and it is not a speck: the arm's bodies span at least a fifth of the frame's height or width
    span_h = (max(heights) - min(heights)) / 2
    depth0 = -(rot.T @ (d.xpos[1] - d.cam_xpos[cam]))[2]
    span_w = (max(widths) - min(widths)) / depth0 / (2 * tan_y * 4 / 3)
    assert max(span_h, span_w) > 0.2, (span_h, span_w)


# ------------------------------------------------------------------------------ link dynamics against Pinocchio

# MuJoCo's XML writer keeps 6 significant digits (relative <= 5e-6 per number) and each rotor body adds 1e-6 kg at
# <= 1.2 m from the axes: both stay below 3e-5 kg m^2 in M and 3e-4 N m in C q' + h for these arms (observed: 5e-6
# and 7e-5); link masses 1 % off give errors at least ten times larger (checked below).
M_ATOL = 3e-5
BIAS_ATOL = 3e-4


def _pinocchio_rigid(uri: str, lock: tuple[str, ...]):
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(_urdf(uri)))
    if lock:
        model = pin.buildReducedModel(model, [model.getJointId(j) for j in lock], pin.neutral(model))
    return model


def _compare(robot, pm, rng):
    import pinocchio as pin

    pdata = pm.createData()
    names = tuple(pm.names[i] for i in range(1, pm.njoints))
    assert names == robot.joint_names
    lim = robot.ranges()
    worst_m, worst_b = 0.0, 0.0
    for _ in range(4):
        q = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi))
        v = rng.uniform(-1.0, 1.0, robot.n)
        mp = pin.crba(pm, pdata, q)
        mp = np.triu(mp) + np.triu(mp, 1).T
        bp = pin.rnea(pm, pdata, q, v, np.zeros(robot.n))
        d = mujoco.MjData(robot.model)
        d.qpos[robot.link_qpos] = q
        d.qpos[robot.rotor_qpos] = q  # rotors locked: at the link angles, at rest
        d.qvel[robot.link_dof] = v
        mujoco.mj_forward(robot.model, d)
        full = np.zeros((robot.model.nv, robot.model.nv))
        mujoco.mj_fullM(robot.model, d, full)
        worst_m = max(worst_m, float(np.abs(full[np.ix_(robot.link_dof, robot.link_dof)] - mp).max()))
        worst_b = max(worst_b, float(np.abs(d.qfrc_bias[robot.link_dof] - bp).max()))
    return worst_m, worst_b


@pytest.mark.parametrize(("name", "uri", "lock"), [("ur5", UR5_URDF, ()), ("panda", PANDA_URDF, PANDA_FINGERS)])
def test_link_dynamics_equal_the_rigid_urdf(made: dict[str, Path], name: str, uri: str, lock: tuple) -> None:
    robot = load_robot(made[name])
    pm = _pinocchio_rigid(uri, lock)
    dm, db = _compare(robot, pm, np.random.default_rng(13))
    assert dm < M_ATOL and db < BIAS_ATOL, (dm, db)
    # the check fails on a wrong plant: every link one per cent heavier in the reference
    for i in range(1, pm.njoints):
        inertia = pm.inertias[i]
        inertia.mass = inertia.mass * 1.01
        pm.inertias[i] = inertia
    dm_bad, db_bad = _compare(robot, pm, np.random.default_rng(13))
    assert dm_bad > 10 * M_ATOL or db_bad > 10 * BIAS_ATOL, (dm_bad, db_bad)


# --------------------------------------------------------------------------------------------- a short run


@pytest.mark.parametrize(("name", "extra"), [("ur5", ["--initial", "reference"]), ("panda", [])])
def test_short_fjr_run_exits_0_with_finite_metrics(made: dict[str, Path], tmp_path: Path, name: str,
                                                   extra: list[str]) -> None:
    """fjr run's suggested gains need dt ~1e-8 s on these arms (it lowers dt itself): 1e-4 s is ~1e4 steps.
    UR5 uses --initial reference: the consistent-initial-state solver does not converge there (reported)."""
    out = tmp_path / "run"
    assert main(["run", str(made[name].parent), "--duration", "1e-4", "--transient", "0", "--out", str(out),
                 *extra]) == 0
    met = json.loads((out / "metrics.json").read_text())
    for key in ("max_abs_error", "rms_error", "peak_torque"):
        assert math.isfinite(met[key]), (key, met[key])


# ------------------------------------------------------------------------------------ the other failures


DEGREE_MJCF = """<mujoco><worldbody><body name="a" pos="0 0 1">
<joint name="{j}" type="hinge" axis="0 1 0" range="-3 3" limited="true"/>
<geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="2"/></body></worldbody></mujoco>"""


def test_degree_looking_ranges_are_refused_naming_the_joint(tmp_path: Path) -> None:
    src = tmp_path / "deg.xml"
    src.write_text(DEGREE_MJCF.format(j="shoulder"))
    with pytest.raises(ModelError, match=r"joint 'shoulder' has range=\"-3 3\" and the model reads angles in "
                                         r"degrees.*\[-0\.05236, 0\.05236\] rad.*angle=\"radian\""):
        build_flexible(src, tmp_path / "f.xml", stiffness=100.0, rotor_inertia=0.1)
    # the same arm in radians passes, and load_robot refuses the degree one too
    rad = tmp_path / "rad.xml"
    rad.write_text(DEGREE_MJCF.format(j="shoulder").replace("<mujoco>", '<mujoco><compiler angle="radian"/>'))
    rep = build_flexible(rad, tmp_path / "f.xml", stiffness=100.0, rotor_inertia=0.1)
    assert load_robot(rep.path).ranges().tolist() == [[-3.0, 3.0]]
    flex_deg = tmp_path / "f_deg.xml"
    flex_deg.write_text(rep.path.read_text().replace('angle="radian"', 'angle="degree"'))
    with pytest.raises(ModelError, match=r"joint 'shoulder' has range"):
        load_robot(flex_deg)


def test_midpoints_without_home_and_reference_leaving_the_ranges(made: dict[str, Path]) -> None:
    spec = mujoco.MjSpec.from_file(str(made["panda"]))
    for k in list(spec.keys):
        spec.delete(k)
    robot = index_robot(spec.compile(), None)
    centre, source = robot.home_or_midpoints()
    assert "midpoints" in source
    np.testing.assert_allclose(centre[3], 0.5 * (-3.0718 + -0.0698), atol=1e-9)  # panda_joint4
    with pytest.raises(ConfigError, match=r"leaves the range of joint 'panda_joint4': it visits \[-0\.5, 0\.5\] rad, "
                                          r"the range is \[-3\.072, -0\.0698\] rad"):
        robot.check_in_ranges(np.full(7, -0.5), np.full(7, 0.5))  # sinusoids of amplitude 0.5 about q = 0
    robot.check_in_ranges(centre - 0.5, centre + 0.5)


def test_no_drive_values_is_an_error_not_k_100(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["flexify", str(_urdf(UR5_URDF)), str(tmp_path / "ur5.xml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no drive values for stiffness and rotor_inertia" in err and "--robot" in err
    assert not (tmp_path / "ur5.xml").exists()


def test_robots_toml_has_sourced_values_for_ur5_panda_z1() -> None:
    for name in ("ur5", "panda", "z1"):
        cfg = load_drives(ROBOTS_TOML, name)
        assert cfg["urdf"].startswith("package://") and len(cfg["sources"]) > 100
        assert all(v > 0 for v in cfg["stiffness"].values()) and all(v > 0 for v in cfg["rotor_inertia"].values())
    with pytest.raises(ConfigError, match=r"robot 'ur10' is not in .*robots\.toml'; robots there: panda, ur5, z1"):
        load_drives(ROBOTS_TOML, "ur10")


def test_run_builder_centres_on_midpoints_and_refuses_a_reference_outside_the_ranges(
        made: dict[str, Path], tmp_path: Path) -> None:
    """fjr run on a model without 'home' (the Panda URDF flexified, keyframe removed) centres the reference on the
    joint-range midpoints and says so; a reference about q = 0 is refused naming panda_joint4 and its range."""
    from fjr_mujoco.run import ReferenceSpec, RunSpec, plan_run

    text = made["panda"].with_name("panda.xml").read_text()
    start, end = text.index("<keyframe>"), text.index("</keyframe>") + len("</keyframe>")
    (made["panda"].parent / "panda_nohome.xml").write_text(text[:start] + text[end:])
    scene = made["panda"].with_name("scene_nohome.xml")
    scene.write_text(made["panda"].read_text().replace('file="panda.xml"', 'file="panda_nohome.xml"'))
    plan = plan_run(RunSpec.from_options(model=str(scene), duration=1e-4, gains="printed", initial="reference"))
    assert any("about the joint-range midpoints (the model has no keyframe 'home'" in n for n in plan.notes)
    np.testing.assert_allclose(plan.reference(0.0).qd[3] - 0.5 * math.sin(3 * math.pi / 4),
                               0.5 * (-3.0718 - 0.0698), atol=1e-9)
    with pytest.raises(ConfigError, match=r"leaves the range of joint 'panda_joint4': it visits \[-0\.5, 0\.5\] rad, "
                                          r"the range is \[-3\.072, -0\.0698\] rad"):
        plan_run(RunSpec.from_options(model=str(scene), duration=1e-4, gains="printed", initial="reference",
                                      reference=ReferenceSpec(offset=(0.0,) * 7)))
