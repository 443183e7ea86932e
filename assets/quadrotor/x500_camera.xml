<!--
  x500-class camera UAV (the formation's leader): the hull of x500_frame.xml and a 2-axis gimbal
  (yaw, then pitch) under the front of the hub carrying a MuJoCo camera.
  Camera "camera": looks along the pitch body's +x (the optical axis; gimbal at zero = straight
  ahead, level), image up = +z. fovy 73.7398 deg is the vertical field of view that gives 90 deg
  horizontal at a 4:3 image (tan(fovy/2) = tan(45 deg) * 3/4); render at 4:3 (640x480 by default).
  Gimbal joints: gimbal_yaw about +z (unlimited; the flight controller keeps it unwrapped),
  gimbal_pitch about -y, so a positive angle raises the optical axis; range -90 deg .. +45 deg.
  Total mass 2.264 kg. Holds only the robot: scenes attach it (lightcrew.sim.fleet).
-->
<mujoco model="x500_camera">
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
          <geom name="camera_body" type="box" size="0.04 0.03 0.028" material="x500_gimbal"/>
          <geom name="camera_lens" type="cylinder" size="0.018 0.01" pos="0.048 0 0" zaxis="1 0 0" material="x500_lens"/>
          <camera name="camera" pos="0.06 0 0" xyaxes="0 -1 0 0 0 1" fovy="73.7398"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
