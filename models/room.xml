<!--
  Room: the scene the cleaner drives in. It holds the floor, lights, skybox, the materials
  of walls, no-entry and push tiles, and the top-down camera, and includes the robot.

  The walls themselves depend on the layout (robolab/layouts.py) and are added by
  robolab.envs.cleaner with mujoco.MjSpec when an env is made, which also places the top
  camera over the room. Compiled as it is, this file is the robot on an empty floor.
-->
<mujoco model="room">
  <compiler angle="radian" autolimits="true"/>
  <!-- implicitfast, not RK4: mujoco.mjd_transitionFD refuses RK4. Timestep 10 ms, 5 physics
       steps a control step (issue 11; it was 5 ms x 10): with the wheels' sphere collision
       geoms (cleaner.xml) the bare physics of a control step costs 2.4x less CPU. The
       exact-walk follower reaches 95 % in 53.95 s on seed-room-a and 243.7 s on seed-office
       (53.1 and 239.2 s at 5 ms: +1.6 % and +1.9 %), no collisions. The odometry error per
       control step along seed-room-a's exact walk grows (1.3 to 2.8 mm rms in travel, 3.3 to
       5.7 mrad in heading: a wheel skids and leaves the floor for a physics step at a sharp
       change of command), so estimation.odometry.OdometryNoise was refitted at 10 ms
       (estimation/odometry_fit.py, run by benchmarks/cleaner.py), with skid terms for when
       the encoders and the gyro disagree. 0.01 s is also 2x MuJoCo's default contact time constant (0.02 s),
       the coarsest step at which contacts keep their stiffness. -->
  <option timestep="0.01" integrator="implicitfast" gravity="0 0 -9.81"/>

  <include file="cleaner.xml"/>

  <visual>
    <global offwidth="1280" offheight="1280"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <!-- As in cartpole.xml, for Mesa's software renderer: no multisampling and no shadows
         (the shadow pass halved the top view's frame rate). -->
    <quality shadowsize="0" offsamples="0"/>
    <rgba rangefinder="1 0.85 0.2 0.25"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.45 0.6 0.8" rgb2="0.05 0.05 0.1"
      width="32" height="192"/>
    <!-- A plain floor: texturing every pixel halves software GL's frame rate. The tiles' edges
         are drawn with the "grid" material by robolab.envs.room.build_room. -->
    <material name="floor" rgba="0.76 0.72 0.64 1"/>
    <material name="grid" rgba="0.6 0.57 0.5 1"/>
    <material name="wall" rgba="0.25 0.25 0.28 1"/>
    <material name="no_entry" rgba="0.95 0.55 0.1 1"/>
    <material name="push_yellow" rgba="0.95 0.85 0.1 0.85"/>
    <material name="push_blue" rgba="0.15 0.35 0.95 0.85"/>
    <material name="push_red" rgba="0.9 0.15 0.1 0.85"/>
    <material name="push_green" rgba="0.15 0.75 0.25 0.85"/>
    <material name="entrance" rgba="0.55 0.35 0.85 0.7"/>
    <material name="exit" rgba="0.95 0.45 0.75 0.7"/>
  </asset>

  <default>
    <default class="room">
      <default class="wall">
        <geom type="box" contype="2" conaffinity="2" condim="3" friction="0.3 0.005 0.0001"
          material="wall"/>
      </default>
      <default class="marking">
        <geom type="box" contype="0" conaffinity="0" group="1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 6" dir="0.2 0.3 -1" diffuse="0.5 0.5 0.5"
      castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="1" conaffinity="1"
      condim="3" friction="0.7 0.005 0.0001"/>
    <camera name="top" pos="0 0 5" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0 0 0 1 0 0 0 0 0"/>
  </keyframe>
</mujoco>
