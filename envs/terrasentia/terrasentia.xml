<!--
  Terrasentia-like under-canopy skid-steer robot (EarthSense TerraSentia, as in the paper's Gazebo URDF).

  Frame: the body origin is base_footprint, on the ground under the chassis centre; x forward, z up.
  Size 0.52 x 0.33 x 0.33 m, about 15 kg: chassis 11 kg, four 1 kg wheels of radius 0.09 m on a
  0.29 m wheelbase and a 0.27 m track (the MPC's "Lbase"). Each wheel has a velocity actuator limited to
  6 N m (the Gazebo plugin's torque); turning needs the wheels to scrub sideways, so the real yaw rate
  lags the commanded one. The camera housings are those of the paper's robot: front at (0.156, 0, 0.283),
  left and right at (0.156, +-0.11, 0.283) facing +-90 degrees; the cameras themselves come from a camera
  rig file beside this one (cameras.toml, the default), added to the base body when each field is built
  (lerobot_rowturn/sim/world.py). A 2-D lidar at (0.15, 0, 0.24).

  Collision classes: "wheel" spheres touch the ground (contype 1); "bumper" geoms (chassis and wheel
  discs) touch corn stalks (contype 2). Visual geoms are in group 0 and never collide.
-->
<mujoco model="terrasentia">
  <default>
    <default class="terrasentia">
      <geom contype="0" conaffinity="0" group="0" density="0"/>
      <default class="wheel">
        <geom type="sphere" size="0.09" contype="1" conaffinity="1" group="3" condim="3"
              friction="0.9 0.02 0.001" mass="1.0"/>
        <joint type="hinge" axis="0 1 0" damping="0.02" armature="0.01"/>
      </default>
      <default class="bumper">
        <geom contype="2" conaffinity="0" group="3" mass="0"/>
      </default>
      <default class="drive">
        <velocity kv="12" forcerange="-6 6" ctrlrange="-15 15"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="ts_body" rgba="0.86 0.86 0.84 1" specular="0.3"/>
    <material name="ts_dark" rgba="0.12 0.12 0.13 1"/>
    <material name="ts_tyre" rgba="0.06 0.06 0.06 1"/>
    <material name="ts_lens" rgba="0.05 0.05 0.08 1" specular="0.8"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0" childclass="terrasentia">
      <freejoint name="root"/>
      <site name="imu" pos="0 0 0.18"/>
      <!-- 2-D lidar (Hokuyo UST-10LX) as in the paper's Gazebo URDF; its scan plane is the site's xy plane. -->
      <site name="lidar" pos="0.15 0 0.24"/>
      <!-- Chassis: 10.6 kg box plus top cover, cameras 0.48 kg. -->
      <geom name="chassis" type="box" size="0.24 0.105 0.055" pos="0 0 0.175" mass="10.6" material="ts_body"/>
      <geom name="cover" type="box" size="0.2 0.09 0.02" pos="-0.02 0 0.245" mass="0.4" material="ts_dark"/>
      <geom name="mast" type="box" size="0.02 0.13 0.012" pos="0.156 0 0.263" mass="0.1" material="ts_dark"/>
      <geom name="cam_front_body" type="box" size="0.015 0.05 0.012" pos="0.13 0 0.283" mass="0.16" material="ts_dark"/>
      <geom name="cam_left_body" type="box" size="0.05 0.015 0.012" pos="0.156 0.085 0.283" mass="0.16" material="ts_dark"/>
      <geom name="cam_right_body" type="box" size="0.05 0.015 0.012" pos="0.156 -0.085 0.283" mass="0.16" material="ts_dark"/>
      <geom name="bumper_chassis" class="bumper" type="box" size="0.26 0.11 0.09" pos="0 0 0.19"/>

      <body name="wheel_fl" pos="0.145 0.135 0.09">
        <joint name="wheel_fl" class="wheel"/>
        <geom class="wheel"/>
        <geom type="cylinder" size="0.09 0.025" zaxis="0 1 0" material="ts_tyre"/>
        <geom type="cylinder" size="0.04 0.026" zaxis="0 1 0" material="ts_body"/>
        <geom class="bumper" type="cylinder" size="0.09 0.025" zaxis="0 1 0"/>
      </body>
      <body name="wheel_rl" pos="-0.145 0.135 0.09">
        <joint name="wheel_rl" class="wheel"/>
        <geom class="wheel"/>
        <geom type="cylinder" size="0.09 0.025" zaxis="0 1 0" material="ts_tyre"/>
        <geom type="cylinder" size="0.04 0.026" zaxis="0 1 0" material="ts_body"/>
        <geom class="bumper" type="cylinder" size="0.09 0.025" zaxis="0 1 0"/>
      </body>
      <body name="wheel_fr" pos="0.145 -0.135 0.09">
        <joint name="wheel_fr" class="wheel"/>
        <geom class="wheel"/>
        <geom type="cylinder" size="0.09 0.025" zaxis="0 1 0" material="ts_tyre"/>
        <geom type="cylinder" size="0.04 0.026" zaxis="0 1 0" material="ts_body"/>
        <geom class="bumper" type="cylinder" size="0.09 0.025" zaxis="0 1 0"/>
      </body>
      <body name="wheel_rr" pos="-0.145 -0.135 0.09">
        <joint name="wheel_rr" class="wheel"/>
        <geom class="wheel"/>
        <geom type="cylinder" size="0.09 0.025" zaxis="0 1 0" material="ts_tyre"/>
        <geom type="cylinder" size="0.04 0.026" zaxis="0 1 0" material="ts_body"/>
        <geom class="bumper" type="cylinder" size="0.09 0.025" zaxis="0 1 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="wheel_fl" class="drive" joint="wheel_fl"/>
    <velocity name="wheel_rl" class="drive" joint="wheel_rl"/>
    <velocity name="wheel_fr" class="drive" joint="wheel_fr"/>
    <velocity name="wheel_rr" class="drive" joint="wheel_rr"/>
  </actuator>

  <sensor>
    <velocimeter name="body_vel" site="imu"/>
    <gyro name="body_gyro" site="imu"/>
  </sensor>
</mujoco>
