<!--
  Shared part of the x500-class airframe (PX4's x500 Gazebo model), included by x500_camera.xml
  and x500_light.xml. Units: SI (m, kg, s, N, rad). Body frame FLU (x forward, y left, z up),
  world ENU. docs/flight.md documents every number here.

  Rotors, PX4 quad-X numbering (rotor sites rotor1..rotor4):
    1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.
  Equal-spin rotors are diagonal (1 and 2, 3 and 4). A CCW rotor's reaction torque on the body is
  -k_m * thrust about +z, a CW rotor's +k_m * thrust; k_m = 0.016 m.
  Motors: ctrl = commanded rotor thrust in N, saturated to [0, 8.55] N by ctrlrange; the thrust
  follows through a first-order lag (filterexact, tau 0.02 s: PX4's x500 has 12.5 ms up and 25 ms
  down, which MuJoCo's single-constant filter cannot tell apart). The lag state is data.act.
-->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="x500">
      <!-- Collision shapes: hidden geom group 3, collide with everything, never drawn in shadows. -->
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1" condim="3" friction="0.8 0.02 0.001" castshadow="false"
              rgba="0.9 0.2 0.2 0.4"/>
      </default>
      <!-- Visual shapes: group 2, no contacts, no shadows. MuJoCo cannot keep a body out of one
           light's shadow map only, and a light UAV's hull sits inside its own spotlight's cone at
           some gimbal angles: so no UAV geom casts a shadow (a renderer may switch
           model.geom_castshadow on for the camera UAV's geoms at run time). -->
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0" castshadow="false"/>
        <site group="4"/>
      </default>
      <default class="motor">
        <general dyntype="filterexact" dynprm="0.02" gaintype="fixed" gainprm="1"
                 biastype="none" ctrlrange="0 8.55"/>
      </default>
      <!-- Gimbal servos: position loops with critical damping; torque limited to 0.3 N m. -->
      <default class="gimbal">
        <joint armature="2e-5" damping="1e-4"/>
        <position kp="0.5" dampratio="1" forcerange="-0.3 0.3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="x500_carbon" rgba="0.12 0.12 0.13 1" specular="0.3" shininess="0.4"/>
    <material name="x500_arm" rgba="0.2 0.2 0.22 1" specular="0.2"/>
    <material name="x500_prop_ccw" rgba="0.1 0.45 0.85 0.6"/>
    <material name="x500_prop_cw" rgba="0.85 0.45 0.1 0.6"/>
    <material name="x500_gimbal" rgba="0.25 0.25 0.27 1" specular="0.4"/>
    <material name="x500_lens" rgba="0.02 0.02 0.05 1" specular="0.9" shininess="0.9"/>
    <material name="x500_lamp" rgba="0.95 0.95 0.85 1" emission="0.8"/>
  </asset>

  <contact>
    <!-- base and gimbal_pitch are grandparent and grandchild: MuJoCo filters only parent-child. -->
    <exclude body1="base" body2="gimbal_pitch"/>
  </contact>

  <actuator>
    <general name="motor1" class="motor" site="rotor1" gear="0 0 1 0 0 -0.016"/>
    <general name="motor2" class="motor" site="rotor2" gear="0 0 1 0 0 -0.016"/>
    <general name="motor3" class="motor" site="rotor3" gear="0 0 1 0 0 0.016"/>
    <general name="motor4" class="motor" site="rotor4" gear="0 0 1 0 0 0.016"/>
    <position name="gimbal_yaw" class="gimbal" joint="gimbal_yaw"/>
    <position name="gimbal_pitch" class="gimbal" joint="gimbal_pitch" ctrlrange="-1.5708 0.7854"/>
  </actuator>

  <keyframe>
    <!-- Airborne at 1 m, level, gimbal centred, every rotor at hover thrust
         (total mass 2.264 kg x 9.81 m/s^2 / 4 = 5.55246 N). -->
    <key name="hover" qpos="0 0 1 1 0 0 0 0 0"
         ctrl="5.55246 5.55246 5.55246 5.55246 0 0" act="5.55246 5.55246 5.55246 5.55246"/>
  </keyframe>
</mujoco>
