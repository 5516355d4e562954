<!--
  Two-axis gearless (direct-drive) fork mount with a 0.5 m class optical tube.

  A model of the kind of robotic telescope mount used in the paper's "Experimental validation"
  (Kozlowski et al. 2020 describe the real one; its mechanical data are unpublished). Every physical
  number below is an ESTIMATE chosen to reproduce the paper's identified vertical-axis inertia
  (J_hat = 30 kg m^2) and the 75 rad/s structural resonance it reports; models/README.md lists every
  value with its source.

  Kinematic chain (all hinges, SI units, radians):
    pier (fixed)
      az_rotor   joint az_motor : azimuth torque-motor rotor + turntable, axis z            J1 = 24
        fork     joint az_flex  : torsional compliance of the azimuth shaft, same axis z,   J2 = 6 (tube at zenith)
                                  stiffness k = 2.7e4 N m/rad, damping ratio 0.03
          el_rotor joint el_motor: elevation torque-motor rotor (in the +x fork arm), axis x J1 = 1.5
            tube   joint el_flex : compliance of the elevation trunnion, same axis x,       J2 = 6.5
                                  mode 115 rad/s, damping ratio 0.03
  Each axis is a two-mass system: w^2 = k (J1 + J2) / (J1 J2); damping c = 2 zeta sqrt(k J1 J2/(J1 + J2)).
  The compliance is a joint stiffness/damping on a second hinge (not springdamper, which would use the
  diagonal inertia of one joint instead of the two-mass mode).

  Inertias are given explicitly (<inertial>) on every body; the geoms are visual only (no collisions).
  qpos = 0 (keyframe "home"): azimuth 0, tube at zenith (optical axis along +z).
  Friction (LuGre), disturbances and the encoder are not in the MJCF: adrc_mj.mount adds them through
  data.qfrc_applied every physics step.
