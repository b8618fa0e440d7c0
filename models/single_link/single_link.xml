<!--
  Single-link flexible-joint robot: the simulation example of the paper
  "A New Adaptive Tracking Control Approach for Uncertain Flexible Joint Robot System", Sec. 5, case a:
      I q1'' + Mgl sin(q1) + K (q1 - q2) + f1 = 0
      J q2'' + B q2' + K (q2 - q1) + f2 = u
  with I = 1 kg m^2, Mgl = 3 N m, K = 5 N m/rad, J = 1 kg m^2, B = 4 N m s/rad (motor viscous damping).
  q1 = 0 hangs straight down (gravity gives +Mgl sin q1 on the left-hand side, a restoring torque).
  See README.md beside this file for the source of every number.
-->
<mujoco model="single_link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <default class="fjr">
      <!-- flexible joint, drive of the paper's Sec. 5, case a -->
      <default class="link_joint">
        <joint type="hinge" axis="0 1 0" damping="0" frictionloss="0" armature="0" limited="false"/>
      </default>
      <default class="rotor_joint">
        <!-- rotor inertia J = 1 kg m^2 as armature (Spong's reduced model); motor damping B = 4 N m s/rad -->
        <joint type="hinge" axis="0 1 0" armature="1" damping="4" frictionloss="0" limited="false"/>
      </default>
      <default class="motor">
        <motor gear="1" ctrllimited="false"/>
      </default>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 1.0">
      <geom class="visual" type="box" size="0.08 0.04 0.08" rgba="0.3 0.3 0.3 1"/>
      <!-- link: m g l = 0.6116207951 * 9.81 * 0.5 = 3 N m; I about the hinge = I_com + m l^2 = 1 kg m^2 -->
      <body name="link">
        <joint name="joint1" class="link_joint"/>
        <inertial pos="0 0 -0.5" mass="0.6116207951070336" diaginertia="0.8470948012232415 0.8470948012232415 0.01"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" rgba="0.2 0.5 0.8 1"/>
        <geom class="visual" type="sphere" pos="0 0 -0.5" size="0.06" rgba="0.2 0.5 0.8 1"/>
      </body>
      <!-- rotor: co-axial with joint1, inertia only through armature (its body mass/inertia are negligible) -->
      <body name="joint1_rotor_body" pos="0 -0.1 0">
        <joint name="joint1_rotor" class="rotor_joint"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <geom class="visual" type="cylinder" fromto="0 -0.02 0 0 0.02 0" size="0.06" rgba="0.8 0.4 0.1 1"/>
        <geom class="visual" type="box" pos="0 -0.025 0.04" size="0.01 0.005 0.02" rgba="1 1 1 1"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- joint spring tau_c = K (q1 - q2), K = 5 N m/rad, zero length at q1 = q2 -->
    <fixed name="joint1_spring" stiffness="5" springlength="0">
      <joint joint="joint1" coef="1"/>
      <joint joint="joint1_rotor" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="joint1_motor" class="motor" joint="joint1_rotor"/>
  </actuator>

  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/>
    <jointvel name="joint1_vel" joint="joint1"/>
    <jointpos name="joint1_rotor_pos" joint="joint1_rotor"/>
    <jointvel name="joint1_rotor_vel" joint="joint1_rotor"/>
  </sensor>
</mujoco>
