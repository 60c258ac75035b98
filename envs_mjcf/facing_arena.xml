<mujoco model="facing_arena">
  <!-- DSOM paper arena (Dutech et al.): closed, red walls, a blue diamond (the target) on the east
       wall. The robot turns in place at spawn_0, which stands close to the diamond so that, seen
       from the camera (0.2 m away, square 62.2 deg image), the diamond spans most of the image
       height and reaches the -16/+16 deg retina stripes: facing it reads about [0.42, 0.9, 0.42]
       and the paper's reward test 0.7 B1 + B2 + 0.7 B3 > 1.4 holds only within a few degrees
       of facing (see homing_jax/tasks/facing.py and docs/facing.md for the calibration). -->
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
      <geom name="target" type="box" size="0.004 0.0764 0.0764" euler="45 0 0"
            material="target_blue"/>
    </body>
    <site name="spawn_0" pos="1.222 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
