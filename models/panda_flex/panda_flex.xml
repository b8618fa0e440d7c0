<!--
Franka Emika Panda with flexible joints (Spong's reduced model), GENERATED: do not edit by hand.
Produced by  python models/panda_flex/make_panda_flex.py  which runs
  fjr_mujoco.flexify.flexify("panda_rigid.xml", "panda_flex.xml", stiffness=K, rotor_inertia=J, motor_damping=0)
Link inertials: Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, IEEE RA-L 2019 (see panda_rigid.xml).
K [N m/rad]: joints 1-4 25e3, joints 5-7 6.1e3 (Harmonic Drive CHA-20A / CHA-14A K2, assumed gear sizes).
J [kg m^2] (armature of the rotor joints): 0.6057, 0.6057, 0.4625, 0.4625, 0.2055, 0.2055, 0.2055 (Franka FR3
values listed in the Drake franka_description README). dt = 2.5e-5 s (fastest spring mode ~6.5e3 rad/s).
Rated torque (motor forcerange) [N m]: 87 (joints 1-4), 12 (joints 5-7), Franka's published tau_max.
Control rate 1 kHz (custom numeric control_rate): the Franka Control Interface's real-time loop.
MuJoCo writes 6 significant digits.
See README.md beside this file.
-->
<mujoco model="panda_flex">
  <compiler angle="radian"/>

  <option timestep="2.5e-05"/>

  <size nkey="1"/>

  <default>
    <default class="panda">
      <default class="link_joint">
        <joint limited="true"/>
        <default class="axis_big">
          <joint armature="0.605721"/>
        </default>
        <default class="axis_mid">
          <joint armature="0.462474"/>
        </default>
        <default class="axis_small">
          <joint armature="0.205544"/>
        </default>
      </default>
      <default class="motor">
        <general ctrllimited="false"/>
      </default>
    </default>
    <default class="visual">
      <geom type="capsule" contype="0" conaffinity="0" group="2" rgba="0.95 0.95 0.95 1"/>
    </default>
  </default>

  <worldbody>
    <body name="link0">
      <geom class="visual" size="0.07 0.07" pos="0 0 0.07" quat="0 1 0 0" type="cylinder" rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0.003875 0.002081 0" quat="0.711549 0.00634354 -0.0131122 0.702485" mass="4.97068" diaginertia="0.707137 0.703435 0.00852456"/>
        <joint name="joint1" class="axis_big" range="-2.8973 2.8973" armature="0"/>
        <geom class="visual" size="0.06 0.095" pos="0 0 -0.095" quat="0 1 0 0"/>
        <body name="link2" quat="0.707107 -0.707107 0 0">
          <inertial pos="-0.003141 -0.02872 0.003495" quat="-0.168175 0.828366 -0.122878 0.520027" mass="0.646926" diaginertia="0.0310326 0.0283001 0.00273425"/>
          <joint name="joint2" class="axis_big" range="-1.7628 1.7628" armature="0"/>
          <geom class="visual" size="0.06 0.125" pos="0 -0.125 0" quat="0.707107 -0.707107 0 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.707107 0.707107 0 0">
            <inertial pos="0.027518 0.039252 -0.066502" quat="0.662769 -0.00678333 0.252053 0.705096" mass="3.2286" diaginertia="0.0415014 0.0414793 0.00124635"/>
            <joint name="joint3" class="axis_mid" range="-2.8973 2.8973" armature="0"/>
            <geom class="visual" size="0.055 0.05" pos="0 0 -0.05" quat="0 1 0 0"/>
            <geom class="visual" size="0.055 0.04125" pos="0.04125 0 0" quat="0.707107 0 -0.707107 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.707107 0.707107 0 0">
              <inertial pos="-0.05317 0.104419 0.027454" quat="0.65058 0.529822 -0.0962034 0.535518" mass="3.5879" diaginertia="0.0349596 0.0281483 0.0106201"/>
              <joint name="joint4" class="axis_mid" range="-3.0718 -0.0698" armature="0"/>
              <geom class="visual" size="0.055 0.0648195" pos="-0.04125 0.05 0" quat="0.707107 0.545443 0.449991 0"/>
              <geom class="visual" size="0.05 0.1" pos="-0.0825 0.2 0" quat="0.707107 0.707107 0 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.707107 -0.707107 0 0">
                <inertial pos="-0.011953 0.041065 -0.038437" quat="0.987313 -0.0121953 0.0719187 -0.141037" mass="1.22595" diaginertia="0.0367625 0.0288531 0.00803437"/>
                <joint name="joint5" class="axis_small" range="-2.8973 2.8973" armature="0"/>
                <geom class="visual" size="0.05 0.04" pos="0 0 -0.04" quat="0 1 0 0"/>
                <body name="link6" quat="0.707107 0.707107 0 0">
                  <inertial pos="0.060149 -0.014117 -0.010517" quat="0.101075 0.59332 0.0287227 0.798079" mass="1.66656" diaginertia="0.00584276 0.00431037 0.00159787"/>
                  <joint name="joint6" class="axis_small" range="-0.0175 3.7525" armature="0"/>
                  <geom class="visual" size="0.045 0.044" pos="0.044 0 0" quat="0.707107 0 -0.707107 0"/>
                  <body name="link7" pos="0.088 0 0" quat="0.707107 0.707107 0 0">
                    <inertial pos="0.010517 -0.004252 0.061597" quat="0.992939 -0.0762041 0.0733595 -0.0537067" mass="0.735522" diaginertia="0.0127345 0.0101055 0.00451803"/>
                    <joint name="joint7" class="axis_small" range="-2.8973 2.8973" armature="0"/>
                    <geom class="visual" size="0.04 0.0535" pos="0 0 0.0535" quat="0 1 0 0" rgba="0.3 0.3 0.3 1"/>
                  </body>
                  <body name="joint7_rotor_body" pos="0.088 0 0" quat="0.707107 0.707107 0 0">
                    <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
                    <joint name="joint7_rotor" armature="0.205544" limited="false" actuatorfrclimited="false"/>
                    <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
                  </body>
                </body>
                <body name="joint6_rotor_body" quat="0.707107 0.707107 0 0">
                  <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
                  <joint name="joint6_rotor" armature="0.205544" limited="false" actuatorfrclimited="false"/>
                  <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
                </body>
              </body>
              <body name="joint5_rotor_body" pos="-0.0825 0.384 0" quat="0.707107 -0.707107 0 0">
                <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
                <joint name="joint5_rotor" armature="0.205544" limited="false" actuatorfrclimited="false"/>
                <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
              </body>
            </body>
            <body name="joint4_rotor_body" pos="0.0825 0 0" quat="0.707107 0.707107 0 0">
              <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
              <joint name="joint4_rotor" armature="0.462474" limited="false" actuatorfrclimited="false"/>
              <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
            </body>
          </body>
          <body name="joint3_rotor_body" pos="0 -0.316 0" quat="0.707107 0.707107 0 0">
            <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
            <joint name="joint3_rotor" armature="0.462474" limited="false" actuatorfrclimited="false"/>
            <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
          </body>
        </body>
        <body name="joint2_rotor_body" quat="0.707107 -0.707107 0 0">
          <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
          <joint name="joint2_rotor" armature="0.605721" limited="false" actuatorfrclimited="false"/>
          <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
        </body>
      </body>
      <body name="joint1_rotor_body" pos="0 0 0.333">
        <inertial pos="0 0 0" mass="1e-06" diaginertia="1e-09 1e-09 1e-09"/>
        <joint name="joint1_rotor" armature="0.605721" limited="false" actuatorfrclimited="false"/>
        <geom size="0.03 0.01" quat="0 1 0 0" type="cylinder" contype="0" conaffinity="0" group="2" rgba="0.8 0.4 0.1 1"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="joint1_spring" stiffness="25000" springlength="0">
      <joint joint="joint1" coef="1"/>
      <joint joint="joint1_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint2_spring" stiffness="25000" springlength="0">
      <joint joint="joint2" coef="1"/>
      <joint joint="joint2_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint3_spring" stiffness="25000" springlength="0">
      <joint joint="joint3" coef="1"/>
      <joint joint="joint3_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint4_spring" stiffness="25000" springlength="0">
      <joint joint="joint4" coef="1"/>
      <joint joint="joint4_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint5_spring" stiffness="6100" springlength="0">
      <joint joint="joint5" coef="1"/>
      <joint joint="joint5_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint6_spring" stiffness="6100" springlength="0">
      <joint joint="joint6" coef="1"/>
      <joint joint="joint6_rotor" coef="-1"/>
    </fixed>
    <fixed name="joint7_spring" stiffness="6100" springlength="0">
      <joint joint="joint7" coef="1"/>
      <joint joint="joint7_rotor" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="joint1_motor" joint="joint1_rotor" ctrllimited="false" forcelimited="true" forcerange="-87 87"/>
    <general name="joint2_motor" joint="joint2_rotor" ctrllimited="false" forcelimited="true" forcerange="-87 87"/>
    <general name="joint3_motor" joint="joint3_rotor" ctrllimited="false" forcelimited="true" forcerange="-87 87"/>
    <general name="joint4_motor" joint="joint4_rotor" ctrllimited="false" forcelimited="true" forcerange="-87 87"/>
    <general name="joint5_motor" joint="joint5_rotor" ctrllimited="false" forcelimited="true" forcerange="-12 12"/>
    <general name="joint6_motor" joint="joint6_rotor" ctrllimited="false" forcelimited="true" forcerange="-12 12"/>
    <general name="joint7_motor" joint="joint7_rotor" ctrllimited="false" forcelimited="true" forcerange="-12 12"/>
  </actuator>

  <sensor>
    <jointpos joint="joint1" name="joint1_pos"/>
    <jointvel joint="joint1" name="joint1_vel"/>
    <jointpos joint="joint1_rotor" name="joint1_rotor_pos"/>
    <jointvel joint="joint1_rotor" name="joint1_rotor_vel"/>
    <jointpos joint="joint2" name="joint2_pos"/>
    <jointvel joint="joint2" name="joint2_vel"/>
    <jointpos joint="joint2_rotor" name="joint2_rotor_pos"/>
    <jointvel joint="joint2_rotor" name="joint2_rotor_vel"/>
    <jointpos joint="joint3" name="joint3_pos"/>
    <jointvel joint="joint3" name="joint3_vel"/>
    <jointpos joint="joint3_rotor" name="joint3_rotor_pos"/>
    <jointvel joint="joint3_rotor" name="joint3_rotor_vel"/>
    <jointpos joint="joint4" name="joint4_pos"/>
    <jointvel joint="joint4" name="joint4_vel"/>
    <jointpos joint="joint4_rotor" name="joint4_rotor_pos"/>
    <jointvel joint="joint4_rotor" name="joint4_rotor_vel"/>
    <jointpos joint="joint5" name="joint5_pos"/>
    <jointvel joint="joint5" name="joint5_vel"/>
    <jointpos joint="joint5_rotor" name="joint5_rotor_pos"/>
    <jointvel joint="joint5_rotor" name="joint5_rotor_vel"/>
    <jointpos joint="joint6" name="joint6_pos"/>
    <jointvel joint="joint6" name="joint6_vel"/>
    <jointpos joint="joint6_rotor" name="joint6_rotor_pos"/>
    <jointvel joint="joint6_rotor" name="joint6_rotor_vel"/>
    <jointpos joint="joint7" name="joint7_pos"/>
    <jointvel joint="joint7" name="joint7_vel"/>
    <jointpos joint="joint7_rotor" name="joint7_rotor_pos"/>
    <jointvel joint="joint7_rotor" name="joint7_rotor_vel"/>
  </sensor>

  <custom>
    <numeric name="control_rate" size="1" data="1000"/>
  </custom>

  <keyframe>
    <key name="home" qpos="0 0 0 -1.5708 0 1.5708 0.7854 0.7854 1.5708 0 -1.5708 0 0 0"/>
  </keyframe>
</mujoco>
