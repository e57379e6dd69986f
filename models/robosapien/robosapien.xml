<!--
  RoboSapien toy humanoid, simplified for open-loop walking and dribbling (MuJoCo Menagerie conventions).
  Every dimension and parameter, with its source or assumption, is listed in README.md beside this file; the comments
  below name the source of each group. Nothing comes from a CAD model or a datasheet: "prototype" is the project's
  feasibility prototype, "assumption" a chosen value, "MuJoCo default" a value left at (or spelled out as) MuJoCo's.
  Units: metres, kilograms, seconds, radians.
-->
<mujoco model="robosapien">
  <compiler angle="radian" autolimits="true"/>

  <!-- 5 ms with implicitfast: converged (halved, no primitive's mean displacement moves more than ~2%); 10 ms passes
       that 10% criterion too, but clamps the solref time constants below 2 dt and pushes the ball less exactly
       (README, "Options and timestep"; benchmarks/bench_gait_timestep.py). Every other option (gravity 9.81, Newton solver, pyramidal
       cone, impratio 1, no air density or viscosity) is the MuJoCo default. -->
  <option timestep="0.005" integrator="implicitfast"/>

  <default>
    <default class="robosapien">
      <!-- Damping and armature (the gearbox's reflected rotor inertia): assumptions for a small geared toy motor; the
           armature also keeps the 5 ms step stable. Joint limits use the MuJoCo default solref / solimp. -->
      <joint type="hinge" damping="0.05" armature="0.005"/>
      <!-- kp 20 N m/rad, kv 0.5 N m s/rad: the prototype (kv = 0 fell). Force limit 3 N m: assumption. gear 1 (default):
           ctrl is the joint angle in rad, its range the joint's (inheritrange). -->
      <position kp="20" kv="0.5" inheritrange="1" forcerange="-3 3"/>
      <!-- The sole linkage: 0.01 s = 2 x timestep, the stiffest time constant MuJoCo applies unclamped at 5 ms;
           damping ratio 1 (critical). Assumption: a near-rigid linkage. solimp: MuJoCo default. -->
      <equality solref="0.01 1"/>
      <!-- The arms only swing (cosmetically): weaker servos, a quarter of the legs' kp (assumptions). -->
      <default class="arm">
        <joint damping="0.02" armature="0.002"/>
        <position kp="5" kv="0.1" forcerange="-1 1"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- contype 2 / conaffinity 1: touches the floor and a default (1/1) ball, never another robot geom.
           friction 1 0.005 0.0001 is the MuJoCo default, spelled out: sliding ~1 from the prototype (0.3 spun in
           place); torsional and rolling friction are unused at condim 3. solref / solimp: MuJoCo default.
           Masses: assumptions (README, "Dimensions and masses"); inertias follow from the shapes. -->
      <default class="collision">
        <geom group="3" contype="2" conaffinity="1" condim="3" friction="1 0.005 0.0001"/>
        <!-- 12 x 7 cm sole: the prototype (8 x 5 fell, 16 x 9 barely moved); 1.6 cm thick, 1 cm ahead of the ankle and
             0.3 kg (the toy's batteries sit low): assumptions. The sole's underside is 3 cm below the ankle. -->
        <default class="foot">
          <geom type="box" size="0.06 0.035 0.008" pos="0.01 0 -0.022" mass="0.3"/>
        </default>
        <!-- Shin: radius 1.8 cm, 0.12 kg: assumptions; its cap centres run from 1.2 cm below the hip to 1.5 cm above
             the ankle (the leg is 14 cm from hip to ankle). -->
        <default class="leg">
          <geom type="capsule" size="0.018" fromto="0 0 -0.012 0 0 -0.125" mass="0.12"/>
        </default>
        <!-- Arm: radius 1.5 cm, 11 cm between the cap centres, 0.1 kg, 1.2 cm outboard of the shoulder: assumptions. -->
        <default class="arm_geom">
          <geom type="capsule" size="0.015" fromto="0 0.012 -0.01 0 0.012 -0.12" mass="0.1"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- 0.245 = 0.03 (ankle above the sole) + 0.14 (leg) + 0.025 (hip below the waist) + 0.05 (waist below the trunk
         centre): the soles rest on z = 0. Trunk, head and pelvis sizes are assumptions sized to the toy's look and its
         ~35 cm height (head top 34.8 cm); trunk 0.66 kg, head 0.12 kg: assumptions. -->
    <body name="trunk" pos="0 0 0.245" childclass="robosapien">
      <freejoint name="root"/>
      <site name="imu" pos="0 0 0" size="0.005"/>
      <geom name="trunk_col" class="collision" type="box" size="0.04 0.065 0.05" mass="0.66"/>
      <geom name="trunk_vis" class="visual" type="box" size="0.04 0.065 0.05" rgba="0.15 0.15 0.15 1"/>
      <!-- chest plate and visor: visual only, sized by eye from photos of the toy (assumption; no mass, no contact) -->
      <geom name="chest_vis" class="visual" type="box" size="0.005 0.05 0.03" pos="0.04 0 0.01" rgba="0.8 0.8 0.8 1"/>

      <body name="head" pos="0 0 0.075">
        <geom name="head_col" class="collision" type="box" size="0.035 0.04 0.028" mass="0.12"/>
        <geom name="head_vis" class="visual" type="box" size="0.035 0.04 0.028" rgba="0.8 0.8 0.8 1"/>
        <geom name="visor_vis" class="visual" type="box" size="0.003 0.03 0.008" pos="0.035 0 0.005"
              rgba="0.2 0.2 0.6 1"/>
        <!-- 32.5 cm above the floor in the home pose, 40 deg below horizontal; a wide-angle lens with 100 deg between
             the top and bottom image edges and the barrel distortion `head_cam_dist` (README: "Sensors and camera"). -->
        <camera name="head_cam" pos="0.05 0 0.005" xyaxes="0 -1 0 0.6427876 0 0.7660444" fovy="100"/>
      </body>

      <!-- Joint ranges here and below are assumptions: the toy's joints are not specified; each range is well beyond the
           gait's amplitudes (README, "Joints and actuators") and is also the actuator's ctrlrange. -->
      <body name="l_arm" pos="0 0.085 0.035">
        <joint name="l_shoulder_pitch" axis="0 1 0" range="-2.5 2.5" class="arm"/>
        <geom name="l_arm_col" class="arm_geom"/>
        <geom name="l_arm_vis" class="visual" type="capsule" size="0.015" fromto="0 0.012 -0.01 0 0.012 -0.12"
              rgba="0.15 0.15 0.15 1"/>
      </body>
      <body name="r_arm" pos="0 -0.085 0.035">
        <joint name="r_shoulder_pitch" axis="0 1 0" range="-2.5 2.5" class="arm"/>
        <geom name="r_arm_col" class="arm_geom" fromto="0 -0.012 -0.01 0 -0.012 -0.12"/>
        <geom name="r_arm_vis" class="visual" type="capsule" size="0.015" fromto="0 -0.012 -0.01 0 -0.012 -0.12"
              rgba="0.15 0.15 0.15 1"/>
      </body>

      <body name="pelvis" pos="0 0 -0.05">
        <joint name="waist_roll" axis="1 0 0" range="-0.5 0.5"/>
        <!-- No collision geom; mass 0.18 kg: assumption, centred on the visual box. The inertia is that of a solid
             7 x 12 x 3 cm box of 0.18 kg (2.3e-4, 0.87e-4, 2.9e-4), rounded up. -->
        <inertial pos="0 0 -0.012" mass="0.18" diaginertia="0.00025 0.0001 0.0003"/>
        <geom name="pelvis_vis" class="visual" type="box" size="0.035 0.06 0.015" pos="0 0 -0.012"
              rgba="0.8 0.8 0.8 1"/>

        <!-- Hips 9 cm apart: the prototype (narrow hips fell). -->
        <body name="l_leg" pos="0 0.045 -0.025">
          <joint name="l_hip_yaw" axis="0 0 1" range="-0.5 0.5"/>
          <joint name="l_hip_pitch" axis="0 1 0" range="-0.8 0.8"/>
          <geom name="l_leg_col" class="leg"/>
          <geom name="l_leg_vis" class="visual" type="capsule" size="0.018" fromto="0 0 -0.012 0 0 -0.125"
                rgba="0.15 0.15 0.15 1"/>
          <body name="l_foot" pos="0 0 -0.14">
            <!-- Passive: the toy's leg linkage keeps the sole parallel to the pelvis (equality below). -->
            <joint name="l_ankle_pitch" axis="0 1 0" range="-0.8 0.8"/>
            <joint name="l_ankle_roll" axis="1 0 0" range="-0.5 0.5"/>
            <geom name="l_foot_col" class="foot"/>
            <geom name="l_foot_vis" class="visual" type="box" size="0.06 0.035 0.008" pos="0.01 0 -0.022"
                  rgba="0.8 0.8 0.8 1"/>
          </body>
        </body>

        <body name="r_leg" pos="0 -0.045 -0.025">
          <joint name="r_hip_yaw" axis="0 0 1" range="-0.5 0.5"/>
          <joint name="r_hip_pitch" axis="0 1 0" range="-0.8 0.8"/>
          <geom name="r_leg_col" class="leg"/>
          <geom name="r_leg_vis" class="visual" type="capsule" size="0.018" fromto="0 0 -0.012 0 0 -0.125"
                rgba="0.15 0.15 0.15 1"/>
          <body name="r_foot" pos="0 0 -0.14">
            <joint name="r_ankle_pitch" axis="0 1 0" range="-0.8 0.8"/>
            <joint name="r_ankle_roll" axis="1 0 0" range="-0.5 0.5"/>
            <geom name="r_foot_col" class="foot"/>
            <geom name="r_foot_vis" class="visual" type="box" size="0.06 0.035 0.008" pos="0.01 0 -0.022"
                  rgba="0.8 0.8 0.8 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint name="l_sole_parallel" joint1="l_ankle_pitch" joint2="l_hip_pitch" polycoef="0 -1 0 0 0"
           class="robosapien"/>
    <joint name="r_sole_parallel" joint1="r_ankle_pitch" joint2="r_hip_pitch" polycoef="0 -1 0 0 0"
           class="robosapien"/>
  </equality>

  <actuator>
    <position name="waist_roll_act" joint="waist_roll" class="robosapien"/>
    <position name="l_hip_yaw_act" joint="l_hip_yaw" class="robosapien"/>
    <position name="r_hip_yaw_act" joint="r_hip_yaw" class="robosapien"/>
    <position name="l_hip_pitch_act" joint="l_hip_pitch" class="robosapien"/>
    <position name="r_hip_pitch_act" joint="r_hip_pitch" class="robosapien"/>
    <position name="l_ankle_roll_act" joint="l_ankle_roll" class="robosapien"/>
    <position name="r_ankle_roll_act" joint="r_ankle_roll" class="robosapien"/>
    <position name="l_shoulder_pitch_act" joint="l_shoulder_pitch" class="arm"/>
    <position name="r_shoulder_pitch_act" joint="r_shoulder_pitch" class="arm"/>
  </actuator>

  <sensor>
    <jointpos name="waist_roll_pos" joint="waist_roll"/>
    <jointpos name="l_hip_yaw_pos" joint="l_hip_yaw"/>
    <jointpos name="r_hip_yaw_pos" joint="r_hip_yaw"/>
    <jointpos name="l_hip_pitch_pos" joint="l_hip_pitch"/>
    <jointpos name="r_hip_pitch_pos" joint="r_hip_pitch"/>
    <jointpos name="l_ankle_roll_pos" joint="l_ankle_roll"/>
    <jointpos name="r_ankle_roll_pos" joint="r_ankle_roll"/>
    <jointpos name="l_shoulder_pitch_pos" joint="l_shoulder_pitch"/>
    <jointpos name="r_shoulder_pitch_pos" joint="r_shoulder_pitch"/>
    <framequat name="trunk_quat" objtype="site" objname="imu"/>
    <gyro name="trunk_gyro" site="imu"/>
    <accelerometer name="trunk_acc" site="imu"/>
  </sensor>

  <keyframe>
    <!-- Standing: soles flat on z = 0, all joints at zero. -->
    <key name="home" qpos="0 0 0.245 1 0 0 0  0 0  0  0 0 0 0  0 0 0 0" ctrl="0 0 0 0 0 0 0 0 0"/>
  </keyframe>
  <custom>
    <!-- head_cam's lens: OpenCV radial distortion k1 k2 p1 p2 (tasks/perception/camera.py from_mujoco). -->
    <numeric name="head_cam_dist" data="-0.08 0.005 0 0"/>
  </custom>
</mujoco>