-->
<mujoco model="telescope_mount">
  <compiler angle="radian" autolimits="true"/>

  <!-- RK4, the engine's own (adrc_mj.mount.engine): with the LuGre friction at each of its stages one step a 1 ms
       period puts every Table 3 cost within 1 % of its converged value; implicitfast, first order, needed 16
       (docs/mount.md, "The physics step"). The engine sets the timestep to Ts / mount.substeps. -->
  <option integrator="RK4" timestep="0.001">
    <!-- no geom collides (contype 0): no collision detection to run -->
    <flag contact="disable"/>
  </option>

  <!-- The arena of each MjData: no contacts, at most the elevation's range limit as a constraint, so a step uses
       under 2 kB (measured: 1016 bytes of arena, 600 of stack); MuJoCo's default reserves 13 MB a simulation. -->
  <size memory="256K"/>

  <default>
    <default class="mount">
      <geom type="cylinder" contype="0" conaffinity="0" group="2" density="0"/>
      <joint type="hinge" damping="0" armature="0" frictionloss="0"/>
      <default class="visual">
        <geom material="anodised"/>
      </default>
      <!-- Vertical (azimuth) axis: k = 2.7e4 N m/rad (estimate),
           c = 2 * 0.03 * sqrt(2.7e4 * 24 * 6 / 30) = 21.6 N m s/rad. -->
      <default class="az_flex">
        <joint axis="0 0 1" stiffness="2.7e4" damping="21.6"/>
      </default>
      <!-- Horizontal (elevation) axis: k = 115^2 * 1.5 * 6.5 / 8 = 1.6118e4 N m/rad (estimate),
           c = 2 * 0.03 * sqrt(1.6118e4 * 1.5 * 6.5 / 8) = 8.41 N m s/rad. -->
      <default class="el_flex">
        <joint axis="1 0 0" stiffness="1.6118e4" damping="8.41"/>
      </default>
      <default class="direct_drive">
        <!-- Torque motors; the torque limit (if any) is applied by adrc_mj.mount, not here. -->
        <motor gear="1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="pier_grey" rgba="0.55 0.56 0.58 1"/>
    <material name="anodised" rgba="0.12 0.20 0.42 1"/>
    <material name="motor_black" rgba="0.08 0.08 0.09 1"/>
    <material name="tube_white" rgba="0.92 0.92 0.90 1"/>
    <material name="aperture_black" rgba="0.01 0.01 0.01 1"/>
    <material name="mirror" rgba="0.75 0.80 0.85 1" specular="1" shininess="1" reflectance="0.3"/>
    <material name="brass" rgba="0.78 0.62 0.30 1"/>
    <material name="steel" rgba="0.45 0.45 0.48 1"/>
  </asset>

  <worldbody>
    <!-- Pier: fixed to the floor, carries the azimuth stator. -->
    <body name="pier" childclass="mount">
      <inertial pos="0 0 0.5" mass="250" diaginertia="25 25 4"/>
      <geom name="pier_foot" size="0.40 0.03" pos="0 0 0.03" material="pier_grey"/>
      <geom name="pier_column" size="0.20 0.45" pos="0 0 0.50" material="pier_grey"/>
      <geom name="az_stator" size="0.52 0.05" pos="0 0 0.98" material="motor_black"/>

      <!-- Azimuth motor rotor + turntable ring (J_zz = 24 kg m^2). -->
      <body name="az_rotor" pos="0 0 1.03">
        <joint name="az_motor" axis="0 0 1"/>
        <inertial pos="0 0 0.02" mass="80" diaginertia="12 12 24"/>
        <geom name="az_ring" size="0.55 0.02" pos="0 0 0.02" material="steel"/>

        <!-- Fork: everything above the azimuth compliance (tube at zenith: 6 kg m^2 about z in total). -->
        <body name="fork" pos="0 0 0.04">
          <joint name="az_flex" class="az_flex"/>
          <inertial pos="0 0 0.30" mass="25" diaginertia="1.2 2.4 1.97"/>
          <geom name="fork_base" type="box" size="0.46 0.16 0.04" pos="0 0 0.04" class="visual"/>
          <geom name="fork_arm_px" type="box" size="0.04 0.12 0.33" pos="0.42 0 0.41" class="visual"/>
          <geom name="fork_arm_nx" type="box" size="0.04 0.12 0.33" pos="-0.42 0 0.41" class="visual"/>
          <geom name="el_stator" size="0.14 0.035" pos="0.48 0 0.66" euler="0 1.5707963 0"
                material="motor_black"/>
          <geom name="el_bearing" size="0.09 0.03" pos="-0.48 0 0.66" euler="0 1.5707963 0"
                material="motor_black"/>

          <!-- Elevation motor rotor in the +x arm (J_xx = 1.5 kg m^2), axis x through the arm tops. -->
          <body name="el_rotor" pos="0 0 0.66">
            <joint name="el_motor" axis="1 0 0" range="-1.75 1.75"/>
            <inertial pos="0.40 0 0" mass="8" diaginertia="1.5 0.75 0.75"/>
            <geom name="el_hub" size="0.11 0.03" pos="0.40 0 0" euler="0 1.5707963 0" material="steel"/>
            <geom name="trunnion_px" size="0.04 0.05" pos="0.33 0 0" euler="0 1.5707963 0" material="steel"/>
            <geom name="trunnion_nx" size="0.04 0.05" pos="-0.33 0 0" euler="0 1.5707963 0" material="steel"/>

            <!-- Optical tube assembly (0.5 m aperture, ~1.2 m long), optical axis +z at zenith.
                 Centre of mass 3 mm off the elevation axis (along y): a small gravity imbalance. -->
            <body name="tube" pos="0 0 0">
              <joint name="el_flex" class="el_flex"/>
              <inertial pos="0 0.003 0" mass="40" diaginertia="6.5 6.5 2.0"/>
              <geom name="tube_shell" size="0.30 0.50" pos="0 0 0.20" material="tube_white"/>
              <geom name="aperture" size="0.27 0.003" pos="0 0 0.702" material="aperture_black"/>
              <geom name="dew_shield" size="0.305 0.04" pos="0 0 0.66" material="motor_black"/>
              <geom name="secondary" size="0.08 0.03" pos="0 0 0.66" material="motor_black"/>
              <geom name="spider_x" type="box" size="0.27 0.004 0.02" pos="0 0 0.68" material="motor_black"/>
              <geom name="spider_y" type="box" size="0.004 0.27 0.02" pos="0 0 0.68" material="motor_black"/>
              <geom name="mirror_cell" size="0.31 0.05" pos="0 0 -0.33" material="motor_black"/>
              <geom name="primary" size="0.25 0.004" pos="0 0 -0.276" material="mirror"/>
              <geom name="focuser" size="0.05 0.06" pos="0 0 -0.44" material="brass"/>
              <geom name="camera_body" type="box" size="0.07 0.07 0.04" pos="0 0 -0.54" material="motor_black"/>
              <geom name="saddle_px" type="box" size="0.02 0.10 0.30" pos="0.31 0 0" class="visual"/>
              <geom name="saddle_nx" type="box" size="0.02 0.10 0.30" pos="-0.31 0 0" class="visual"/>
              <geom name="counterweight_bar" type="capsule" size="0.012 0.12" pos="0 -0.33 -0.20"
                    euler="1.5707963 0 0" material="steel"/>
              <geom name="counterweight" size="0.06 0.03" pos="0 -0.40 -0.20" euler="1.5707963 0 0"
                    material="steel"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="az" joint="az_motor" class="direct_drive"/>
    <motor name="el" joint="el_motor" class="direct_drive"/>
  </actuator>

  <keyframe>
    <!-- Tube at zenith, everything at rest, springs at their rest length. -->
    <key name="home" qpos="0 0 0 0" qvel="0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
