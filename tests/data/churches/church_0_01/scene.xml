<mujoco model="church_0_01">
  <compiler angle="radian" />
  <option timestep="0.002" />
  <statistic extent="26.03" center="0 0 2" />
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0" />
    <quality shadowsize="2048" />
    <global offwidth="1280" offheight="960" />
    <map znear="0.002" zfar="80" />
  </visual>
  <custom>
    <numeric name="lightcrew_interior" data="-12.51 -8.704 0.4 12.51 8.704 14.7" />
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
    <geom name="floor" type="plane" size="13.01 9.204 0.1" material="stone" />
    <geom name="vault" type="box" pos="0 0 15.95" size="13.51 9.704 0.25" material="plaster" contype="0" conaffinity="0" group="2" />
    <body name="wall_east">
      <geom class="visual" material="plaster" type="box" pos="13.26 0 7.848" size="0.25 9.204 7.848" />
      <geom class="collision" type="box" pos="13.26 0 7.848" size="0.25 9.204 7.848" />
    </body>
    <body name="wall_west">
      <geom class="visual" material="plaster" type="box" pos="-13.26 0 7.848" size="0.25 9.204 7.848" />
      <geom class="collision" type="box" pos="-13.26 0 7.848" size="0.25 9.204 7.848" />
    </body>
    <body name="wall_north">
      <geom class="visual" material="plaster" type="box" pos="0 9.454 7.848" size="13.01 0.25 7.848" />
      <geom class="collision" type="box" pos="0 9.454 7.848" size="13.01 0.25 7.848" />
    </body>
    <body name="wall_south">
      <geom class="visual" material="plaster" type="box" pos="0 -9.454 7.848" size="13.01 0.25 7.848" />
      <geom class="collision" type="box" pos="0 -9.454 7.848" size="13.01 0.25 7.848" />
    </body>
    <body name="obstacle_column_s0">
      <geom class="visual" material="stone" type="cylinder" pos="-3.235 -4.257 7.848" size="0.3147 7.848" />
      <geom class="collision" type="cylinder" pos="-3.235 -4.257 7.848" size="0.3147 7.848" />
    </body>
    <body name="obstacle_column_s1">
      <geom class="visual" material="stone" type="cylinder" pos="3.235 -4.257 7.848" size="0.3147 7.848" />
      <geom class="collision" type="cylinder" pos="3.235 -4.257 7.848" size="0.3147 7.848" />
    </body>
    <body name="obstacle_column_n0">
      <geom class="visual" material="stone" type="cylinder" pos="-3.235 4.257 7.848" size="0.3147 7.848" />
      <geom class="collision" type="cylinder" pos="-3.235 4.257 7.848" size="0.3147 7.848" />
    </body>
    <body name="obstacle_column_n1">
      <geom class="visual" material="stone" type="cylinder" pos="3.235 4.257 7.848" size="0.3147 7.848" />
      <geom class="collision" type="cylinder" pos="3.235 4.257 7.848" size="0.3147 7.848" />
    </body>
    <body name="obstacle_screen_s">
      <geom class="visual" material="wood" type="box" pos="-3.902 -6.537 1.964" size="0.2 2.667 1.964" />
      <geom class="collision" type="box" pos="-3.902 -6.537 1.964" size="0.2 2.667 1.964" />
    </body>
    <body name="obstacle_screen_n">
      <geom class="visual" material="wood" type="box" pos="-3.902 4.711 1.964" size="0.2 4.493 1.964" />
      <geom class="collision" type="box" pos="-3.902 4.711 1.964" size="0.2 4.493 1.964" />
    </body>
    <body name="obstacle_gallery">
      <geom class="visual" material="wood" type="box" pos="-11.95 0 4.662" size="1.065 9.204 0.3" />
      <geom class="collision" type="box" pos="-11.95 0 4.662" size="1.065 9.204 0.3" />
    </body>
    <body name="obstacle_chandelier_0">
      <geom class="visual" material="gilt" type="ellipsoid" pos="7.165 0 6.854" size="0.7 0.7 0.6" />
      <geom class="collision" type="ellipsoid" pos="7.165 0 6.854" size="0.7 0.7 0.6" />
      <geom class="visual" material="gilt" type="capsule" fromto="7.165 0 7.454 7.165 0 15.7" size="0.03" />
      <geom class="collision" type="capsule" fromto="7.165 0 7.454 7.165 0 15.7" size="0.03" />
    </body>
    <body name="ooi_altarpiece">
      <geom class="visual" material="gilt" type="box" pos="12.96 0.4404 3.287" size="0.05 1.2 1.5" />
      <geom class="collision" type="box" pos="12.96 0.4404 3.287" size="0.05 1.2 1.5" />
      <site name="ooi_altarpiece_target" pos="12.91 0.4404 3.287" zaxis="-1 0 0" size="0.03" group="4" />
    </body>
    <body name="ooi_painting_s">
      <geom class="visual" material="canvas" type="box" pos="-8.501 -9.174 3.471" size="0.9 0.03 0.7" />
      <geom class="collision" type="box" pos="-8.501 -9.174 3.471" size="0.9 0.03 0.7" />
      <site name="ooi_painting_s_target" pos="-8.501 -9.144 3.471" zaxis="0 1 0" size="0.03" group="4" />
    </body>
    <body name="ooi_painting_n">
      <geom class="visual" material="canvas" type="box" pos="-6.902 9.174 4.868" size="0.9 0.03 0.7" />
      <geom class="collision" type="box" pos="-6.902 9.174 4.868" size="0.9 0.03 0.7" />
      <site name="ooi_painting_n_target" pos="-6.902 9.144 4.868" zaxis="0 -1 0" size="0.03" group="4" />
    </body>
    <body name="ooi_column_statue">
      <geom class="visual" material="stone" type="capsule" pos="3.235 3.793 3.085" size="0.22 0.5" />
      <geom class="collision" type="capsule" pos="3.235 3.793 3.085" size="0.22 0.5" />
      <site name="ooi_column_statue_target" pos="3.235 3.573 3.085" zaxis="0 -1 0" size="0.03" group="4" />
    </body>
    <body name="ooi_screen_relief">
      <geom class="visual" material="wood" type="box" pos="-4.102 -6.537 1.8" size="0.04 0.8 0.5" />
      <geom class="collision" type="box" pos="-4.102 -6.537 1.8" size="0.04 0.8 0.5" />
      <site name="ooi_screen_relief_target" pos="-4.152 -6.537 1.8" zaxis="-1 0 0" size="0.03" group="4" />
    </body>
  </worldbody>
</mujoco>
