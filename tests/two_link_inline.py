"""A small two-link planar flexible-joint arm as inline MJCF (for tests, until models/two_link_planar lands).

Links: 0.5 m, 0.5 kg each, COM at mid-length, hanging down at q = 0 (hinges about y); COM inertias 10 and
2 kg m^2 about the hinge axis (heavy links: with the paper's Sec. 5 gains and the placeholder single-link
bounds the DSC loop diverges within 0.5 s on lighter two-link arms, whose M^-1 has eigenvalues above ~1, while
here they are 0.08 and 0.62). Drives as the paper's case a: K = 5 N m/rad, rotor inertia J = 1 kg m^2
(armature), motor damping B = 4 N m s/rad. The rotor of joint2 is mounted on link1
(co-axial with joint2), so a rotor with real body inertia couples into link1's dynamics.
"""

TWO_LINK_XML = """
<mujoco model="two_link_inline">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>
  <default>
    <default class="link_joint"><joint type="hinge" axis="0 1 0" damping="0" armature="0"/></default>
    <default class="rotor_joint"><joint type="hinge" axis="0 1 0" armature="1" damping="4"/></default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1.2">
      <body name="link1">
        <joint name="joint1" class="link_joint"/>
        <inertial pos="0 0 -0.25" mass="0.5" diaginertia="10 10 0.01"/>
        <body name="joint2_rotor_body" pos="0 -0.08 -0.5">
          <joint name="joint2_rotor" class="rotor_joint"/>
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        </body>
        <body name="link2" pos="0 0 -0.5">
          <joint name="joint2" class="link_joint"/>
          <inertial pos="0 0 -0.25" mass="0.5" diaginertia="2 2 0.01"/>
        </body>
      </body>
      <body name="joint1_rotor_body" pos="0 -0.08 0">
        <joint name="joint1_rotor" class="rotor_joint"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="joint1_spring" stiffness="5" springlength="0">
      <joint joint="joint1" coef="1"/><joint joint="joint1_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint2_spring" stiffness="5" springlength="0">
      <joint joint="joint2" coef="1"/><joint joint="joint2_rotor" coef="-1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="joint1_motor" joint="joint1_rotor"/>
    <motor name="joint2_motor" joint="joint2_rotor"/>
  </actuator>
  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/><jointvel name="joint1_vel" joint="joint1"/>
    <jointpos name="joint1_rotor_pos" joint="joint1_rotor"/><jointvel name="joint1_rotor_vel" joint="joint1_rotor"/>
    <jointpos name="joint2_pos" joint="joint2"/><jointvel name="joint2_vel" joint="joint2"/>
    <jointpos name="joint2_rotor_pos" joint="joint2_rotor"/><jointvel name="joint2_rotor_vel" joint="joint2_rotor"/>
  </sensor>
</mujoco>
"""
