<!--
  Differential-drive robot (TurtleBot3-Burger-like proportions), robot only: no floor, no light.

  Frame: x forward, y left, z up. The base body origin sits on the wheel axle, one wheel
  radius above the floor. mjnav loads this file through MjSpec and re-sizes it per robot
  (wheel radius R, track width L, body radius, mass, wheel-speed limit); the numbers below
  are the defaults R=0.033 m, L=0.16 m, body radius 0.1 m, mass 1 kg, 20 rad/s.

  Fidelity choices (see README "Physics fidelity"):
    - wheels are ellipsoids (R, R, half-width) with their z axis on the axle: a cylinder's
      flat edge scrubs when turning;
    - the caster is frictionless: condim=1 with priority=1 so the floor's friction does not win;
    - the centre of mass lies between axle and caster, low, so braking does not tip the robot;
    - velocity actuators (kv) on the wheel hinges, torque-limited; a little armature for stability;
    - wheels are in geom group 1, so line-of-sight rays (group 0 only) see chassis, not wheels.
-->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002"/>

  <default>
    <default class="diffdrive">
      <joint armature="0.0001" damping="0"/>
      <geom contype="1" conaffinity="1"/>
      <default class="wheel">
        <geom type="ellipsoid" size="0.033 0.033 0.01" zaxis="0 1 0" condim="3"
              friction="1 0.005 0.0001" mass="0.05" rgba="0.15 0.15 0.15 1" group="1"/>
        <joint type="hinge" axis="0 1 0"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" mass="0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.033" childclass="diffdrive">
      <freejoint name="root"/>
      <!-- chassis mass 0.9 kg; COM 3 cm behind the axle, on the axle's height -->
      <inertial pos="-0.03 0 0" mass="0.9" diaginertia="0.00228 0.00228 0.0045"/>
      <geom name="chassis" type="cylinder" size="0.1 0.02" pos="0 0 0.0035"
            mass="0" rgba="0.2 0.45 0.8 1"/>
      <geom name="caster" type="sphere" size="0.0165" pos="-0.07 0 -0.0165" mass="0"
            condim="1" priority="1" friction="0 0 0" rgba="0.5 0.5 0.5 1"/>
      <geom name="heading" class="visual" type="box" size="0.03 0.012 0.004"
            pos="0.06 0 0.0275" rgba="1 1 1 1"/>
      <site name="lookahead" pos="0.1 0 0.03" size="0.012" rgba="1 0.9 0 1" group="2"/>
      <site name="sensor" pos="0 0 0.03" size="0.01" rgba="0.9 0.1 0.1 1" group="2"/>
      <body name="wheel_left" pos="0 0.08 0">
        <joint name="wheel_left" class="wheel"/>
        <geom name="wheel_left" class="wheel"/>
      </body>
      <body name="wheel_right" pos="0 -0.08 0">
        <joint name="wheel_right" class="wheel"/>
        <geom name="wheel_right" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- kv = m R^2 / (2 T) for a 10 ms wheel-speed time constant; torque cap for 3 m/s^2 -->
    <velocity name="wheel_left" joint="wheel_left" kv="0.0545" ctrlrange="-20 20"
              forcerange="-0.0495 0.0495"/>
    <velocity name="wheel_right" joint="wheel_right" kv="0.0545" ctrlrange="-20 20"
              forcerange="-0.0495 0.0495"/>
  </actuator>
</mujoco>
