<mujoco model="narrow_corridor_2_0">
  <compiler angle="radian" />
  <option timestep="0.002" />
  <statistic extent="12" center="0 0 2" />
  <visual>
    <headlight active="0" />
    <quality shadowsize="2048" />
    <global offwidth="1280" offheight="960" />
  </visual>
  <custom>
    <numeric name="lightcrew_interior" data="-5.6 -2.6 0.4 5.6 2.6 4.2" />
  </custom>
  <default>
    <default class="visual">
      <geom group="2" contype="0" conaffinity="0" mass="0" />
    </default>
    <default class="collision">
      <geom group="3" rgba="0.9 0.2 0.2 0.3" mass="0" />
    </default>
  </default>
  <asset>
    <material name="stone" rgba="0.62 0.6 0.56 1" />
    <material name="plaster" rgba="0.86 0.83 0.76 1" />
    <material name="iron" rgba="0.12 0.12 0.12 1" />
    <material name="gilt" rgba="0.8 0.66 0.3 1" />
  </asset>
  <worldbody>
    <light name="ambient" directional="true" dir="0 0 -1" diffuse="0 0 0" specular="0 0 0" ambient="0.1 0.1 0.1" castshadow="false" />
    <geom name="floor" type="plane" size="6 3 0.1" material="stone" />
    <geom name="vault" type="box" pos="0 0 4.6" size="6.3 3.3 0.1" material="plaster" contype="0" conaffinity="0" group="2" />
    <body name="wall_east">
      <geom class="visual" material="plaster" type="box" pos="6.15 0 2.25" size="0.15 3 2.25" />
      <geom class="collision" type="box" pos="6.15 0 2.25" size="0.15 3 2.25" />
    </body>
    <body name="wall_west">
      <geom class="visual" material="plaster" type="box" pos="-6.15 0 2.25" size="0.15 3 2.25" />
      <geom class="collision" type="box" pos="-6.15 0 2.25" size="0.15 3 2.25" />
    </body>
    <body name="wall_north">
      <geom class="visual" material="plaster" type="box" pos="0 3.15 2.25" size="6 0.15 2.25" />
      <geom class="collision" type="box" pos="0 3.15 2.25" size="6 0.15 2.25" />
    </body>
    <body name="wall_south">
      <geom class="visual" material="plaster" type="box" pos="0 -3.15 2.25" size="6 0.15 2.25" />
      <geom class="collision" type="box" pos="0 -3.15 2.25" size="6 0.15 2.25" />
    </body>
    <body name="obstacle_pilaster_south">
      <geom class="visual" material="stone" type="box" pos="0 -2 2.25" size="0.75 1 2.25" />
      <geom class="collision" type="box" pos="0 -2 2.25" size="0.75 1 2.25" />
    </body>
    <body name="obstacle_pilaster_north">
      <geom class="visual" material="stone" type="box" pos="0 2 2.25" size="0.75 1 2.25" />
      <geom class="collision" type="box" pos="0 2 2.25" size="0.75 1 2.25" />
    </body>
    <body name="ooi_altarpiece">
      <geom class="visual" material="gilt" type="box" pos="5.95 0 2" size="0.05 1 1.2" />
      <geom class="collision" type="box" pos="5.95 0 2" size="0.05 1 1.2" />
      <site name="ooi_altarpiece_target" pos="5.9 0 2" zaxis="-1 0 0" size="0.03" group="4" />
    </body>
  </worldbody>
</mujoco>
