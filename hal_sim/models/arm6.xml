<!--
  6-DOF follower arm for the EMG tele-impedance experiment (teleimpedance.hal_sim.arm.SimArm).

  Frames (the arm's base frame is the world frame): +x forward from the base over the table, +y to the
  arm's left, +z up. The table top is the plane z = 0 in front of the base; the shoulder is 0.30 m above it.

  Kinematics (an anthropomorphic arm with a spherical-ish wrist and a point end effector):
     j1 base_yaw       about +z   at the base
     j2 shoulder_pitch about +y   SHOULDER_HEIGHT = 0.30 m above the base
     j3 elbow_pitch    about +y   UPPER_ARM = 0.35 m along the upper arm
     j4 wrist_roll     about +x   FOREARM = 0.30 m along the forearm
     j5 wrist_pitch    about +y   at the wrist centre
     j6 tool_roll      about +x   the tool
  In the zero configuration every link points along +x (arm stretched horizontally). A positive pitch turns
  the link's +x toward -z (down). The end effector is the site "ee" at the tip of the tool, TOOL = 0.10 m
  beyond the wrist centre, at the centre of a 15 mm sphere (the "brush": the only geom that collides).
  The keyframe "home" puts the tool vertical (pointing down) with the tip at (0.45, 0, 0.10).

  Actuators: one torque motor per joint (gear 1, ctrl in N*m). ctrlrange is the torque limit TAU_MAX per
  joint; SimArm reads it as its default saturation limit and clips below it itself.

  Dynamics parameters (named here because they decide what the impedance controller can do at 1 kHz):
     ARMATURE  0.10 kg*m^2 (j1-j3), 0.05 kg*m^2 (j4-j6): reflected rotor inertia of geared joint drives. It
               bounds the smallest task-space inertia from below, which keeps the explicit 1 kHz Cartesian
               damping stable up to the arm's max stiffness (3000 N/m, 100 N*m/rad) with the HAL's default
               damping 2*sqrt(K).
     DAMPING   0.3 N*m*s/rad: viscous gearbox friction, integrated implicitly (implicitfast). It adds no
               static force, so a static push still measures the commanded stiffness exactly.
     FRICTIONLOSS 0: stiction would add a dead band to the measured stiffness.
  Link masses and inertias are explicit <inertial> elements (aluminium-tube links of a light cobot).

  Contact: every geom has contype = conaffinity = 0; the only contact is the explicit <pair> tip/table below,
  so the links never touch each other or the table. SimArm(table=False) disables contacts altogether.
     SOLREF 5 ms time constant, damping ratio 1: a firm rubber-coated tabletop.
     FRICTION 0.3 (a brush dragged over a laminate surface), elliptic cone (option cone="elliptic").
     SOLREFFRICTION "-1e4 -1" (direct stiffness/damping; the stiffness is irrelevant for friction): almost no
               soft-constraint damping on the friction dimensions. With the default (the normal's solref) the
               damping of the slip velocity, projected onto the cone while sliding, pushes the tip off the table
               every few steps: a sliding tip then hops by ~0.1 mm and the measured contact force becomes a train
               of 100 N one-step impulses instead of a steady K * depth. Sticking is unaffected.
-->
<mujoco model="arm6">
  <compiler angle="degree" autolimits="true"/>
  <!-- TIMESTEP 1 ms: one physics step per 1 kHz control tick; the impedance law runs every step. -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="800" offheight="600"/>
  </visual>
  <statistic center="0.3 0 0.2" extent="0.8"/>

  <default>
    <default class="arm">
      <joint type="hinge" armature="0.10" damping="0.3" frictionloss="0" limited="true"/>
      <geom type="capsule" contype="0" conaffinity="0" density="0" rgba="0.72 0.74 0.78 1"/>
      <default class="wrist">
        <joint armature="0.05"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.4 -0.6 1.2" dir="-0.2 0.5 -1"/>
    <geom name="floor" type="plane" pos="0 0 -0.40" size="1 1 0.01" rgba="0.35 0.38 0.42 1"
          contype="0" conaffinity="0"/>
    <!-- TABLE: top surface z = 0, 0.6 m deep (x 0.15..0.75), 0.8 m wide (y -0.4..0.4). -->
    <geom name="table" type="box" pos="0.45 0 -0.02" size="0.30 0.40 0.02" rgba="0.55 0.45 0.35 1"
          contype="0" conaffinity="0"/>

    <body name="base" pos="0 0 0" childclass="arm">
      <geom name="pedestal" type="cylinder" pos="0 0 -0.20" size="0.07 0.20" rgba="0.3 0.3 0.32 1"/>
      <body name="link1">
        <joint name="base_yaw" axis="0 0 1" range="-170 170"/>
        <inertial pos="0 0 0.15" mass="3.0" diaginertia="0.03 0.03 0.01"/>
        <geom name="column" fromto="0 0 0 0 0 0.30" size="0.05"/>
        <!-- SHOULDER_HEIGHT = 0.30 m -->
        <body name="upper_arm" pos="0 0 0.30">
          <joint name="shoulder_pitch" axis="0 1 0" range="-120 120"/>
          <!-- UPPER_ARM = 0.35 m, 2.0 kg -->
          <inertial pos="0.175 0 0" mass="2.0" diaginertia="0.002 0.022 0.022"/>
          <geom name="upper_arm" fromto="0 0 0 0.35 0 0" size="0.04"/>
          <body name="forearm" pos="0.35 0 0">
            <joint name="elbow_pitch" axis="0 1 0" range="-160 160"/>
            <!-- FOREARM = 0.30 m, 1.5 kg -->
            <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.001 0.012 0.012"/>
            <geom name="forearm" fromto="0 0 0 0.30 0 0" size="0.035"/>
            <body name="wrist" pos="0.30 0 0">
              <joint name="wrist_roll" class="wrist" axis="1 0 0" range="-180 180"/>
              <inertial pos="0 0 0" mass="0.5" diaginertia="0.0005 0.0005 0.0005"/>
              <geom name="wrist" type="sphere" size="0.035"/>
              <body name="hand">
                <joint name="wrist_pitch" class="wrist" axis="0 1 0" range="-120 120"/>
                <inertial pos="0.03 0 0" mass="0.4" diaginertia="0.0003 0.0005 0.0005"/>
                <geom name="hand" fromto="0 0 0 0.05 0 0" size="0.025"/>
                <body name="tool" pos="0.05 0 0">
                  <joint name="tool_roll" class="wrist" axis="1 0 0" range="-180 180"/>
                  <!-- TOOL = 0.10 m from the wrist centre to the tip (0.05 hand + 0.05 tool), 0.3 kg -->
                  <inertial pos="0.025 0 0" mass="0.3" diaginertia="0.0001 0.0002 0.0002"/>
                  <geom name="tool" fromto="0 0 0 0.035 0 0" size="0.012"/>
                  <!-- the brush tip: the only arm geom that touches anything (the <pair> below) -->
                  <geom name="tip" type="sphere" pos="0.05 0 0" size="0.015" rgba="0.9 0.6 0.2 1"/>
                  <site name="ee" pos="0.05 0 0" size="0.005"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="tip_table" geom1="tip" geom2="table" condim="3" friction="0.3 0.3 0.005 0.0001 0.0001"
          solref="0.005 1" solreffriction="-1e4 -1" solimp="0.95 0.99 0.001"/>
  </contact>

  <actuator>
    <!-- TAU_MAX per joint in N*m: shoulder and elbow carry the arm (about 15 N*m of gravity at full reach). -->
    <motor name="base_yaw" joint="base_yaw" ctrlrange="-40 40"/>
    <motor name="shoulder_pitch" joint="shoulder_pitch" ctrlrange="-60 60"/>
    <motor name="elbow_pitch" joint="elbow_pitch" ctrlrange="-40 40"/>
    <motor name="wrist_roll" joint="wrist_roll" ctrlrange="-10 10"/>
    <motor name="wrist_pitch" joint="wrist_pitch" ctrlrange="-10 10"/>
    <motor name="tool_roll" joint="tool_roll" ctrlrange="-5 5"/>
  </actuator>

  <keyframe>
    <!-- HOME (qpos in rad): shoulder -28.07 deg, elbow 90 deg, wrist pitch 28.07 deg: tool vertical, tip at
         (0.45, 0, 0.10), 0.10 m above the table, elbow up. -->
    <key name="home" qpos="0 -0.489957 1.570796 0 0.489957 0"/>
  </keyframe>
</mujoco>
