<!--
  Two-link planar flexible-joint arm in the vertical x-z plane (gravity acts), Spong's reduced model:
      M(q1) q1'' + C(q1, q1') q1' + g(q1) + K (q1 - q2) = 0
      J q2'' + B q2' + K (q2 - q1) = u
  Each link and each drive is the paper's Sec. 5 single-link example, case a (as models/single_link):
  link inertia about its hinge I = 1 kg m^2 and Mgl = 3 N m (m = 0.61162 kg at lc = 0.5 m), K = 5 N m/rad,
  J = 1 kg m^2, B = 4 N m s/rad. The one value the paper does not give is the length of link 1 (where joint 2
  sits): L1 = 2 lc = 1 m. See README.md beside this file. q = 0 hangs straight down; both hinges turn about +y.
-->
<mujoco model="two_link_paper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <default class="fjr">
      <!-- link joints: no link-side friction, no limits (README.md, "Parameters") -->
      <default class="link_joint">
        <joint type="hinge" axis="0 1 0" damping="0" frictionloss="0" armature="0" limited="false"/>
      </default>
      <!-- rotor joints: the paper's drive, rotor inertia J = 1 kg m^2 as armature (Spong's reduced model),
           motor viscous damping B = 4 N m s/rad (README.md, "Parameters") -->
      <default class="rotor_joint">
        <joint type="hinge" axis="0 1 0" armature="1" damping="4" frictionloss="0" limited="false"/>
      </default>
      <default class="motor">
        <motor gear="1" ctrllimited="false"/>
      </default>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <default class="rotor_visual">
      <geom contype="0" conaffinity="0" group="2" type="cylinder" fromto="0 -0.02 0 0 0.02 0" size="0.06"
            rgba="0.8 0.4 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 2.3">
      <geom class="visual" type="box" size="0.08 0.04 0.08" rgba="0.3 0.3 0.3 1"/>
      <!-- link 1: the paper's link, m1 = 3 / (9.81 * 0.5) kg at lc1 = 0.5 m, I_c1 = 1 - m1 lc1^2 about y
           (I about the hinge = 1 kg m^2, Mgl = 3 N m); length L1 = 1 m (not in the paper) -->
      <body name="link1">
        <joint name="joint1" class="link_joint"/>
        <inertial pos="0 0 -0.5" mass="0.6116207951070336" diaginertia="0.8470948012232416 0.8470948012232416 0.0001"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -1" size="0.03" rgba="0.2 0.5 0.8 1"/>
        <!-- link 2: the same link as link 1 -->
        <body name="link2" pos="0 0 -1">
          <joint name="joint2" class="link_joint"/>
          <inertial pos="0 0 -0.5" mass="0.6116207951070336" diaginertia="0.8470948012232416 0.8470948012232416 0.0001"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 -1" size="0.03" rgba="0.2 0.6 0.4 1"/>
          <geom class="visual" type="sphere" pos="0 0 -1" size="0.04" rgba="0.2 0.6 0.4 1"/>
        </body>
        <!-- rotor of joint2: the motor sits on link 1, co-axial with joint2 (offset only along the axis) -->
        <body name="joint2_rotor_body" pos="0 -0.1 -1">
          <joint name="joint2_rotor" class="rotor_joint"/>
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
          <geom class="rotor_visual"/>
          <geom class="visual" type="box" pos="0 -0.025 0.04" size="0.01 0.005 0.02" rgba="1 1 1 1"/>
        </body>
      </body>
      <!-- rotor of joint1: on the fixed base, co-axial with joint1 -->
      <body name="joint1_rotor_body" pos="0 -0.1 0">
        <joint name="joint1_rotor" class="rotor_joint"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <geom class="rotor_visual"/>
        <geom class="visual" type="box" pos="0 -0.025 0.04" size="0.01 0.005 0.02" rgba="1 1 1 1"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- joint springs tau_c = K (q1 - q2), K = 5 N m/rad (the paper, Sec. 5), zero length at q1 = q2 -->
    <fixed name="joint1_spring" stiffness="5" springlength="0">
      <joint joint="joint1" coef="1"/>
      <joint joint="joint1_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint2_spring" stiffness="5" springlength="0">
      <joint joint="joint2" coef="1"/>
      <joint joint="joint2_rotor" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- ILLUSTRATIVE rated torque (README.md, "Rated torque"): joint1 20 N m, joint2 10 N m,
           about 3x what PD+gravity peaks at on the default reference (6.9 / 2.5 N m); MuJoCo clamps the applied torque (forcerange, autolimits) -->
    <motor name="joint1_motor" class="motor" joint="joint1_rotor" forcerange="-20 20"/>
    <motor name="joint2_motor" class="motor" joint="joint2_rotor" forcerange="-10 10"/>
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
  </sensor>
</mujoco>
