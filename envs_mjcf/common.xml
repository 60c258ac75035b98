<!-- Shared simulation options, materials and lighting of every scene.

timestep 0.04 s: with 25 substeps one move lasts 1 s, as in the report. iterations=2 /
ls_iterations=4 and the explicit contact pairs written by the loader are the
levers that make the batched MJX step fast; tests check the robot still drives as it should.
-->
<mujoco>
  <compiler angle="degree"/>
  <option timestep="0.04" integrator="implicitfast" iterations="2" ls_iterations="4"
          cone="pyramidal">
    <flag warmstart="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <material name="floor" rgba="0.42 0.42 0.45 1"/>
    <material name="wall_grey" rgba="0.78 0.78 0.76 1"/>
    <material name="wall_beige" rgba="0.86 0.80 0.68 1"/>
    <material name="wall_red" rgba="0.85 0.1 0.1 1"/>
    <material name="partition" rgba="0.62 0.6 0.56 1"/>
    <material name="target_green" rgba="0.1 0.85 0.1 1"/>
    <material name="target_blue" rgba="0.1 0.15 0.9 1"/>
    <material name="distractor_green" rgba="0.15 0.8 0.15 1"/>
    <material name="furniture_brown" rgba="0.45 0.3 0.18 1"/>
    <material name="furniture_blue" rgba="0.3 0.4 0.7 1"/>
    <material name="furniture_wood" rgba="0.65 0.5 0.3 1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0.3 0.2 -1" directional="true"/>
  </worldbody>
</mujoco>
