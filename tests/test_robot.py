"""The flexible-joint convention: shipped models load; every way of breaking it is refused with a clear message."""

import re

import mujoco
import numpy as np
import pytest

from fjr_mujoco.errors import ConventionError, ModelError, ModelNotFoundError
from fjr_mujoco.robot import available_models, load_robot, resolve_model_path, robot_from_xml_string

GOOD = """
<mujoco>
  <worldbody>
    <body name="base">
      <body name="link">
        <joint name="j" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="0.1 0.1 0.01"/>
      </body>
      <body name="rotor">
        <joint name="j_rotor" type="hinge" axis="0 1 0" armature="0.5"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="j_spring" stiffness="10" springlength="0">
      <joint joint="j" coef="1"/><joint joint="j_rotor" coef="-1"/>
    </fixed>
  </tendon>
  <actuator><motor name="j_motor" joint="j_rotor"/></actuator>
  <sensor>
    <jointpos name="j_pos" joint="j"/><jointvel name="j_vel" joint="j"/>
    <jointpos name="j_rotor_pos" joint="j_rotor"/><jointvel name="j_rotor_vel" joint="j_rotor"/>
  </sensor>
</mujoco>
"""


def test_good_inline_model_loads():
    r = robot_from_xml_string(GOOD)
    assert r.joint_names == ("j",)
    np.testing.assert_allclose(r.stiffness, [10.0])
    np.testing.assert_allclose(r.rotor_inertia, [0.5], atol=1e-8)  # armature + 1e-9 body inertia


@pytest.mark.parametrize("name", available_models())
def test_every_shipped_model_follows_the_convention(name):
    r = load_robot(name)
    assert r.n >= 1
    assert np.all(r.stiffness > 0) and np.all(r.rotor_inertia > 0)


BREAKS = [
    ("missing rotor", lambda s: s.replace('<joint name="j_rotor" type="hinge" axis="0 1 0" armature="0.5"/>', "")
     .replace('<joint joint="j_rotor" coef="-1"/>', "").replace('<motor name="j_motor" joint="j_rotor"/>', "")
     .replace('<jointpos name="j_rotor_pos" joint="j_rotor"/><jointvel name="j_rotor_vel" joint="j_rotor"/>', ""),
     ConventionError, "joint 'j'.*(missing rotor joint 'j_rotor'|tendon)"),
    ("missing tendon", lambda s: re.sub(r"<tendon>.*</tendon>", "", s, flags=re.S), ConventionError,
     "joint 'j': missing fixed tendon 'j_spring'"),
    ("wrong tendon sign", lambda s: s.replace('coef="-1"', 'coef="1"'), ConventionError,
     "tendon 'j_spring' must be a fixed tendon with coef \\+1 on 'j' and -1 on 'j_rotor'"),
    ("zero stiffness", lambda s: s.replace('stiffness="10"', 'stiffness="0"'), ConventionError,
     "tendon 'j_spring': stiffness must be > 0"),
    ("spring length", lambda s: s.replace('springlength="0"', 'springlength="0.1"'), ConventionError,
     "springlength must be 0"),
    ("zero rotor inertia", lambda s: s.replace('armature="0.5"', 'armature="0"'), ConventionError,
     "rotor joint 'j_rotor': rotor inertia \\(armature\\) must be > 0"),
    ("missing motor", lambda s: s.replace('<motor name="j_motor" joint="j_rotor"/>', ""), ConventionError,
     "joint 'j': missing motor actuator 'j_motor'"),
    ("motor on link joint", lambda s: s.replace('<motor name="j_motor" joint="j_rotor"/>',
                                                '<motor name="j_motor" joint="j"/>'), ConventionError,
     "actuator 'j_motor' acts on link joint 'j'"),
    ("missing sensor", lambda s: s.replace('<jointvel name="j_rotor_vel" joint="j_rotor"/>', ""), ConventionError,
     "joint 'j': missing sensor 'j_rotor_vel'"),
    ("sensor of wrong joint", lambda s: s.replace('<jointpos name="j_pos" joint="j"/>',
                                                  '<jointpos name="j_pos" joint="j_rotor"/>'), ConventionError,
     "sensor 'j_pos' must be a jointpos sensor of joint 'j'"),
    ("rotor not co-axial", lambda s: s.replace('name="j_rotor" type="hinge" axis="0 1 0"',
                                               'name="j_rotor" type="hinge" axis="1 0 0"'), ConventionError,
     "rotor joint 'j_rotor' is not co-axial"),
    ("orphan rotor", lambda s: s.replace('name="j_rotor" type="hinge"', 'name="k_rotor" type="hinge"')
     .replace('joint="j_rotor"', 'joint="k_rotor"'), ConventionError, "rotor joint 'k_rotor' has no link joint 'k'"),
    ("slide joint", lambda s: s.replace('<joint name="j" type="hinge"', '<joint name="j" type="slide"'),
     ConventionError, "joint 'j' is a slide joint"),
    ("malformed XML", lambda s: s.replace("</worldbody>", ""), ModelError, "MuJoCo could not load the model"),
]


@pytest.mark.parametrize("label,edit,exc,match", BREAKS, ids=[b[0] for b in BREAKS])
def test_convention_breaks_are_refused(label, edit, exc, match):
    with pytest.raises(exc, match=match):
        robot_from_xml_string(edit(GOOD))


def test_no_flexible_joints():
    with pytest.raises(ConventionError, match="no flexible joints found"):
        robot_from_xml_string("<mujoco><worldbody><body><geom size='0.1'/></body></worldbody></mujoco>")


def test_unknown_model_lists_choices():
    with pytest.raises(ModelNotFoundError, match="model 'no_such_robot' is neither.*available models: .*single_link"):
        resolve_model_path("no_such_robot")


def test_malformed_file_names_the_file(tmp_path):
    p = tmp_path / "broken.xml"
    p.write_text("<mujoco><worldbody>")
    with pytest.raises(ModelError, match=re.escape(str(p))):
        load_robot(p)


def test_single_link_parameters(single_link):
    # the paper's case a, read back from the compiled model
    r = single_link
    np.testing.assert_allclose(r.stiffness, [5.0])
    np.testing.assert_allclose(r.rotor_inertia, [1.0], atol=1e-8)  # armature 1 + rotor body 1e-9
    np.testing.assert_allclose(r.motor_damping, [4.0])
    np.testing.assert_allclose(r.link_mass_matrix(np.array([0.7])), [[1.0]], atol=1e-12)
    d = mujoco.MjData(r.model)
    d.qpos[r.link_qpos] = 0.7
    d.qpos[r.rotor_qpos] = 0.7
    mujoco.mj_forward(r.model, d)
    np.testing.assert_allclose(d.qfrc_bias[r.link_dof], [3.0 * np.sin(0.7)], rtol=1e-12)  # Mgl sin q1
