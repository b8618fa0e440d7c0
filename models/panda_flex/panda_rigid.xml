<!--
  Franka Emika Panda, RIGID joints: the source that make_panda_flex.py turns into panda_flex.xml with
  fjr_mujoco.flexify. Simple capsules instead of meshes; no hand (the flange ends link 7).

  Kinematics: Craig (modified Denavit-Hartenberg) frames of the Panda, a = (0, 0, 0, 0.0825, -0.0825, 0, 0.088) m,
  d = (0.333, 0, 0.316, 0, 0.384, 0, 0) m, alpha = (0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2), flange d_F = 0.107 m
  (Franka Control Interface documentation; the same frames as mujoco_menagerie franka_emika_panda/panda.xml).
  Inertials: C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic Identification of the
  Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based Optimization", IEEE RA-L
  4(4):4147-4154, 2019, supplementary material Tables VIII-IX (masses, CoMs in the link frames, inertia tensors
  about the CoM in link-frame axes), as reproduced in the authors' repository marcocognetti/FrankaEmikaPandaDynModel
  (matlab/ConvertDynPars2VREP/DynPars2VREP.m). fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz.
  Joint limits: Franka Control Interface documentation, "Limits for Panda".
  See README.md beside this file.
-->
<mujoco model="panda_rigid">
  <compiler angle="radian" autolimits="true"/>
  <!-- time step: the rigid model alone runs at 1 ms; make_panda_flex.py sets 2.5e-5 s for the flexible one -->
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <default class="panda">
      <!-- rigid-joint drive: reflected rotor inertia as armature (Franka's FR3 values as listed in
           RobotLocomotion/drake manipulation/models/franka_description/README.md); no friction model
           (Gaz et al. identify a nonlinear sigmoid friction, not represented here) -->
      <default class="link_joint">
        <joint type="hinge" axis="0 0 1" damping="0" frictionloss="0" limited="true"/>
        <default class="axis_big">
          <joint armature="0.605721456"/>
        </default>
        <default class="axis_mid">
          <joint armature="0.462474144"/>
        </default>
        <default class="axis_small">
          <joint armature="0.205544064"/>
        </default>
      </default>
      <default class="motor">
        <motor gear="1" ctrllimited="false"/>
      </default>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" type="capsule" rgba="0.95 0.95 0.95 1"/>
    </default>
  </default>

  <worldbody>
    <body name="link0">
      <geom class="visual" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.07" rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0 0 0.333">
        <joint name="joint1" class="axis_big" range="-2.8973 2.8973"/>
        <inertial pos="3.875e-03 2.081e-03 0" mass="4.970684"
                  fullinertia="7.0337e-01 7.0661e-01 9.1170e-03 -1.3900e-04 6.7720e-03 1.9169e-02"/>
        <geom class="visual" fromto="0 0 -0.19 0 0 0" size="0.06"/>
        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <joint name="joint2" class="axis_big" range="-1.7628 1.7628"/>
          <inertial pos="-3.141e-03 -2.872e-02 3.495e-03" mass="0.646926"
                    fullinertia="7.9620e-03 2.8110e-02 2.5995e-02 -3.9250e-03 1.0254e-02 7.0400e-04"/>
          <geom class="visual" fromto="0 0 0 0 -0.25 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <joint name="joint3" class="axis_mid" range="-2.8973 2.8973"/>
            <inertial pos="2.7518e-02 3.9252e-02 -6.6502e-02" mass="3.228604"
                      fullinertia="3.7242e-02 3.6155e-02 1.0830e-02 -4.7610e-03 -1.1396e-02 -1.2805e-02"/>
            <geom class="visual" fromto="0 0 -0.1 0 0 0" size="0.055"/>
            <geom class="visual" fromto="0 0 0 0.0825 0 0" size="0.055"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <joint name="joint4" class="axis_mid" range="-3.0718 -0.0698"/>
              <inertial pos="-5.317e-02 1.04419e-01 2.7454e-02" mass="3.587895"
                        fullinertia="2.5853e-02 1.9552e-02 2.8323e-02 7.7960e-03 -1.3320e-03 8.6410e-03"/>
              <geom class="visual" fromto="0 0 0 -0.0825 0.1 0" size="0.055"/>
              <geom class="visual" fromto="-0.0825 0.1 0 -0.0825 0.3 0" size="0.05"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <joint name="joint5" class="axis_small" range="-2.8973 2.8973"/>
                <inertial pos="-1.1953e-02 4.1065e-02 -3.8437e-02" mass="1.225946"
                          fullinertia="3.5549e-02 2.9474e-02 8.6270e-03 -2.1170e-03 -4.0370e-03 2.2900e-04"/>
                <geom class="visual" fromto="0 0 -0.08 0 0 0" size="0.05"/>
                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <joint name="joint6" class="axis_small" range="-0.0175 3.7525"/>
                  <inertial pos="6.0149e-02 -1.4117e-02 -1.0517e-02" mass="1.666555"
                            fullinertia="1.9640e-03 4.3540e-03 5.4330e-03 1.0900e-04 -1.1580e-03 3.4100e-04"/>
                  <geom class="visual" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <joint name="joint7" class="axis_small" range="-2.8973 2.8973"/>
                    <inertial pos="1.0517e-02 -4.252e-03 6.1597e-02" mass="0.735522"
                              fullinertia="1.2516e-02 1.0027e-02 4.8150e-03 -4.2800e-04 -1.1960e-03 -7.4100e-04"/>
                    <geom class="visual" fromto="0 0 0 0 0 0.107" size="0.04" rgba="0.3 0.3 0.3 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="actuator1" class="motor" joint="joint1"/>
    <motor name="actuator2" class="motor" joint="joint2"/>
    <motor name="actuator3" class="motor" joint="joint3"/>
    <motor name="actuator4" class="motor" joint="joint4"/>
    <motor name="actuator5" class="motor" joint="joint5"/>
    <motor name="actuator6" class="motor" joint="joint6"/>
    <motor name="actuator7" class="motor" joint="joint7"/>
  </actuator>

  <keyframe>
    <!-- a configuration inside every joint range (joint4 and joint6 exclude 0) -->
    <key name="home" qpos="0 0 0 -1.5708 0 1.5708 0.7854"/>
  </keyframe>
</mujoco>
