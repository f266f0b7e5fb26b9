<!-- The KHR-3HV on a flat floor. Licence: Apache-2.0, as the project. -->
<mujoco model="khr3hv scene">
  <include file="khr3hv.xml"/>

  <!-- the FlexiForce pad under each foot: needs the khr3hv.flexiforce
       plugin (import khr3hv); khr3hv.xml alone opens without it -->
  <extension>
    <plugin plugin="khr3hv.flexiforce">
      <instance name="left_foot_pressure_plugin"/>
      <instance name="right_foot_pressure_plugin"/>
    </plugin>
  </extension>

  <sensor>
    <plugin name="left_foot_pressure" instance="left_foot_pressure_plugin" objtype="site" objname="left_foot_pad"/>
    <plugin name="right_foot_pressure" instance="right_foot_pressure_plugin" objtype="site" objname="right_foot_pad"/>
  </sensor>

  <statistic center="0 0 0.2" extent="0.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <light pos="0.6 -0.6 1.2" dir="-0.4 0.4 -1" diffuse="0.4 0.4 0.4" castshadow="false"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <camera name="overview" mode="targetbody" target="torso" pos="0.55 -0.45 0.35"/>
  </worldbody>
</mujoco>
