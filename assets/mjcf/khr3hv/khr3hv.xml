<!--
  Kondo KHR-3HV (17-servo kit) with a sensor pad under each foot; the
  FlexiForce sensors on the pads are in scene.xml (they need the
  khr3hv.flexiforce plugin), so this file opens in plain MuJoCo.
  Authored for the khr3hv project from published figures only (no CAD or
  meshes from other models); licence: Apache-2.0, as the project.
  Sources of every number and the choices made: README.md next to this file.
-->
<mujoco model="khr3hv">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="khr3hv">
      <!-- KRS-2552RHV: damping is the motor's back-EMF, 1.373 N m / 7.48 rad/s,
           so a saturated servo tops out at its rated speed -->
      <joint armature="0.005" damping="0.18356" frictionloss="0.02"/>
      <position kp="20" kv="0.2" forcerange="-1.373 1.373" inheritrange="1"/>
      <default class="roll">
        <joint axis="1 0 0"/>
      </default>
      <default class="pitch">
        <joint axis="0 1 0"/>
      </default>
      <default class="yaw">
        <joint axis="0 0 1"/>
      </default>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
        <default class="servo">
          <geom material="servo"/>
        </default>
        <default class="bracket">
          <geom material="bracket"/>
        </default>
        <default class="shell">
          <geom material="shell"/>
        </default>
        <default class="chest">
          <geom material="accent"/>
        </default>
        <default class="visor">
          <geom material="visor"/>
        </default>
        <default class="plate">
          <geom material="bracket"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" density="0" material="collision"/>
        <default class="limb">
          <geom type="capsule"/>
        </default>
        <default class="box">
          <geom type="box"/>
        </default>
        <!-- the sole sits on the pad: on flat ground only the pad touches -->
        <default class="sole">
          <geom type="box"/>
        </default>
        <!-- contype 4: the pad meets flat ground; on a height field the sole
             is sampled by sphere points instead (khr3hv.scene) -->
        <default class="pad">
          <geom type="box" group="1" material="pad" friction="1 0.005 0.0001" contype="4" conaffinity="1"/>
          <site type="box" group="4" rgba="1 0.5 0 0.3"/>
        </default>
      </default>
      <site group="5" size="0.004" rgba="1 0 0 1"/>
      <default class="marker">
        <site group="5" size="0.004" rgba="1 0 0 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="servo" rgba="0.1 0.1 0.11 1"/>
    <material name="bracket" rgba="0.72 0.74 0.78 1" specular="0.6" shininess="0.6"/>
    <material name="shell" rgba="0.2 0.21 0.24 1"/>
    <material name="accent" rgba="0.75 0.12 0.1 1"/>
    <material name="visor" rgba="0.15 0.45 0.85 1" specular="0.8"/>
    <material name="pad" rgba="0.95 0.55 0.1 1"/>
    <material name="collision" rgba="0.3 0.6 0.3 0.4"/>
  </asset>

  <worldbody>
    <body name="torso" pos="0 0 0.3" childclass="khr3hv">
      <freejoint name="root"/>
      <inertial pos="-0.015 0 -0.005" mass="0.338" diaginertia="0.000491 0.000412 0.000282"/>
      <site name="imu" class="marker"/>
      <geom class="shell" size="0.030 0.040 0.0525"/>
      <geom class="chest" size="0.004 0.030 0.030" pos="0.031 0 0.012"/>
      <geom class="servo" size="0.012 0.016 0.020" pos="0.0115 0.037 0.040"/>
      <geom class="servo" size="0.012 0.016 0.020" pos="0.0115 -0.037 0.040"/>
      <geom name="torso_collision" class="box" size="0.030 0.040 0.0525"/>
      <body name="head" pos="0 0 0.0644">
        <inertial pos="0 0 0.022" mass="0.015" diaginertia="5.06e-06 4.53e-06 4.53e-06"/>
        <joint name="head_yaw" class="yaw" range="-1.178097 1.178097"/>
        <geom class="shell" size="0.020 0.022 0.022" pos="0 0 0.023"/>
        <geom class="visor" size="0.003 0.016 0.006" pos="0.020 0 0.028"/>
        <geom name="head_collision" class="limb" type="sphere" size="0.024" pos="0 0 0.023"/>
      </body>
      <body name="left_shoulder" pos="0.0115 0.049 0.0474">
        <inertial pos="0 0.01 0" mass="0.015" diaginertia="1.62e-06 1.62e-06 1e-06"/>
        <joint name="left_shoulder_pitch" class="pitch" range="-2.356194 2.356194"/>
        <geom class="bracket" size="0.012 0.010 0.012" pos="0 0.012 0"/>
        <body name="left_upper_arm" pos="0 0.032 0">
          <inertial pos="0 0 -0.04" mass="0.109" diaginertia="6.63e-05 6.63e-05 1.64e-05"/>
          <joint name="left_shoulder_roll" class="roll" range="-0.087266 2.356194"/>
          <geom class="servo" size="0.016 0.012 0.020" pos="0 0 -0.014"/>
          <geom class="servo" size="0.012 0.016 0.020" pos="0 0 -0.068"/>
          <geom name="left_upper_arm_collision" class="limb" fromto="0 0 -0.010 0 0 -0.075" size="0.013"/>
          <body name="left_forearm" pos="0 0 -0.0875">
            <inertial pos="0 0 -0.03" mass="0.032" diaginertia="1.13e-05 1.13e-05 3.33e-06"/>
            <joint name="left_elbow" class="pitch" range="-2.356194 2.356194"/>
            <geom class="bracket" size="0.012 0.002 0.022" pos="0 0.017 -0.014"/>
            <geom class="bracket" size="0.012 0.002 0.022" pos="0 -0.017 -0.014"/>
            <geom class="shell" size="0.010 0.010 0.018" pos="0 0 -0.045"/>
            <geom name="left_forearm_collision" class="limb" fromto="0 0 -0.010 0 0 -0.055" size="0.011"/>
          </body>
        </body>
      </body>
      <body name="right_shoulder" pos="0.0115 -0.049 0.0474">
        <inertial pos="0 -0.01 0" mass="0.015" diaginertia="1.62e-06 1.62e-06 1e-06"/>
        <joint name="right_shoulder_pitch" class="pitch" range="-2.356194 2.356194"/>
        <geom class="bracket" size="0.012 0.010 0.012" pos="0 -0.012 0"/>
        <body name="right_upper_arm" pos="0 -0.032 0">
          <inertial pos="0 0 -0.04" mass="0.109" diaginertia="6.63e-05 6.63e-05 1.64e-05"/>
          <joint name="right_shoulder_roll" class="roll" range="-2.356194 0.087266"/>
          <geom class="servo" size="0.016 0.012 0.020" pos="0 0 -0.014"/>
          <geom class="servo" size="0.012 0.016 0.020" pos="0 0 -0.068"/>
          <geom name="right_upper_arm_collision" class="limb" fromto="0 0 -0.010 0 0 -0.075" size="0.013"/>
          <body name="right_forearm" pos="0 0 -0.0875">
            <inertial pos="0 0 -0.03" mass="0.032" diaginertia="1.13e-05 1.13e-05 3.33e-06"/>
            <joint name="right_elbow" class="pitch" range="-2.356194 2.356194"/>
            <geom class="bracket" size="0.012 0.002 0.022" pos="0 0.017 -0.014"/>
            <geom class="bracket" size="0.012 0.002 0.022" pos="0 -0.017 -0.014"/>
            <geom class="shell" size="0.010 0.010 0.018" pos="0 0 -0.045"/>
            <geom name="right_forearm_collision" class="limb" fromto="0 0 -0.010 0 0 -0.055" size="0.011"/>
          </body>
        </body>
      </body>
      <body name="left_hip" pos="-0.0007 0.017 -0.06265">
        <inertial pos="0 0.0056 -0.0193" mass="0.07" diaginertia="1.71e-05 2.11e-05 1.46e-05"/>
        <joint name="left_hip_roll" class="roll" range="-0.240855 0.518363"/>
        <geom class="servo" size="0.016 0.012 0.020" pos="0 0 -0.006"/>
        <geom class="bracket" size="0.016 0.004 0.018" pos="0 0.0113 -0.022"/>
        <body name="left_thigh" pos="0 0.0113 -0.0385">
          <inertial pos="0 0 -0.0325" mass="0.103" diaginertia="4.68e-05 4.4e-05 1.82e-05"/>
          <joint name="left_hip_pitch" class="pitch" range="-2.076942 1.867502"/>
          <geom class="servo" size="0.012 0.016 0.020" pos="0 0 -0.012"/>
          <geom class="bracket" size="0.014 0.002 0.030" pos="0 0.017 -0.036"/>
          <geom class="bracket" size="0.014 0.002 0.030" pos="0 -0.017 -0.036"/>
          <geom class="servo" size="0.012 0.016 0.014" pos="0 0 -0.052"/>
          <geom name="left_thigh_collision" class="limb" fromto="0 0 -0.012 0 0 -0.053" size="0.016"/>
          <body name="left_shank" pos="0 0 -0.065">
            <inertial pos="0 0 -0.0325" mass="0.069" diaginertia="3.13e-05 2.95e-05 1.22e-05"/>
            <joint name="left_knee" class="pitch" range="0 1.755801"/>
            <geom class="bracket" size="0.014 0.002 0.030" pos="0 0.017 -0.032"/>
            <geom class="bracket" size="0.014 0.002 0.030" pos="0 -0.017 -0.032"/>
            <geom class="shell" size="0.003 0.015 0.022" pos="0.013 0 -0.032"/>
            <geom name="left_shank_collision" class="limb" fromto="0 0 -0.012 0 0 -0.053" size="0.015"/>
            <body name="left_ankle" pos="0 0 -0.065">
              <inertial pos="0 -0.0057 -0.0193" mass="0.069" diaginertia="1.68e-05 2.08e-05 1.44e-05"/>
              <joint name="left_ankle_pitch" class="pitch" range="-2.003638 1.708677"/>
              <geom class="servo" size="0.012 0.016 0.020" pos="0 0 -0.006"/>
              <geom class="servo" size="0.016 0.012 0.014" pos="0 -0.0115 -0.036"/>
              <body name="left_foot" pos="0 -0.0115 -0.0385">
                <!-- bracket (12 g) at the roll axis and sole plate (30 g) -->
                <inertial pos="0 0.0186 -0.0151" mass="0.042" diaginertia="2.1e-05 3.2e-05 4.9e-05"/>
                <joint name="left_ankle_roll" class="roll" range="-0.483456 0.165806"/>
                <geom class="bracket" size="0.010 0.014 0.005" pos="0 0 -0.005"/>
                <geom class="plate" size="0.054 0.036 0.00775" pos="0 0.026 -0.01775"/>
                <!-- sole and pad: a body of their own, so that a compliant
                     ground can carry its spring with the foot (terrains) -->
                <body name="left_sole">
                  <geom name="left_sole" class="sole" size="0.054 0.036 0.00775" pos="0 0.026 -0.01775"/>
                  <geom name="left_foot_pad" class="pad" size="0.054 0.036 0.0005" pos="0 0.026 -0.026"/>
                  <site name="left_foot_pad" class="pad" size="0.0545 0.0365 0.0015" pos="0 0.026 -0.026"/>
                  <site name="left_sole_center" class="marker" pos="0 0.026 -0.0265"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip" pos="-0.0007 -0.017 -0.06265">
        <inertial pos="0 -0.0056 -0.0193" mass="0.07" diaginertia="1.71e-05 2.11e-05 1.46e-05"/>
        <joint name="right_hip_roll" class="roll" range="-0.518363 0.240855"/>
        <geom class="servo" size="0.016 0.012 0.020" pos="0 0 -0.006"/>
        <geom class="bracket" size="0.016 0.004 0.018" pos="0 -0.0113 -0.022"/>
        <body name="right_thigh" pos="0 -0.0113 -0.0385">
          <inertial pos="0 0 -0.0325" mass="0.103" diaginertia="4.68e-05 4.4e-05 1.82e-05"/>
          <joint name="right_hip_pitch" class="pitch" range="-2.076942 1.867502"/>
          <geom class="servo" size="0.012 0.016 0.020" pos="0 0 -0.012"/>
          <geom class="bracket" size="0.014 0.002 0.030" pos="0 0.017 -0.036"/>
          <geom class="bracket" size="0.014 0.002 0.030" pos="0 -0.017 -0.036"/>
          <geom class="servo" size="0.012 0.016 0.014" pos="0 0 -0.052"/>
          <geom name="right_thigh_collision" class="limb" fromto="0 0 -0.012 0 0 -0.053" size="0.016"/>
          <body name="right_shank" pos="0 0 -0.065">
            <inertial pos="0 0 -0.0325" mass="0.069" diaginertia="3.13e-05 2.95e-05 1.22e-05"/>
            <joint name="right_knee" class="pitch" range="0 1.755801"/>
            <geom class="bracket" size="0.014 0.002 0.030" pos="0 0.017 -0.032"/>
            <geom class="bracket" size="0.014 0.002 0.030" pos="0 -0.017 -0.032"/>
            <geom class="shell" size="0.003 0.015 0.022" pos="0.013 0 -0.032"/>
            <geom name="right_shank_collision" class="limb" fromto="0 0 -0.012 0 0 -0.053" size="0.015"/>
            <body name="right_ankle" pos="0 0 -0.065">
              <inertial pos="0 0.0057 -0.0193" mass="0.069" diaginertia="1.68e-05 2.08e-05 1.44e-05"/>
              <joint name="right_ankle_pitch" class="pitch" range="-2.003638 1.708677"/>
              <geom class="servo" size="0.012 0.016 0.020" pos="0 0 -0.006"/>
              <geom class="servo" size="0.016 0.012 0.014" pos="0 0.0115 -0.036"/>
              <body name="right_foot" pos="0 0.0115 -0.0385">
                <!-- bracket (12 g) at the roll axis and sole plate (30 g) -->
                <inertial pos="0 -0.0186 -0.0151" mass="0.042" diaginertia="2.1e-05 3.2e-05 4.9e-05"/>
                <joint name="right_ankle_roll" class="roll" range="-0.165806 0.483456"/>
                <geom class="bracket" size="0.010 0.014 0.005" pos="0 0 -0.005"/>
                <geom class="plate" size="0.054 0.036 0.00775" pos="0 -0.026 -0.01775"/>
                <!-- sole and pad: a body of their own, so that a compliant
                     ground can carry its spring with the foot (terrains) -->
                <body name="right_sole">
                  <geom name="right_sole" class="sole" size="0.054 0.036 0.00775" pos="0 -0.026 -0.01775"/>
                  <geom name="right_foot_pad" class="pad" size="0.054 0.036 0.0005" pos="0 -0.026 -0.026"/>
                  <site name="right_foot_pad" class="pad" size="0.0545 0.0365 0.0015" pos="0 -0.026 -0.026"/>
                  <site name="right_sole_center" class="marker" pos="0 -0.026 -0.0265"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>


  <actuator>
    <position class="khr3hv" name="head_yaw" joint="head_yaw"/>
    <position class="khr3hv" name="left_shoulder_pitch" joint="left_shoulder_pitch"/>
    <position class="khr3hv" name="left_shoulder_roll" joint="left_shoulder_roll"/>
    <position class="khr3hv" name="left_elbow" joint="left_elbow"/>
    <position class="khr3hv" name="right_shoulder_pitch" joint="right_shoulder_pitch"/>
    <position class="khr3hv" name="right_shoulder_roll" joint="right_shoulder_roll"/>
    <position class="khr3hv" name="right_elbow" joint="right_elbow"/>
    <position class="khr3hv" name="left_hip_roll" joint="left_hip_roll"/>
    <position class="khr3hv" name="left_hip_pitch" joint="left_hip_pitch"/>
    <position class="khr3hv" name="left_knee" joint="left_knee"/>
    <position class="khr3hv" name="left_ankle_pitch" joint="left_ankle_pitch"/>
    <position class="khr3hv" name="left_ankle_roll" joint="left_ankle_roll"/>
    <position class="khr3hv" name="right_hip_roll" joint="right_hip_roll"/>
    <position class="khr3hv" name="right_hip_pitch" joint="right_hip_pitch"/>
    <position class="khr3hv" name="right_knee" joint="right_knee"/>
    <position class="khr3hv" name="right_ankle_pitch" joint="right_ankle_pitch"/>
    <position class="khr3hv" name="right_ankle_roll" joint="right_ankle_roll"/>
  </actuator>

  <sensor>
    <framequat name="torso_quat" objtype="site" objname="imu"/>
    <gyro name="torso_gyro" site="imu"/>
    <accelerometer name="torso_acc" site="imu"/>
  </sensor>

  <keyframe>
    <!-- settled on a flat floor at z = 0; ctrl holds each pose -->
    <key name="zero"
      qpos="-0.00015 0 0.29584 1 0 -0.00044 0
            0 0 0 0 0 0 0
            0.00073 0.00026 0.00027 0.00028 0.00221 -0.00073 0.00026 0.00027 0.00028 -0.00221"
      ctrl="0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
    <!-- the paper's stable position: both feet loaded, knees slightly bent -->
    <key name="stable"
      qpos="-0.00059 0 0.29174 1 0 -0.00194 0
            0 0.00002 0 0 0.00002 0 0
            0.00073 -0.24969 0.50394 -0.25032 0.00221 -0.00073 -0.24969 0.50394 -0.25032 -0.00221"
      ctrl="0 0 0 0 0 0 0 0 -0.25 0.5 -0.25 0 0 -0.25 0.5 -0.25 0"/>
    <!-- weight shifted onto one foot: centre of mass 14 mm inside that sole -->
    <key name="lean_left"
      qpos="-0.00054 0.00185 0.28955 0.99999 -0.00286 -0.0019 0.00013
            0 0.00002 0.00002 0 0.00002 0.00002 0
            -0.14253 -0.25019 0.50499 -0.25081 0.14905 -0.14069 -0.24919 0.50282 -0.24984 0.14223"
      ctrl="0 0 0 0 0 0 0 -0.14 -0.25 0.5 -0.25 0.14 -0.14 -0.25 0.5 -0.25 0.14"/>
    <key name="lean_right"
      qpos="-0.00054 -0.00185 0.28955 0.99999 0.00286 -0.0019 -0.00013
            0 0.00002 -0.00002 0 0.00002 -0.00002 0
            0.14069 -0.24919 0.50282 -0.24984 -0.14223 0.14253 -0.25019 0.50499 -0.25081 -0.14905"
      ctrl="0 0 0 0 0 0 0 0.14 -0.25 0.5 -0.25 -0.14 0.14 -0.25 0.5 -0.25 -0.14"/>
  </keyframe>
</mujoco>
