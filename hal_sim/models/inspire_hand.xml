<!--
  Inspire-like 6-DOF dexterous hand (RH56 family) for the teleimpedance simulation.

  Frame: the palm's palmar face looks along +x, the fingers point along +z when open, +y is the thumb side.
  Flexion of every finger joint is a positive rotation about +y, which curls the finger toward +x (the palm
  side). Angles in this file are in degrees (MJCF default); the compiled model holds radians.

  Degrees of freedom (Inspire wire order, devices.md §2.4), each driven by one actuator on one fixed tendon:
     0 little   1 ring   2 middle   3 index   4 thumb_bend   5 thumb_rotation
  A finger DOF is the total flexion of its two phalanges, theta = q_proximal + q_distal, and the distal joint
  is coupled to the proximal one by an equality constraint (q_distal = COUPLING * q_proximal, COUPLING = 1,
  like the Inspire's linkage). So each DOF runs from 0 (fully open) to the real hand's range:
     fingers        176.7 - 19   = 157.7 deg  (each phalanx 78.85 deg)
     thumb bend      53.6 - (-13) = 66.6 deg  (each phalanx 33.3 deg)
     thumb rotation 165 - 90      = 75.0 deg  (single joint)
  The actuators are torque motors on the tendons: ctrl is the generalized force on theta in N*m, saturated at
  MAX_TORQUE by forcerange. Position and force-limited position modes are a firmware-like controller in
  Python on top of them (teleimpedance.hal_sim.hand), see the actuator section.

  Sensors: one touch sensor per fingertip (<finger>_touch, N): the normal force of every contact inside the
  fingertip's site. DOF angles and rates are read from qpos/qvel through the tendon coefficients (they are
  current, whereas sensordata lags one step), see teleimpedance.hal_sim.world.
  Collision filtering: hand geoms have contype=2 conaffinity=1, object geoms contype=1 conaffinity=2, so the
  hand touches objects but never itself, and objects never touch each other.
