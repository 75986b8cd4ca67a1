<!--
  Physics options and surroundings shared by every simulated world. A world is composed by
  teleimpedance.hal_sim.world.compose_xml():  scene.xml + objects/<name>.xml (the object's material)
  + inspire_hand.xml + object_fixture.xml.
-->
<mujoco model="scene">
  <!-- TIMESTEP 1 ms (the control period of the follower loop); SimWorld(timestep=...) overrides it.
       implicitfast integrates joint damping implicitly, which keeps the damped object walls and the
       finger linkages stable at this step. -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="800" offheight="600"/>
  </visual>
  <statistic center="0.04 0 0.27" extent="0.25"/>
  <worldbody>
    <light name="key" pos="0.3 -0.3 0.8" dir="-0.3 0.3 -0.8" diffuse="0.8 0.8 0.8"/>
    <!-- The floor is decoration: contype/conaffinity 0 so it never collides. -->
    <geom name="floor" type="plane" size="0.5 0.5 0.01" rgba="0.35 0.38 0.42 1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
