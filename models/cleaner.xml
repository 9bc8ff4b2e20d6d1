<!--
  Cleaner: a round differential-drive robot the size of a household robot vacuum.

  Numbers after common robot vacuums: body radius 0.17 m and 8 cm tall, 3.2 kg in all,
  wheels of 35 mm radius 0.23 m apart, top speed 0.4 m/s (11.4 rad/s at the wheel). Two
  frictionless casters keep it level. Units: SI (m, kg, s, N, rad).

  Collision groups: wheels and casters (contype 1) touch the floor; the body (contype 2)
  touches the room's walls and obstacles (contype 2), never the floor. A wheel collides as a
  sphere of its radius (one contact under the axle; the tyre is drawn as a cylinder).

  This file holds the robot only; models/room.xml is the scene that includes it, and
  robolab.envs.cleaner builds the walls of a layout into that scene with mujoco.MjSpec.
-->
<mujoco model="cleaner">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="cleaner">
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="bumper">
        <geom contype="2" conaffinity="2" group="3" condim="3" friction="0.3 0.005 0.0001"/>
      </default>
      <default class="wheel">
        <joint type="hinge" axis="0 1 0" damping="0.002" armature="0.0005"/>
        <!-- A sphere of the wheel's radius, not the 2 cm wide cylinder of the tyre it stands for:
             one contact under the axle instead of up to two on the rim, so a fifth fewer
             physics operations a step (issue 11) and no scrub in turns (the effective track is
             the axle's 0.23 m). It touches only the floor (contype 1), where the two agree. -->
        <geom type="sphere" size="0.035" contype="1" conaffinity="1"
          condim="3" friction="0.7 0.005 0.0001" mass="0.1" group="3"/>
        <!-- Velocity servo: torque = kv (target - speed), saturating at 1.5 N m. -->
        <velocity kv="0.6" ctrlrange="-11.4 11.4" forcerange="-1.5 1.5"/>
      </default>
      <default class="caster">
        <!-- priority: the caster's condim="1" (frictionless) wins over the floor's condim 3;
             without it the casters drag and the robot hops. -->
        <geom type="sphere" size="0.012" contype="1" conaffinity="1" condim="1" priority="1"
          group="3" mass="0.01"/>
      </default>
      <default class="rangefinder">
        <site type="sphere" size="0.006" group="4"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="shell" rgba="0.92 0.92 0.94 1" specular="0.4" shininess="0.4"/>
    <material name="top" rgba="0.2 0.22 0.25 1"/>
    <material name="tyre" rgba="0.08 0.08 0.08 1"/>
    <material name="led" rgba="0.1 0.8 0.3 1" emission="0.6"/>
    <material name="footprint" rgba="0.2 0.5 1 0.25"/>
  </asset>

  <worldbody>
    <body name="robot" childclass="cleaner">
      <freejoint name="root"/>
      <!-- Chassis: a 3.0 kg disc (inertia of a solid cylinder r=0.17, h=0.08), its centre of
           mass 2 cm ahead of the axle so that the wheels carry about 5/6 of the weight and
           the front caster the rest; the rear caster rides 3 mm up and only touches when
           the robot pitches back. -->
      <inertial pos="0.02 0 0.05" mass="3.0" diaginertia="0.0233 0.0233 0.0434"/>
      <geom name="body" class="bumper" type="cylinder" size="0.17 0.04" pos="0 0 0.052"/>
      <geom name="shell" class="visual" type="cylinder" size="0.17 0.04" pos="0 0 0.052"
        material="shell"/>
      <geom name="lid" class="visual" type="cylinder" size="0.12 0.002" pos="0 0 0.093"
        material="top"/>
      <geom name="heading_led" class="visual" type="box" size="0.02 0.008 0.003"
        pos="0.13 0 0.093" material="led"/>
      <geom name="front_caster" class="caster" pos="0.12 0 0.012"/>
      <geom name="rear_caster" class="caster" pos="-0.12 0 0.015"/>
      <!-- What the brushes reach: with its side brushes the robot cleans a 0.5 m wide
           swath, the default tile size, so one pass along a row of tiles cleans it. -->
      <site name="footprint" type="cylinder" size="0.25 0.001" pos="0 0 0.002"
        material="footprint" group="4"/>
      <site name="imu" pos="0 0 0.05" size="0.01" group="4"/>
      <site name="range_0" class="rangefinder" pos="0.171 0 0.07" zaxis="1 0 0"/>
      <site name="range_1" class="rangefinder" pos="0.1209 0.1209 0.07" zaxis="1 1 0"/>
      <site name="range_2" class="rangefinder" pos="0 0.171 0.07" zaxis="0 1 0"/>
      <site name="range_3" class="rangefinder" pos="-0.1209 0.1209 0.07" zaxis="-1 1 0"/>
      <site name="range_4" class="rangefinder" pos="-0.171 0 0.07" zaxis="-1 0 0"/>
      <site name="range_5" class="rangefinder" pos="-0.1209 -0.1209 0.07" zaxis="-1 -1 0"/>
      <site name="range_6" class="rangefinder" pos="0 -0.171 0.07" zaxis="0 -1 0"/>
      <site name="range_7" class="rangefinder" pos="0.1209 -0.1209 0.07" zaxis="1 -1 0"/>
      <camera name="chase" pos="-0.9 0 0.6" xyaxes="0 -1 0 0.6 0 1" fovy="60"/>
      <body name="left_wheel" pos="0 0.115 0.035">
        <joint name="left_wheel" class="wheel"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_tyre" class="visual" type="cylinder" size="0.035 0.01" zaxis="0 1 0"
          material="tyre"/>
      </body>
      <body name="right_wheel" pos="0 -0.115 0.035">
        <joint name="right_wheel" class="wheel"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_tyre" class="visual" type="cylinder" size="0.035 0.01" zaxis="0 1 0"
          material="tyre"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_motor" joint="left_wheel" class="wheel"/>
    <velocity name="right_motor" joint="right_wheel" class="wheel"/>
  </actuator>

  <!-- noise: standard deviation of the reading in the sensor's unit; robolab applies it. -->
  <sensor>
    <jointpos name="left_encoder" joint="left_wheel" noise="0.002"/>
    <jointpos name="right_encoder" joint="right_wheel" noise="0.002"/>
    <jointvel name="left_wheel_speed" joint="left_wheel" noise="0.05"/>
    <jointvel name="right_wheel_speed" joint="right_wheel" noise="0.05"/>
    <gyro name="gyro" site="imu" noise="0.005"/>
    <accelerometer name="accelerometer" site="imu" noise="0.05"/>
    <rangefinder name="range_0" site="range_0" noise="0.01"/>
    <rangefinder name="range_1" site="range_1" noise="0.01"/>
    <rangefinder name="range_2" site="range_2" noise="0.01"/>
    <rangefinder name="range_3" site="range_3" noise="0.01"/>
    <rangefinder name="range_4" site="range_4" noise="0.01"/>
    <rangefinder name="range_5" site="range_5" noise="0.01"/>
    <rangefinder name="range_6" site="range_6" noise="0.01"/>
    <rangefinder name="range_7" site="range_7" noise="0.01"/>
  </sensor>
</mujoco>
