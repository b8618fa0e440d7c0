"""Tiny inline MJCF flexible-joint arms for the dynamics and design tests (convention of models/README.md)."""

from __future__ import annotations


def _drive(joints: list[str], stiffness: list[float]) -> str:
    ten = "".join(f'<fixed name="{j}_spring" stiffness="{k}" springlength="0"><joint joint="{j}" coef="1"/>'
                  f'<joint joint="{j}_rotor" coef="-1"/></fixed>' for j, k in zip(joints, stiffness, strict=True))
    act = "".join(f'<motor name="{j}_motor" joint="{j}_rotor" gear="1"/>' for j in joints)
    sen = "".join(f'<jointpos name="{j}_pos" joint="{j}"/><jointvel name="{j}_vel" joint="{j}"/>'
                  f'<jointpos name="{j}_rotor_pos" joint="{j}_rotor"/>'
                  f'<jointvel name="{j}_rotor_vel" joint="{j}_rotor"/>' for j in joints)
    return f"<tendon>{ten}</tendon><actuator>{act}</actuator><sensor>{sen}</sensor>"


_HEAD = '<compiler angle="radian" autolimits="true"/><option timestep="0.001" integrator="Euler"/>'

# Two-link arm in the vertical x-z plane; the rotor of joint1 is a separate child of the world body (a body that
# buildModelFromMJCF would drop), the rotor of joint2 rides on link1 at the elbow. Rotors nearly massless.
TWO_LINK_WORLD_ROTORS = f"""
<mujoco model="two_link_world_rotors">{_HEAD}
  <worldbody>
    <body name="link1" pos="0 0 1">
      <joint name="joint1" type="hinge" axis="0 1 0"/>
      <inertial pos="0.25 0 0" mass="1.5" diaginertia="0.002 0.04 0.04"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="joint2" type="hinge" axis="0 1 0"/>
        <inertial pos="0.2 0 0.01" mass="0.8" diaginertia="0.001 0.012 0.012"/>
      </body>
      <body name="joint2_rotor_body" pos="0.5 -0.08 0">
        <joint name="joint2_rotor" type="hinge" axis="0 1 0" armature="0.3" damping="2"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      </body>
    </body>
    <body name="joint1_rotor_body" pos="0 -0.1 1">
      <joint name="joint1_rotor" type="hinge" axis="0 1 0" armature="0.5" damping="3"/>
      <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
    </body>
  </worldbody>
  {_drive(["joint1", "joint2"], [40, 25])}
</mujoco>"""

# Two-link arm with 0.5 kg axisymmetric rotors (spin axis y): rotor1 on a fixed base body, rotor2 on link1.
# Link joints carry viscous damping and Coulomb friction; joint2 is limited.
TWO_LINK_HEAVY_ROTORS = f"""
<mujoco model="two_link_heavy_rotors">{_HEAD}
  <worldbody>
    <body name="base" pos="0 0 1">
      <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
      <body name="link1">
        <joint name="joint1" type="hinge" axis="0 1 0" damping="0.3" frictionloss="0.1"/>
        <inertial pos="0.2 0 0" mass="1.2" diaginertia="0.002 0.03 0.03"/>
        <body name="link2" pos="0.4 0 0">
          <joint name="joint2" type="hinge" axis="0 1 0" damping="0.2" frictionloss="0.05" range="-2 2"/>
          <inertial pos="0.15 0 0" mass="0.6" diaginertia="0.001 0.008 0.008"/>
        </body>
        <body name="joint2_rotor_body" pos="0.4 -0.07 0">
          <joint name="joint2_rotor" type="hinge" axis="0 1 0" armature="0.1" damping="1.5"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.0008 0.0012 0.0008"/>
        </body>
      </body>
      <body name="joint1_rotor_body" pos="0 -0.08 0">
        <joint name="joint1_rotor" type="hinge" axis="0 1 0" armature="0.2" damping="2"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0008 0.0012 0.0008"/>
      </body>
    </body>
  </worldbody>
  {_drive(["joint1", "joint2"], [60, 30])}
</mujoco>"""

# Spatial three-joint arm (axes z, y, x), rotated body frames, anchors off the body origin (jnt_pos), off-diagonal
# link inertia (iquat); each rotor body duplicates its link body's frame and anchor (co-axial by construction).
THREE_SPATIAL = f"""
<mujoco model="three_spatial">{_HEAD}
  <worldbody>
    <body name="link1" pos="0.1 0 0.8" quat="0.9659 0 0 0.2588">
      <joint name="joint1" type="hinge" axis="0 0 1" pos="0 0 0.05"/>
      <inertial pos="0.02 0.01 0.15" quat="0.9 0.3 0.2 0.1" mass="2" diaginertia="0.03 0.025 0.01"/>
      <body name="link2" pos="0 0 0.3" quat="0.9239 0.3827 0 0">
        <joint name="joint2" type="hinge" axis="0 1 0" pos="0.01 0 0"/>
        <inertial pos="0.2 0.02 0" quat="0.8 0.1 0.5 0.3" mass="1" diaginertia="0.02 0.015 0.006"/>
        <body name="link3" pos="0.4 0 0" quat="0.7071 0 0.7071 0">
          <joint name="joint3" type="hinge" axis="1 0 0" pos="0 0.02 0"/>
          <inertial pos="0.05 0.1 0.02" quat="0.6 0.4 0.4 0.57" mass="0.5" diaginertia="0.004 0.003 0.002"/>
        </body>
        <body name="joint3_rotor_body" pos="0.4 0 0" quat="0.7071 0 0.7071 0">
          <joint name="joint3_rotor" type="hinge" axis="1 0 0" pos="0 0.02 0" armature="0.05" damping="0.5"/>
          <inertial pos="0 0.02 0" mass="0.2" diaginertia="0.0004 0.0002 0.0002"/>
        </body>
      </body>
      <body name="joint2_rotor_body" pos="0 0 0.3" quat="0.9239 0.3827 0 0">
        <joint name="joint2_rotor" type="hinge" axis="0 1 0" pos="0.01 0 0" armature="0.1" damping="1"/>
        <inertial pos="0.01 0 0" mass="0.3" diaginertia="0.0003 0.0006 0.0003"/>
      </body>
    </body>
    <body name="joint1_rotor_body" pos="0.1 0 0.8" quat="0.9659 0 0 0.2588">
      <joint name="joint1_rotor" type="hinge" axis="0 0 1" pos="0 0 0.05" armature="0.2" damping="2"/>
      <inertial pos="0 0 0.05" mass="0.4" diaginertia="0.0005 0.0005 0.001"/>
    </body>
  </worldbody>
  {_drive(["joint1", "joint2", "joint3"], [80, 50, 20])}
</mujoco>"""

INLINE = {"two_link_world_rotors": TWO_LINK_WORLD_ROTORS, "two_link_heavy_rotors": TWO_LINK_HEAVY_ROTORS,
          "three_spatial": THREE_SPATIAL}


#: RunSpec settings of the claims measured before the arms had a control rate and the models a torque rating (the
#: controller at every physics step, no torque limit); each test that uses them states its claim at those settings.
#: The arms at their real rate and rating: tests/test_real_drives.py and docs/results/real_drives.md.
IDEAL_DRIVE = {"control_rate": float("inf"), "torque_limit": "none"}


def unrated(robot):
    """The robot with its motors' rating lifted (MuJoCo then clamps nothing): the setting of the claims above."""
    return robot.with_torque_limit(float("inf"))
