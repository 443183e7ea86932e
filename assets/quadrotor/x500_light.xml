<!--
  x500-class light UAV (a follower): the hull of x500_frame.xml and the camera UAV's 2-axis gimbal
  carrying a spotlight instead of the camera. Like every UAV geom, nothing of it casts a shadow:
  its hull would sit in its own spotlight's shadow map.
  Spotlight "spot": along the pitch body's +x, 1 cm ahead of the lamp's front face.
  attenuation "0 0 1": exact inverse square, so with the renderer's model
  pixel/255 = albedo * diffuse * cos(incidence) * cos(off_axis)^exponent / d^2 and
  diffuse = intensity_cd / full_scale_lux (lightcrew.sim.photometry): 5000 cd at 300 lux full
  scale gives diffuse 16.6667. cutoff 45 deg, exponent 9 (cos(45 deg)^9 = 0.044: a soft edge;
  half intensity at 22.6 deg off axis). The fleet builder sets diffuse from a requested intensity.
  Gimbal joints as in x500_camera.xml. Total mass 2.264 kg.
-->
<mujoco model="x500_light">
  <include file="x500_common.xml"/>
  <worldbody>
    <body name="base" pos="0 0 0.2" childclass="visual">
      <freejoint name="root"/>
      <include file="x500_frame.xml"/>
      <body name="gimbal_yaw" pos="0.12 0 -0.05">
        <joint name="gimbal_yaw" class="gimbal" type="hinge" axis="0 0 1"/>
        <inertial pos="0 0 -0.01" mass="0.04" diaginertia="1.5e-5 1.5e-5 1e-5"/>
        <geom name="gimbal_yaw_motor" type="cylinder" size="0.02 0.012" pos="0 0 -0.005" material="x500_gimbal"/>
        <geom name="gimbal_fork" type="box" size="0.01 0.045 0.004" pos="0 0 -0.02" material="x500_gimbal"/>
        <body name="gimbal_pitch" pos="0 0 -0.045">
          <joint name="gimbal_pitch" class="gimbal" type="hinge" axis="0 -1 0" range="-1.5708 0.7854"/>
          <inertial pos="0 0 0" mass="0.16" diaginertia="1.2e-4 1.4e-4 1.4e-4"/>
          <geom name="payload_collision" class="collision" type="box" size="0.045 0.035 0.03"/>
          <geom name="lamp_body" type="cylinder" size="0.032 0.035" zaxis="1 0 0" material="x500_gimbal"/>
          <geom name="lamp_face" type="cylinder" size="0.03 0.002" pos="0.036 0 0" zaxis="1 0 0" material="x500_lamp"/>
          <light name="spot" type="spot" mode="fixed" pos="0.048 0 0" dir="1 0 0" castshadow="true"
                 cutoff="45" exponent="9" attenuation="0 0 1"
                 diffuse="16.6667 16.6667 16.6667" ambient="0 0 0" specular="0.3 0.3 0.3"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
