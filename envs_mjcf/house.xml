<mujoco model="house">
  <!-- Report B.2.4-like flat: 12 x 8 m, four rooms joined by doorways, furniture and green distractors that look like the target. -->
  <include file="common.xml"/>
  <include file="robot_waffle.xml"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor"/>
    <geom name="wall_north" type="box" pos="0 4.05 0.5" size="6.1 0.05 0.5" material="wall_beige"/>
    <geom name="wall_south" type="box" pos="0 -4.05 0.5" size="6.1 0.05 0.5" material="wall_beige"/>
    <geom name="wall_east" type="box" pos="6.05 0 0.5" size="0.05 4 0.5" material="wall_beige"/>
    <geom name="wall_west" type="box" pos="-6.05 0 0.5" size="0.05 4 0.5" material="wall_beige"/>
    <geom name="wall_in_0" type="box" pos="-2 2.4 0.5" size="0.05 1.6 0.5" material="wall_beige"/>
    <geom name="wall_in_1" type="box" pos="-2 -2.4 0.5" size="0.05 1.6 0.5" material="wall_beige"/>
    <geom name="wall_in_2" type="box" pos="-4.6 0 0.5" size="1.4 0.05 0.5" material="wall_beige"/>
    <geom name="wall_in_3" type="box" pos="2 1.8 0.5" size="0.05 2.2 0.5" material="wall_beige"/>
    <geom name="wall_in_4" type="box" pos="4.6 -0.4 0.5" size="1.4 0.05 0.5" material="wall_beige"/>
    <geom name="sofa" type="box" pos="-4.5 3.3 0.22" size="1 0.4 0.22" material="furniture_brown"/>
    <geom name="bed" type="box" pos="4.8 2.6 0.25" size="1 0.8 0.25" material="furniture_blue"/>
    <geom name="cupboard" type="box" pos="0 -3.7 0.45" size="0.8 0.25 0.45" material="furniture_brown"/>
    <geom name="table_round" type="cylinder" pos="-0.2 0.8 0.2" size="0.45 0.2" material="furniture_wood"/>
    <geom name="plant_0" type="cylinder" pos="1.6 -3.6 0.3" size="0.18 0.3" material="distractor_green"/>
    <geom name="plant_1" type="cylinder" pos="-5.6 -3.6 0.3" size="0.18 0.3" material="distractor_green"/>
    <geom name="green_chair" type="box" pos="-0.6 -1.4 0.22" size="0.2 0.2 0.22" material="distractor_green"/>
    <geom name="green_ball" type="sphere" pos="5.2 -3.2 0.2" size="0.2" material="distractor_green"/>
    <geom name="lamp" type="capsule" pos="-3.4 -3.5 0.4" size="0.08 0.3" material="furniture_wood"/>
    <body name="target" mocap="true" pos="3.5 -2.5 0">
      <geom name="target" type="box" size="0.15 0.15 0.25" pos="0 0 0.25" material="target_green"/>
    </body>
    <site name="spawn_0" pos="-4 1.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_1" pos="-4.5 -1.5 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_2" pos="-3 -3 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_3" pos="0 2.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_4" pos="-1 0 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_5" pos="1 -2.2 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_6" pos="3.5 0.8 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_7" pos="4 -2 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_8" pos="3 3.3 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
    <site name="spawn_9" pos="-5 2 0" size="0.05" rgba="1 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
