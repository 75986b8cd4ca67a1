<!--
  Material of the medium_bottle (medium plastic bottle: thicker PET, about 2 N/mm).
  STIFFNESS 2000 N/m: local contact stiffness of the object's surface under a fingertip.
  DAMPING   14 N*s/m: viscous loss of the surface, about 0.7 of critical for the 0.05 kg wall.
  TRAVEL    0.010 m: how far a wall can be pressed in before it bottoms out (then it is rigid).
  FRICTION  0.6: sliding friction coefficient against the fingertip.
  Every object shares the wall geometry of object_fixture.xml. Walls are light plates (WALL_MASS 0.05 kg,
  gravity-compensated so the spring is not preloaded) with stiff contacts (time constant 4 ms = 4 physics
  steps, impedance 0.95..0.99), so the measured stiffness is the spring's, not the contact's. At 2 ms (MuJoCo's
  minimum for a 1 ms step) a fingertip sliding on the wall chatters: it loses and regains contact every few ms.
-->
<mujoco model="object_medium_bottle">
  <default>
    <default class="object_wall">
      <joint type="slide" axis="0 0 1" stiffness="2000" damping="14" range="-0.010 0.0005" limited="true"/>
      <geom type="box" pos="0 0 -0.004" mass="0.05" contype="1" conaffinity="2" condim="3"
            friction="0.6 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.35 0.65 0.90 0.7"/>
      <default class="object_look">
        <geom contype="0" conaffinity="0" mass="0" rgba="0.35 0.65 0.90 0.7" group="1"/>
      </default>
    </default>
  </default>
</mujoco>
