<!-- The telescope mount in a scene: floor, light and two cameras (Menagerie layout). -->
<mujoco model="telescope_mount scene">
  <include file="telescope_mount.xml"/>

  <statistic center="0 0 1.2" extent="2.0"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="120" elevation="-20" offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <!-- a smooth gradient: 128 px a face looks as 512 do, and each model copy carries 0.3 MB instead of 4.7 -->
    <texture type="skybox" builtin="gradient" rgb1="0.05 0.07 0.15" rgb2="0 0 0" width="128" height="768"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.22 0.24 0.26"
             rgb2="0.16 0.18 0.20" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="key" pos="1.5 -1.5 4" dir="-0.4 0.4 -1" directional="false" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <!-- Fixed view of the whole mount. -->
    <camera name="fixed" pos="3.4 -2.9 2.3" xyaxes="0.649 0.761 0 -0.142 0.121 0.982"/>
    <!-- Follows the optical tube (keeps it centred whatever the axes do). -->
    <camera name="track" mode="targetbody" target="tube" pos="1.6 -1.6 2.4"/>
  </worldbody>
</mujoco>
