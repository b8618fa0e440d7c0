<!--
  Two-link planar flexible-joint arm in the vertical x-z plane (gravity acts), Spong's reduced model:
      M(q1) q1'' + C(q1, q1') q1' + g(q1) + K (q1 - q2) = 0
      J q2'' + B q2' + K (q2 - q1) = u
  Link parameters: two uniform rods (m = 1 kg, l = 1 m), the textbook two-link arm. Drive parameters
  (K, J, B) are ILLUSTRATIVE, not taken from a published table: see README.md beside this file.
  q = 0 hangs straight down (a stable equilibrium); both hinges turn about +y.
-->
<mujoco model="two_link_planar">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <default class="fjr">
      <!-- link joints: no link-side friction, no limits (README.md, "Parameters") -->
      <default class="link_joint">
        <joint type="hinge" axis="0 1 0" damping="0" frictionloss="0" armature="0" limited="false"/>
      </default>
      <!-- rotor joints: illustrative drive, reflected rotor inertia J = 0.5 kg m^2 as armature (Spong's reduced
           model), motor viscous damping B = 1 N m s/rad (README.md, "Parameters") -->
      <default class="rotor_joint">
        <joint type="hinge" axis="0 1 0" armature="0.5" damping="1" frictionloss="0" limited="false"/>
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
      <!-- link 1: uniform rod, m1 = 1 kg, l1 = 1 m, lc1 = 0.5 m, I_c1 = m1 l1^2 / 12 about y -->
      <body name="link1">
        <joint name="joint1" class="link_joint"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="0.08333333333333333 0.08333333333333333 0.0001"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -1" size="0.03" rgba="0.2 0.5 0.8 1"/>
        <!-- link 2: uniform rod, m2 = 1 kg, l2 = 1 m, lc2 = 0.5 m, I_c2 = m2 l2^2 / 12 about y -->
        <body name="link2" pos="0 0 -1">
          <joint name="joint2" class="link_joint"/>
          <inertial pos="0 0 -0.5" mass="1" diaginertia="0.08333333333333333 0.08333333333333333 0.0001"/>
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
    <!-- joint springs tau_c = K (q1 - q2), K = 100 N m/rad (illustrative), zero length at q1 = q2 -->
    <fixed name="joint1_spring" stiffness="100" springlength="0">
      <joint joint="joint1" coef="1"/>
      <joint joint="joint1_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint2_spring" stiffness="100" springlength="0">
      <joint joint="joint2" coef="1"/>
      <joint joint="joint2_rotor" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- ILLUSTRATIVE rated torque (README.md, "Rated torque"): joint1 25 N m, joint2 10 N m,
           about 2.5x what PD+gravity peaks at on the default reference (10.6 / 3.8 N m); MuJoCo clamps the applied torque (forcerange, autolimits) -->
    <motor name="joint1_motor" class="motor" joint="joint1_rotor" forcerange="-25 25"/>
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
