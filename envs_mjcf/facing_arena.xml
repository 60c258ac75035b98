<mujoco model="facing_arena">
  <!-- DSOM paper arena: closed, red walls, a blue diamond on the east wall (the target). The robot turns in place at the centre. -->
  <include file="common.xml"/>
  <include file="robot_waffle.xml"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor"/>
    <geom name="wall_north" type="box" pos="0 1.55 0.3" size="1.6 0.05 0.3" material="wall_red"/>
    <geom name="wall_south" type="box" pos="0 -1.55 0.3" size="1.6 0.05 0.3" material="wall_red"/>
    <geom name="wall_east" type="box" pos="1.55 0 0.3" size="0.05 1.5 0.3" material="wall_red"/>
    <geom name="wall_west" type="box" pos="-1.55 0 0.3" size="0.05 1.5 0.3" material="wall_red"/>
    <body name="target" mocap="true" pos="1.48 0 0.112">
      <!-- a square turned 45 degrees about x: a diamond facing the arena centre -->
      <geom name="target" type="box" size="0.01 0.14 0.14" euler="45 0 0" material="target_blue"/>
    </body>
    <site name="spawn_0" pos="0 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
