<!--
  The corn-field scene: physics options, sky, light and ground material, plus the robot.
  The field itself (ground heightfield, corn meshes and stalk colliders) is procedural and added by
  lerobot_rowturn/sim/world.py for every generated field.

  Rendering is set for a CPU (llvmpipe) renderer: no shadows and no multisampling, which cost
  50-65 ms and half the frame rate respectively.
-->
<mujoco model="cornfield">
  <include file="../terrasentia/terrasentia.xml"/>
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <size memory="20M"/>

  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.25 0.25 0.25" specular="0 0 0"/>
    <map znear="0.02" zfar="60"/>
    <rgba haze="0.72 0.8 0.9 1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.62 0.88" rgb2="0.9 0.93 0.97"
             width="128" height="128"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 10" dir="-0.3 -0.2 -1"
           diffuse="0.75 0.72 0.65" specular="0.1 0.1 0.1"/>
  </worldbody>
</mujoco>
