<!--
  Hull of the x500-class airframe: the contents of body "base", included by both variants.
  Mass 2.064 kg (2.0 kg frame and battery + 4 x 0.016 kg rotors), inertia diag(0.02167, 0.02167,
  0.04) kg m^2, PX4's x500. Rotors at (+-0.174, +-0.174, 0.06) m. The hull's centre of mass sits
  11.6 mm behind the hub centre (battery moved back) so that with the 0.2 kg gimbal ahead of it the
  whole UAV balances: total centre of mass on the body z axis, 7.8 mm below the origin.
  Geoms without a class take the visual class (the base body's childclass in both variants).
-->
<mujoco>
  <inertial pos="-0.0116279 0 0" mass="2.064" diaginertia="0.02167 0.02167 0.04"/>

  <!-- Collision: hub, four rotor guards, two landing skids. -->
  <geom name="hub_collision" class="collision" type="box" size="0.1 0.08 0.045"/>
  <geom name="guard1_collision" class="collision" type="cylinder" size="0.14 0.025" pos="0.174 -0.174 0.06"/>
  <geom name="guard2_collision" class="collision" type="cylinder" size="0.14 0.025" pos="-0.174 0.174 0.06"/>
  <geom name="guard3_collision" class="collision" type="cylinder" size="0.14 0.025" pos="0.174 0.174 0.06"/>
  <geom name="guard4_collision" class="collision" type="cylinder" size="0.14 0.025" pos="-0.174 -0.174 0.06"/>
  <geom name="skid_left_collision" class="collision" type="capsule" size="0.012" fromto="-0.13 0.13 -0.188 0.13 0.13 -0.188"/>
  <geom name="skid_right_collision" class="collision" type="capsule" size="0.012" fromto="-0.13 -0.13 -0.188 0.13 -0.13 -0.188"/>

  <!-- Visual. -->
  <geom name="hub" type="box" size="0.09 0.07 0.035" material="x500_carbon"/>
  <geom name="battery" type="box" size="0.075 0.045 0.02" pos="0 0 0.055" material="x500_arm"/>
  <geom name="arm1" type="capsule" size="0.012" fromto="0 0 0.02 0.174 -0.174 0.04" material="x500_arm"/>
  <geom name="arm2" type="capsule" size="0.012" fromto="0 0 0.02 -0.174 0.174 0.04" material="x500_arm"/>
  <geom name="arm3" type="capsule" size="0.012" fromto="0 0 0.02 0.174 0.174 0.04" material="x500_arm"/>
  <geom name="arm4" type="capsule" size="0.012" fromto="0 0 0.02 -0.174 -0.174 0.04" material="x500_arm"/>
  <geom name="motor1_housing" type="cylinder" size="0.018 0.018" pos="0.174 -0.174 0.045" material="x500_carbon"/>
  <geom name="motor2_housing" type="cylinder" size="0.018 0.018" pos="-0.174 0.174 0.045" material="x500_carbon"/>
  <geom name="motor3_housing" type="cylinder" size="0.018 0.018" pos="0.174 0.174 0.045" material="x500_carbon"/>
  <geom name="motor4_housing" type="cylinder" size="0.018 0.018" pos="-0.174 -0.174 0.045" material="x500_carbon"/>
  <geom name="prop1" type="cylinder" size="0.127 0.002" pos="0.174 -0.174 0.066" material="x500_prop_ccw"/>
  <geom name="prop2" type="cylinder" size="0.127 0.002" pos="-0.174 0.174 0.066" material="x500_prop_ccw"/>
  <geom name="prop3" type="cylinder" size="0.127 0.002" pos="0.174 0.174 0.066" material="x500_prop_cw"/>
  <geom name="prop4" type="cylinder" size="0.127 0.002" pos="-0.174 -0.174 0.066" material="x500_prop_cw"/>
  <geom name="strut_fl" type="capsule" size="0.008" fromto="0.07 0.06 -0.03 0.07 0.13 -0.188" material="x500_arm"/>
  <geom name="strut_rl" type="capsule" size="0.008" fromto="-0.07 0.06 -0.03 -0.07 0.13 -0.188" material="x500_arm"/>
  <geom name="strut_fr" type="capsule" size="0.008" fromto="0.07 -0.06 -0.03 0.07 -0.13 -0.188" material="x500_arm"/>
  <geom name="strut_rr" type="capsule" size="0.008" fromto="-0.07 -0.06 -0.03 -0.07 -0.13 -0.188" material="x500_arm"/>
  <geom name="skid_left" type="capsule" size="0.01" fromto="-0.13 0.13 -0.188 0.13 0.13 -0.188" material="x500_arm"/>
  <geom name="skid_right" type="capsule" size="0.01" fromto="-0.13 -0.13 -0.188 0.13 -0.13 -0.188" material="x500_arm"/>

  <!-- Thrust sites (z up: thrust along +z) and the IMU at the centre of the hub. -->
  <site name="rotor1" pos="0.174 -0.174 0.06" size="0.01"/>
  <site name="rotor2" pos="-0.174 0.174 0.06" size="0.01"/>
  <site name="rotor3" pos="0.174 0.174 0.06" size="0.01"/>
  <site name="rotor4" pos="-0.174 -0.174 0.06" size="0.01"/>
  <site name="imu" pos="0 0 0" size="0.01"/>
</mujoco>
