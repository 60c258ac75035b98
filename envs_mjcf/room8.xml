<mujoco model="room8">
  <!-- Report B.2.1: an empty 8 x 8 m room with a green target. -->
  <include file="common.xml"/>
  <include file="robot_waffle.xml"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor"/>
    <geom name="wall_north" type="box" pos="0 4.05 0.5" size="4.1 0.05 0.5" material="wall_grey"/>
    <geom name="wall_south" type="box" pos="0 -4.05 0.5" size="4.1 0.05 0.5" material="wall_grey"/>
    <geom name="wall_east" type="box" pos="4.05 0 0.5" size="0.05 4 0.5" material="wall_grey"/>
    <geom name="wall_west" type="box" pos="-4.05 0 0.5" size="0.05 4 0.5" material="wall_grey"/>
    <body name="target" mocap="true" pos="2.8 2.8 0">
      <geom name="target" type="box" size="0.15 0.15 0.25" pos="0 0 0.25" material="target_green"/>
    </body>
    <site name="spawn_0" pos="-2.8 -2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_1" pos="-2.8 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_2" pos="-2.8 2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_3" pos="0 -2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_4" pos="0 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_5" pos="0 2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_6" pos="2.8 -2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_7" pos="2.8 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_8" pos="2.8 2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
