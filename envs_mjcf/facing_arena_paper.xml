<mujoco model="facing_arena_paper">
  <!-- DSOM paper arena for the paper's own reward rule (calibration "paper_rule",
       docs/facing.md): facing_arena with the blue diamond 0.948 times as large (half-side
       0.07243 m, not 0.0764), fitted so that the optimal hand-made policies under the paper's
       threshold 1.4 and one turn noise (9 %) score the paper's 0.138 / 0.39. Facing it reads
       [0.398, 0.852, 0.398] (0.7 B1 + B2 + 0.7 B3 = 1.409): the test passes for yaw in
       [-0.47, +0.54] deg. -->
  <include file="common.xml"/>
  <include file="robot_waffle.xml"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor"/>
    <geom name="wall_north" type="box" pos="0 1.55 0.6" size="1.6 0.05 0.6" material="wall_red"/>
    <geom name="wall_south" type="box" pos="0 -1.55 0.6" size="1.6 0.05 0.6" material="wall_red"/>
    <geom name="wall_east" type="box" pos="1.55 0 0.6" size="0.05 1.5 0.6" material="wall_red"/>
    <geom name="wall_west" type="box" pos="-1.55 0 0.6" size="0.05 1.5 0.6" material="wall_red"/>
    <body name="target" mocap="true" pos="1.495 -0.011 0.112">
      <!-- a square turned 45 degrees about x: a diamond facing the robot; y = the camera's
           lateral offset, so the robot faces it at yaw 0 -->
      <geom name="target" type="box" size="0.004 0.07243 0.07243" euler="45 0 0"
            material="target_blue"/>
    </body>
    <site name="spawn_0" pos="1.222 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
