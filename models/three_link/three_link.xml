<!--
  Three-joint spatial flexible-joint arm (base yaw about z, shoulder pitch and elbow pitch about y), Spong's
  reduced model. The numbers are ILLUSTRATIVE (a desk-sized arm, uniform cylinders; drive values chosen in
  the range of small harmonic-drive servo joints), not a published robot: README.md beside this file says how
  each was chosen. q = 0: column upright, upper arm and forearm stretched out horizontally along +x.
-->
<mujoco model="three_link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <default class="fjr">
      <!-- link joints: small viscous link friction 0.01 N m s/rad, no limits (README.md, "Parameters") -->
      <default class="link_joint">
        <joint type="hinge" damping="0.01" frictionloss="0" armature="0" limited="false"/>
        <default class="yaw">
          <joint axis="0 0 1"/>
        </default>
        <default class="pitch">
          <joint axis="0 1 0"/>
        </default>
      </default>
      <!-- rotor joints: reflected rotor inertia (armature) and motor viscous damping per joint are set on each
           rotor joint (illustrative, README.md "Parameters"); here only the common part -->
      <default class="rotor_joint">
        <joint type="hinge" frictionloss="0" limited="false"/>
        <default class="rotor_yaw">
          <joint axis="0 0 1"/>
        </default>
        <default class="rotor_pitch">
          <joint axis="0 1 0"/>
        </default>
      </default>
      <default class="motor">
        <motor gear="1" ctrllimited="false"/>
      </default>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <default class="rotor_visual">
      <geom contype="0" conaffinity="0" group="2" type="cylinder" size="0.035" rgba="0.8 0.4 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0">
      <geom class="visual" type="cylinder" fromto="0 0 0 0 0 0.25" size="0.08" rgba="0.3 0.3 0.3 1"/>
      <!-- link 1 (column): m = 2 kg, cylinder r = 0.05 m, h = 0.2 m, CoM 0.1 m above the yaw joint -->
      <body name="link1" pos="0 0 0.3">
        <joint name="joint1" class="yaw"/>
        <inertial pos="0 0 0.1" mass="2" diaginertia="0.007916666666666667 0.007916666666666667 0.0025"/>
        <geom class="visual" type="cylinder" fromto="0 0 0 0 0 0.2" size="0.05" rgba="0.2 0.5 0.8 1"/>
        <!-- link 2 (upper arm): m = 1.5 kg, cylinder r = 0.04 m, l = 0.4 m along +x, CoM at l/2 -->
        <body name="link2" pos="0 0 0.2">
          <joint name="joint2" class="pitch"/>
          <inertial pos="0.2 0 0" mass="1.5" diaginertia="0.0012 0.0206 0.0206"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" rgba="0.2 0.6 0.4 1"/>
          <!-- link 3 (forearm): m = 1 kg, cylinder r = 0.03 m, l = 0.35 m along +x, CoM at l/2 -->
          <body name="link3" pos="0.4 0 0">
            <joint name="joint3" class="pitch"/>
            <inertial pos="0.175 0 0" mass="1" diaginertia="0.00045 0.010433333333333333 0.010433333333333333"/>
            <geom class="visual" type="capsule" fromto="0 0 0 0.35 0 0" size="0.03" rgba="0.8 0.7 0.2 1"/>
            <geom class="visual" type="sphere" pos="0.35 0 0" size="0.04" rgba="0.8 0.7 0.2 1"/>
          </body>
          <!-- rotor of joint3: the elbow motor sits on link 2, co-axial with joint3 -->
          <body name="joint3_rotor_body" pos="0.4 -0.07 0">
            <joint name="joint3_rotor" class="rotor_pitch" armature="0.02" damping="0.05"/>
            <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
            <geom class="rotor_visual" fromto="0 -0.015 0 0 0.015 0"/>
          </body>
        </body>
        <!-- rotor of joint2: the shoulder motor sits on link 1, co-axial with joint2 -->
        <body name="joint2_rotor_body" pos="0 -0.08 0.2">
          <joint name="joint2_rotor" class="rotor_pitch" armature="0.05" damping="0.1"/>
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
          <geom class="rotor_visual" fromto="0 -0.015 0 0 0.015 0"/>
        </body>
      </body>
      <!-- rotor of joint1: the yaw motor sits in the fixed base, co-axial with joint1 -->
      <body name="joint1_rotor_body" pos="0 0 0.27">
        <joint name="joint1_rotor" class="rotor_yaw" armature="0.05" damping="0.1"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <geom class="rotor_visual" fromto="0 0 -0.01 0 0 0.01" size="0.06"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- joint springs tau_c = K (q1 - q2), zero length at q1 = q2; K illustrative (README.md "Parameters") -->
    <fixed name="joint1_spring" stiffness="300" springlength="0">
      <joint joint="joint1" coef="1"/>
      <joint joint="joint1_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint2_spring" stiffness="300" springlength="0">
      <joint joint="joint2" coef="1"/>
      <joint joint="joint2_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint3_spring" stiffness="150" springlength="0">
      <joint joint="joint3" coef="1"/>
      <joint joint="joint3_rotor" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- ILLUSTRATIVE rated torque (README.md, "Rated torque"): joint1 5, joint2 20, joint3 5 N m,
           about 2.5-3.5x what PD+gravity peaks at on the default reference (1.4 / 8.4 / 1.6 N m); MuJoCo clamps the applied torque (forcerange, autolimits) -->
    <motor name="joint1_motor" class="motor" joint="joint1_rotor" forcerange="-5 5"/>
    <motor name="joint2_motor" class="motor" joint="joint2_rotor" forcerange="-20 20"/>
    <motor name="joint3_motor" class="motor" joint="joint3_rotor" forcerange="-5 5"/>
  </actuator>

  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/>
    <jointvel name="joint1_vel" joint="joint1"/>
    <jointpos name="joint1_rotor_pos" joint="joint1_rotor"/>
    <jointvel name="joint1_rotor_vel" joint="joint1_rotor"/>
    <jointpos name="joint2_pos" joint="joint2"/>
    <jointvel name="joint2_vel" joint="joint2"/>
    <jointpos name="joint2_rotor_pos" joint="joint2_rotor"/>
    <jointvel name="joint2_rotor_vel" joint="joint2_rotor"/>
    <jointpos name="joint3_pos" joint="joint3"/>
    <jointvel name="joint3_vel" joint="joint3"/>
    <jointpos name="joint3_rotor_pos" joint="joint3_rotor"/>
    <jointvel name="joint3_rotor_vel" joint="joint3_rotor"/>
  </sensor>
</mujoco>
