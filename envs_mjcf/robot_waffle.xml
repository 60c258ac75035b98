<!-- TurtleBot3 waffle_pi-like differential-drive robot, included by every scene.

Frame: the robot body origin lies on the floor, midway between the two wheel contacts; +x is
forward. Collision geometry is minimal on purpose (MJX cost grows with contact pairs):
  * wheel_left / wheel_right : cylinders (r 0.033 m) that touch only the floor;
  * caster_rear_*            : two frictionless spheres that touch only the floor;
  * bumper                   : one sphere (r 0.17 m) around the chassis that touches only
                               obstacles; its contacts are the robot's collision signal.
The loader (homing_jax.sim.scene) writes the explicit <contact><pair>s, so contype/conaffinity
here are 0 and the broad phase never runs. Masses sum to ~1.8 kg as on the real robot.
-->
<mujoco>
  <default>
    <default class="robot">
      <geom contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1" material="robot_dark"/>
      <default class="wheel">
        <geom type="cylinder" size="0.033 0.009" friction="1.2 0.005 0.0001" mass="0.1"
              rgba="0.1 0.1 0.1 1"/>
        <joint type="hinge" axis="0 1 0" damping="0.001" armature="0.01"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="robot_dark" rgba="0.25 0.25 0.25 1"/>
    <material name="robot_plate" rgba="0.55 0.55 0.58 1"/>
  </asset>

  <worldbody>
    <body name="robot" pos="0 0 0" childclass="robot">
      <freejoint name="robot_root"/>
      <!-- chassis: 0.28 x 0.30 m footprint, carries most of the mass -->
      <geom name="chassis" type="box" size="0.14 0.15 0.04" pos="-0.064 0 0.075" mass="1.35"
            material="robot_plate"/>
      <geom name="lidar_housing" type="cylinder" size="0.035 0.02" pos="-0.064 0 0.145" mass="0.12"/>
      <!-- collision bumper: sphere through the chassis, clear of the floor contacts -->
      <geom name="bumper" type="sphere" size="0.17" pos="-0.064 0 0.18" mass="0.01"
            rgba="0 0 0 0" group="3"/>
      <geom name="caster_rear_l" type="sphere" size="0.01" pos="-0.177 0.064 0.01" mass="0.01"
            condim="1" priority="1" friction="0 0 0"/>
      <geom name="caster_rear_r" type="sphere" size="0.01" pos="-0.177 -0.064 0.01" mass="0.01"
            condim="1" priority="1" friction="0 0 0"/>
      <site name="camera" pos="0.073 -0.011 0.112" size="0.01"/>
      <site name="lidar" pos="-0.064 0 0.172" size="0.01"/>
      <body name="wheel_left" pos="0 0.144 0.033">
        <joint name="wheel_left" class="wheel"/>
        <geom name="wheel_left" class="wheel" euler="90 0 0"/>
      </body>
      <body name="wheel_right" pos="0 -0.144 0.033">
        <joint name="wheel_right" class="wheel"/>
        <geom name="wheel_right" class="wheel" euler="90 0 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- wheel angular-velocity servos (rad/s); the drive maps (v, w) to these targets.
         The hinge armature (0.01, the reflected inertia of a geared servo) keeps the turn
         stable at the 0.04 s timestep. -->
    <velocity name="wheel_left" joint="wheel_left" kv="0.6" ctrlrange="-30 30" forcerange="-2 2"/>
    <velocity name="wheel_right" joint="wheel_right" kv="0.6" ctrlrange="-30 30" forcerange="-2 2"/>
  </actuator>
</mujoco>
