<!--
  The graspable object, held by a fixed stand in front of the palm (the paper's stiffness rig keeps the
  contact positions the same for every object; so does this one: every object shares this geometry and
  differs only in its material, object_<name>.xml).

  The object's surface under each fingertip is a WALL PATCH: a rigid plate on a slide joint along the
  contact normal with a linear spring (the object's local stiffness, N/m), a damper (its viscous loss, N*s/m)
  and a travel limit (how far it can be pressed in before it bottoms out, m). The patches are independent:
  pressing with the index finger does not move the thumb's patch. A patch is a good model of what the
  paper's caliper-and-force-sensor rig measured: force over indentation at one contact point.

  Placement: each patch sits where its fingertip arrives at the design contact pose (fingers at 80 deg
  total flexion; thumb rotated 60 deg, bent 30 deg) and faces the fingertip's direction of travel
  (body z axis = outward normal). The numbers come from teleimpedance.hal_sim.world.placement; a test checks
  they still agree with inspire_hand.xml. Positions are relative to the hand mount (0 0 0.25).

  The cylinder is decoration only (contype/conaffinity 0): it shows where the bottle is.
-->
<mujoco model="object_fixture">
  <worldbody>
    <body name="object" pos="0 0 0.25" childclass="object_wall">
      <geom name="object_body" class="object_look" type="cylinder" pos="0.060 0 0.052" euler="90 0 0"
            size="0.026 0.045"/>
      <body name="little_wall" gravcomp="1" pos="0.05791 -0.02850 0.07815" zaxis="-0.42274 0 0.90625">
        <joint name="little_wall"/>
        <geom name="little_wall" size="0.010 0.0085 0.004"/>
      </body>
      <body name="ring_wall" gravcomp="1" pos="0.06803 -0.00950 0.08517" zaxis="-0.42917 0 0.90323">
        <joint name="ring_wall"/>
        <geom name="ring_wall" size="0.010 0.0085 0.004"/>
      </body>
      <body name="middle_wall" gravcomp="1" pos="0.07193 0.00950 0.08782" zaxis="-0.43058 0 0.90255">
        <joint name="middle_wall"/>
        <geom name="middle_wall" size="0.010 0.0085 0.004"/>
      </body>
      <body name="index_wall" gravcomp="1" pos="0.06803 0.02850 0.08517" zaxis="-0.42917 0 0.90323">
        <joint name="index_wall"/>
        <geom name="index_wall" size="0.010 0.0085 0.004"/>
      </body>
      <!-- The thumb's patch is wider (28 mm square) so a thumb rotation a few degrees off the design pose
           (operator variability) still lands on it. -->
      <body name="thumb_wall" gravcomp="1" pos="0.08142 0.03699 0.01115" zaxis="0.39880 0.10686 -0.91079">
        <joint name="thumb_wall"/>
        <geom name="thumb_wall" size="0.014 0.014 0.004"/>
      </body>
    </body>
  </worldbody>
  <sensor>
    <!-- Wall indentation (m, <= 0 when pressed), wall order little, ring, middle, index, thumb. -->
    <jointpos name="little_wall_pos" joint="little_wall"/>
    <jointpos name="ring_wall_pos" joint="ring_wall"/>
    <jointpos name="middle_wall_pos" joint="middle_wall"/>
    <jointpos name="index_wall_pos" joint="index_wall"/>
    <jointpos name="thumb_wall_pos" joint="thumb_wall"/>
  </sensor>
</mujoco>
