<mujoco model="church_0_02">
  <compiler angle="radian" />
  <option timestep="0.002" />
  <statistic extent="14.41" center="0 0 2" />
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0" />
    <quality shadowsize="2048" />
    <global offwidth="1280" offheight="960" />
    <map znear="0.002" zfar="80" />
  </visual>
  <custom>
    <numeric name="lightcrew_interior" data="-6.707 -3.402 0.4 6.707 3.402 7.871" />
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
    <material name="wood" rgba="0.4 0.27 0.16 1" />
    <material name="iron" rgba="0.12 0.12 0.12 1" />
    <material name="gilt" rgba="0.8 0.66 0.3 1" />
    <material name="canvas" rgba="0.55 0.42 0.3 1" />
  </asset>
  <worldbody>
    <light name="ambient" directional="true" dir="0 0 -1" diffuse="0 0 0" specular="0 0 0" ambient="0.08 0.08 0.08" castshadow="false" />
    <geom name="floor" type="plane" size="7.207 3.902 0.1" material="stone" />
    <geom name="vault" type="box" pos="0 0 9.121" size="7.707 4.402 0.25" material="plaster" contype="0" conaffinity="0" group="2" />
    <body name="wall_east">
      <geom class="visual" material="plaster" type="box" pos="7.457 0 4.435" size="0.25 3.902 4.435" />
      <geom class="collision" type="box" pos="7.457 0 4.435" size="0.25 3.902 4.435" />
    </body>
    <body name="wall_west">
      <geom class="visual" material="plaster" type="box" pos="-7.457 0 4.435" size="0.25 3.902 4.435" />
      <geom class="collision" type="box" pos="-7.457 0 4.435" size="0.25 3.902 4.435" />
    </body>
    <body name="wall_north">
      <geom class="visual" material="plaster" type="box" pos="0 4.152 4.435" size="7.207 0.25 4.435" />
      <geom class="collision" type="box" pos="0 4.152 4.435" size="7.207 0.25 4.435" />
    </body>
    <body name="wall_south">
      <geom class="visual" material="plaster" type="box" pos="0 -4.152 4.435" size="7.207 0.25 4.435" />
      <geom class="collision" type="box" pos="0 -4.152 4.435" size="7.207 0.25 4.435" />
    </body>
    <body name="obstacle_pilaster_s0">
      <geom class="visual" material="stone" type="box" pos="-3.604 -3.652 4.435" size="0.35 0.25 4.435" />
      <geom class="collision" type="box" pos="-3.604 -3.652 4.435" size="0.35 0.25 4.435" />
    </body>
    <body name="obstacle_pilaster_s1">
      <geom class="visual" material="stone" type="box" pos="3.604 -3.652 4.435" size="0.35 0.25 4.435" />
      <geom class="collision" type="box" pos="3.604 -3.652 4.435" size="0.35 0.25 4.435" />
    </body>
    <body name="obstacle_pilaster_n0">
      <geom class="visual" material="stone" type="box" pos="-3.604 3.652 4.435" size="0.35 0.25 4.435" />
      <geom class="collision" type="box" pos="-3.604 3.652 4.435" size="0.35 0.25 4.435" />
    </body>
    <body name="obstacle_pilaster_n1">
      <geom class="visual" material="stone" type="box" pos="3.604 3.652 4.435" size="0.35 0.25 4.435" />
      <geom class="collision" type="box" pos="3.604 3.652 4.435" size="0.35 0.25 4.435" />
    </body>
    <body name="obstacle_grille_s">
      <geom class="visual" material="iron" type="box" pos="-0.984 -2.637 1.444" size="0.03442 1.265 1.444" />
      <geom class="collision" type="box" pos="-0.984 -2.637 1.444" size="0.03442 1.265 1.444" />
    </body>
    <body name="obstacle_grille_n">
      <geom class="visual" material="iron" type="box" pos="-0.984 2.265 1.444" size="0.03442 1.637 1.444" />
      <geom class="collision" type="box" pos="-0.984 2.265 1.444" size="0.03442 1.637 1.444" />
    </body>
    <body name="obstacle_lamp">
      <geom class="visual" material="gilt" type="sphere" pos="1.738 -0.3724 3.896" size="0.3" />
      <geom class="collision" type="sphere" pos="1.738 -0.3724 3.896" size="0.3" />
      <geom class="visual" material="iron" type="capsule" fromto="1.738 -0.3724 4.196 1.738 -0.3724 8.871" size="0.02" />
      <geom class="collision" type="capsule" fromto="1.738 -0.3724 4.196 1.738 -0.3724 8.871" size="0.02" />
    </body>
    <body name="ooi_altarpiece">
      <geom class="visual" material="gilt" type="box" pos="7.157 0.3511 4.183" size="0.05 1.2 1.5" />
      <geom class="collision" type="box" pos="7.157 0.3511 4.183" size="0.05 1.2 1.5" />
      <site name="ooi_altarpiece_target" pos="7.107 0.3511 4.183" zaxis="-1 0 0" size="0.03" group="4" />
    </body>
    <body name="ooi_painting_s">
      <geom class="visual" material="canvas" type="box" pos="-4.305 -3.872 5.522" size="0.9 0.03 0.7" />
      <geom class="collision" type="box" pos="-4.305 -3.872 5.522" size="0.9 0.03 0.7" />
      <site name="ooi_painting_s_target" pos="-4.305 -3.842 5.522" zaxis="0 1 0" size="0.03" group="4" />
    </body>
    <body name="ooi_painting_n">
      <geom class="visual" material="canvas" type="box" pos="3.59 3.872 3.646" size="0.9 0.03 0.7" />
      <geom class="collision" type="box" pos="3.59 3.872 3.646" size="0.9 0.03 0.7" />
      <site name="ooi_painting_n_target" pos="3.59 3.842 3.646" zaxis="0 -1 0" size="0.03" group="4" />
    </body>
  </worldbody>
</mujoco>
