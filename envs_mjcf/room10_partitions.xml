<mujoco model="room10_partitions">
  <!-- Report B.2.2: a 10 x 10 m room whose partitions can hide the target. The report gives
       only a picture of it (no dimensions, no target or start points): the partitions and the
       12 spawn sites below are an interpretation of that picture, not the report's layout. -->
  <include file="common.xml"/>
  <include file="robot_waffle.xml"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor"/>
    <geom name="wall_north" type="box" pos="0 5.05 0.5" size="5.1 0.05 0.5" material="wall_grey"/>
    <geom name="wall_south" type="box" pos="0 -5.05 0.5" size="5.1 0.05 0.5" material="wall_grey"/>
    <geom name="wall_east" type="box" pos="5.05 0 0.5" size="0.05 5 0.5" material="wall_grey"/>
    <geom name="wall_west" type="box" pos="-5.05 0 0.5" size="0.05 5 0.5" material="wall_grey"/>
    <geom name="partition_0" type="box" pos="-2.5 1.5 0.5" size="2.5 0.05 0.5" material="partition"/>
    <geom name="partition_1" type="box" pos="2.5 -1.5 0.5" size="2.5 0.05 0.5" material="partition"/>
    <geom name="partition_2" type="box" pos="1.5 3.25 0.5" size="0.05 1.75 0.5" material="partition"/>
    <geom name="partition_3" type="box" pos="-1.5 -3.25 0.5" size="0.05 1.75 0.5" material="partition"/>
    <body name="target" mocap="true" pos="3.5 3.5 0">
      <geom name="target" type="box" size="0.15 0.15 0.25" pos="0 0 0.25" material="target_green"/>
    </body>
    <site name="spawn_0" pos="-3.5 3.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_1" pos="-0.5 3.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_2" pos="3.5 3.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_3" pos="-3.5 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_4" pos="0 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_5" pos="3.5 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_6" pos="-3.5 -3.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_7" pos="0.5 -3.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_8" pos="3.5 -3.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_9" pos="3.5 1.2 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_10" pos="-3.5 -1.2 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_11" pos="0.2 1.9 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
