<!-- A tiny scene for the mission tests (docs/scene_convention.md): a 10 m x 6 m x 5 m room,
     four walls, a pillar and a crate, a statue and a painting on the north wall. -->
<mujoco model="tiny_scene">
  <visual>
    <headlight active="0"/>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024"/>
  </visual>
  <custom>
    <numeric name="lightcrew_interior" data="0.2 0.2 0.3 9.8 5.8 4.8"/>
  </custom>
  <default>
    <default class="collision">
      <geom group="3" rgba="1 0 0 0.2"/>
    </default>
    <default class="visual">
      <geom group="2" contype="0" conaffinity="0"/>
    </default>
  </default>
  <worldbody>
    <light name="ambient" directional="true" pos="5 3 5" dir="0 0 -1" diffuse="0 0 0" ambient="0.1 0.1 0.1" castshadow="false"/>
    <geom name="floor" type="plane" size="5 3 0.1" pos="5 3 0" rgba="0.5 0.45 0.4 1"/>
    <body name="wall_south" pos="5 -0.1 2.5">
      <geom class="collision" type="box" size="5.2 0.1 2.5"/>
      <geom class="visual" type="box" size="5.2 0.1 2.5" rgba="0.8 0.8 0.75 1"/>
    </body>
    <body name="wall_north" pos="5 6.1 2.5">
      <geom class="collision" type="box" size="5.2 0.1 2.5"/>
      <geom class="visual" type="box" size="5.2 0.1 2.5" rgba="0.8 0.8 0.75 1"/>
    </body>
    <body name="wall_west" pos="-0.1 3 2.5">
      <geom class="collision" type="box" size="0.1 3 2.5"/>
      <geom class="visual" type="box" size="0.1 3 2.5" rgba="0.8 0.8 0.75 1"/>
    </body>
    <body name="wall_east" pos="10.1 3 2.5">
      <geom class="collision" type="box" size="0.1 3 2.5"/>
      <geom class="visual" type="box" size="0.1 3 2.5" rgba="0.8 0.8 0.75 1"/>
    </body>
    <body name="obstacle_pillar" pos="5 3 2.5">
      <geom class="collision" type="cylinder" size="0.4 2.5"/>
      <geom class="visual" type="cylinder" size="0.4 2.5" rgba="0.7 0.7 0.7 1"/>
    </body>
    <body name="obstacle_crate" pos="7.5 1.5 0.5">
      <geom class="collision" type="box" size="0.5 0.5 0.5"/>
      <geom class="visual" type="box" size="0.5 0.5 0.5" rgba="0.6 0.4 0.2 1"/>
    </body>
    <body name="ooi_statue" pos="2 3 0.75">
      <geom class="collision" type="box" size="0.3 0.3 0.75"/>
      <geom class="visual" type="box" size="0.3 0.3 0.75" rgba="0.9 0.9 0.9 1"/>
      <geom class="visual" type="sphere" size="0.25" pos="0 0 1.0" rgba="0.9 0.9 0.9 1"/>
      <site name="ooi_statue_target" pos="0 0 1.0" zaxis="1 0 0"/>
    </body>
    <body name="ooi_painting" pos="8 5.95 2.0">
      <geom class="collision" type="box" size="0.8 0.05 0.6"/>
      <geom class="visual" type="box" size="0.8 0.05 0.6" rgba="0.7 0.5 0.3 1"/>
      <site name="ooi_painting_target" pos="0 -0.05 0" zaxis="0 -1 0"/>
    </body>
  </worldbody>
</mujoco>