-->
<mujoco model="inspire_hand">
  <default>
    <default class="hand">
      <!-- Joint parameters shared by every hand joint.
           ARMATURE  2e-4 kg*m^2: reflected rotor inertia of the geared linear actuator; it dominates the
                     phalanx inertia (a few 1e-6 kg*m^2) and keeps 1 kHz explicit control loops stable.
           DAMPING   0.01 N*m*s/rad: linkage and lead-screw friction (integrated implicitly).
           FRICTIONLOSS 0: the firmware controller models stiction-free motion. -->
      <joint type="hinge" axis="0 1 0" armature="2e-4" damping="0.01" limited="true"/>
      <!-- Hand geoms: rigid plastic shells. FRICTION 0.3 is below every object's, and MuJoCo takes the larger
           of the two, so the object's material decides; SOLREF/SOLIMP match the objects' stiff contacts
           (time constant 4 ms: at 2 ms a sliding fingertip chatters on the wall). -->
      <geom type="capsule" contype="2" conaffinity="1" condim="3" friction="0.3 0.005 0.0001"
            solref="0.004 1" solimp="0.95 0.99 0.001" density="1100" rgba="0.82 0.82 0.85 1"/>
      <site type="box" group="3" rgba="1 0.3 0.3 0.3"/>
      <default class="finger_proximal">
        <!-- FINGER_PHALANX_RANGE = 157.7 / 2 deg -->
        <joint range="0 78.85"/>
      </default>
      <default class="thumb_phalanx">
        <!-- THUMB_PHALANX_RANGE = 66.6 / 2 deg -->
        <joint axis="1 0 0" range="0 33.3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- The hand is mounted on a fixed wrist 0.25 m above the floor (no arm in this world). -->
    <body name="palm" pos="0 0 0.25" childclass="hand">
      <!-- PALM: 20 mm thick, 84 mm wide, 100 mm tall; the palmar face is the plane x = +0.010. -->
      <geom name="palm" type="box" size="0.010 0.042 0.050" rgba="0.75 0.75 0.78 1"/>

      <!-- Fingers: base on the top of the palm (z = 0.050), 19 mm apart along y.
           Lengths (proximal L1 / distal L2, m): index 0.046/0.036, middle 0.049/0.038, ring 0.046/0.036,
           little 0.038/0.031; capsule radius 7.5 mm proximal, 7 mm distal.
           Each fingertip carries a touch site over the distal phalanx's tip half. -->
      <body name="little_proximal" pos="0 -0.0285 0.050">
        <joint name="little_proximal" class="finger_proximal"/>
        <geom name="little_proximal" fromto="0 0 0 0 0 0.038" size="0.0075"/>
        <body name="little_distal" pos="0 0 0.038">
          <joint name="little_distal" class="finger_proximal"/>
          <geom name="little_distal" fromto="0 0 0 0 0 0.031" size="0.007"/>
          <site name="little_tip" pos="0 0 0.030" size="0.011 0.011 0.0155"/>
          <site name="little_tip_point" type="sphere" pos="0 0 0.031" size="0.002"/>
        </body>
      </body>
      <body name="ring_proximal" pos="0 -0.0095 0.050">
        <joint name="ring_proximal" class="finger_proximal"/>
        <geom name="ring_proximal" fromto="0 0 0 0 0 0.046" size="0.0075"/>
        <body name="ring_distal" pos="0 0 0.046">
          <joint name="ring_distal" class="finger_proximal"/>
          <geom name="ring_distal" fromto="0 0 0 0 0 0.036" size="0.007"/>
          <site name="ring_tip" pos="0 0 0.034" size="0.011 0.011 0.018"/>
          <site name="ring_tip_point" type="sphere" pos="0 0 0.036" size="0.002"/>
        </body>
      </body>
      <body name="middle_proximal" pos="0 0.0095 0.050">
        <joint name="middle_proximal" class="finger_proximal"/>
        <geom name="middle_proximal" fromto="0 0 0 0 0 0.049" size="0.0075"/>
        <body name="middle_distal" pos="0 0 0.049">
          <joint name="middle_distal" class="finger_proximal"/>
          <geom name="middle_distal" fromto="0 0 0 0 0 0.038" size="0.007"/>
          <site name="middle_tip" pos="0 0 0.035" size="0.011 0.011 0.019"/>
          <site name="middle_tip_point" type="sphere" pos="0 0 0.038" size="0.002"/>
        </body>
      </body>
      <body name="index_proximal" pos="0 0.0285 0.050">
        <joint name="index_proximal" class="finger_proximal"/>
        <geom name="index_proximal" fromto="0 0 0 0 0 0.046" size="0.0075"/>
        <body name="index_distal" pos="0 0 0.046">
          <joint name="index_distal" class="finger_proximal"/>
          <geom name="index_distal" fromto="0 0 0 0 0 0.036" size="0.007"/>
          <site name="index_tip" pos="0 0 0.034" size="0.011 0.011 0.018"/>
          <site name="index_tip_point" type="sphere" pos="0 0 0.036" size="0.002"/>
        </body>
      </body>

      <!-- Thumb: the base sits on the palmar face, low on the thumb side. The rotation joint turns about the
           palm's long axis (-z), swinging the thumb from beside the palm (pointing +y, slightly forward) at 0
           to straight in front of the palm (+x) at 75 deg. The bend joints curl the thumb toward +z, i.e.
           toward the curled fingers. Lengths: proximal 0.036, distal 0.030, radius 8 mm / 7.5 mm. -->
      <body name="thumb_base" pos="0.018 0.020 -0.020" euler="0 0 -15">
        <joint name="thumb_rotation" axis="0 0 -1" range="0 75"/>
        <geom name="thumb_base" type="sphere" size="0.009"/>
        <body name="thumb_proximal" pos="0 0.008 0">
          <joint name="thumb_proximal" class="thumb_phalanx"/>
          <geom name="thumb_proximal" fromto="0 0 0 0 0.036 0" size="0.008"/>
          <body name="thumb_distal" pos="0 0.036 0">
            <joint name="thumb_distal" class="thumb_phalanx"/>
            <geom name="thumb_distal" fromto="0 0 0 0 0.030 0" size="0.0075"/>
            <site name="thumb_tip" pos="0 0.028 0" size="0.0115 0.017 0.0115"/>
            <site name="thumb_tip_point" type="sphere" pos="0 0.030 0" size="0.002"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Distal phalanges follow their proximal joint: q_distal = COUPLING * q_proximal (COUPLING = 1).
       Stiff constraint (time constant 2 ms, the minimum at a 1 ms step) like a rigid linkage. -->
  <equality>
    <joint name="little_coupling" joint1="little_distal" joint2="little_proximal" polycoef="0 1 0 0 0" solref="0.002 1"/>
    <joint name="ring_coupling" joint1="ring_distal" joint2="ring_proximal" polycoef="0 1 0 0 0" solref="0.002 1"/>
    <joint name="middle_coupling" joint1="middle_distal" joint2="middle_proximal" polycoef="0 1 0 0 0" solref="0.002 1"/>
    <joint name="index_coupling" joint1="index_distal" joint2="index_proximal" polycoef="0 1 0 0 0" solref="0.002 1"/>
    <joint name="thumb_coupling" joint1="thumb_distal" joint2="thumb_proximal" polycoef="0 1 0 0 0" solref="0.002 1"/>
  </equality>

  <!-- One fixed tendon per DOF: its length is the DOF angle theta (rad). -->
  <tendon>
    <fixed name="little"><joint joint="little_proximal" coef="1"/><joint joint="little_distal" coef="1"/></fixed>
    <fixed name="ring"><joint joint="ring_proximal" coef="1"/><joint joint="ring_distal" coef="1"/></fixed>
    <fixed name="middle"><joint joint="middle_proximal" coef="1"/><joint joint="middle_distal" coef="1"/></fixed>
    <fixed name="index"><joint joint="index_proximal" coef="1"/><joint joint="index_distal" coef="1"/></fixed>
    <fixed name="thumb_bend"><joint joint="thumb_proximal" coef="1"/><joint joint="thumb_distal" coef="1"/></fixed>
    <fixed name="thumb_rotation"><joint joint="thumb_rotation" coef="1"/></fixed>
  </tendon>

  <!-- One actuator per DOF tendon. As written here each is a torque MOTOR: force = ctrl (N*m on theta).
       The sim firmware (teleimpedance.hal_sim.hand.Firmware) switches an actuator to its position-servo
       form by setting gain KP and bias (0, -KP, -KD), so MuJoCo computes force = KP*(ctrl - theta) - KD*dtheta
       in C and integrates the damping term implicitly; ctrl is then the reference angle. Either way the
       force saturates at MAX_TORQUE (forcerange): 0.5 N*m for the fingers, about 10 N at a fingertip (the
       Inspire's 1000 g limit); 0.8 for the thumb bend (1500 g over a shorter lever); 0.6 for the rotation. -->
  <actuator>
    <general name="little" tendon="little" gainprm="1" biastype="affine" biasprm="0 0 0" forcerange="-0.5 0.5"/>
    <general name="ring" tendon="ring" gainprm="1" biastype="affine" biasprm="0 0 0" forcerange="-0.5 0.5"/>
    <general name="middle" tendon="middle" gainprm="1" biastype="affine" biasprm="0 0 0" forcerange="-0.5 0.5"/>
    <general name="index" tendon="index" gainprm="1" biastype="affine" biasprm="0 0 0" forcerange="-0.5 0.5"/>
    <general name="thumb_bend" tendon="thumb_bend" gainprm="1" biastype="affine" biasprm="0 0 0" forcerange="-0.8 0.8"/>
    <general name="thumb_rotation" tendon="thumb_rotation" gainprm="1" biastype="affine" biasprm="0 0 0" forcerange="-0.6 0.6"/>
  </actuator>

  <sensor>
    <touch name="little_touch" site="little_tip"/>
    <touch name="ring_touch" site="ring_tip"/>
    <touch name="middle_touch" site="middle_tip"/>
    <touch name="index_touch" site="index_tip"/>
    <touch name="thumb_touch" site="thumb_tip"/>
  </sensor>
</mujoco>
