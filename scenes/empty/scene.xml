<!--
  empty: a 12 m x 12 m hall with nothing in it, for flight tests and benchmarks
  (docs/flight.md). It follows docs/scene_convention.md: the flyable interior box, a floor
  geom named "floor" (an infinite collision plane; drawn as 2 m tiles for per-vertex lighting),
  headlight off and one dim ambient light, so that seven spotlights fit MuJoCo's eight.
  No walls, obstacles or objects of interest.
-->
<mujoco model="empty">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <statistic extent="8" center="0 0 2"/>
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <quality shadowsize="2048"/>
    <global offwidth="1280" offheight="960"/>
    <map znear="0.002" zfar="40"/>
  </visual>
  <custom>
    <numeric name="lightcrew_interior" data="-6 -6 0.3 6 6 6"/>
  </custom>
  <default>
    <default class="visual">
      <geom group="2" contype="0" conaffinity="0" mass="0"/>
    </default>
    <default class="collision">
      <geom group="3" rgba="0.9 0.2 0.2 0.3" mass="0"/>
    </default>
  </default>
  <asset>
    <material name="floor_stone" rgba="0.55 0.52 0.48 1" specular="0.1" shininess="0.2"/>
  </asset>
  <worldbody>
    <light name="ambient" directional="true" pos="0 0 10" dir="0 0 -1" diffuse="0 0 0"
           specular="0 0 0" ambient="0.06 0.06 0.06" castshadow="false"/>
    <geom class="collision" name="floor" type="plane" size="6 6 1"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-5 -5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-5 -3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-5 -1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-5 1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-5 3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-5 5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-3 -5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-3 -3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-3 -1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-3 1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-3 3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-3 5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-1 -5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-1 -3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-1 -1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-1 1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-1 3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="-1 5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="1 -5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="1 -3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="1 -1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="1 1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="1 3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="1 5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="3 -5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="3 -3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="3 -1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="3 1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="3 3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="3 5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="5 -5 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="5 -3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="5 -1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="5 1 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="5 3 0" material="floor_stone" castshadow="false"/>
    <geom class="visual" type="plane" size="1 1 0.1" pos="5 5 0" material="floor_stone" castshadow="false"/>
  </worldbody>
</mujoco>
