<!--
  Arm of n = 3 revolute joints in the vertical plane under gravity: the "robot with n
  revolute joints" of exercise 2 (exam 2022-01-11).

  The plane is the world's x-z plane; joint axes are -y, so q_i > 0 turns a link from +x
  towards +z, and q = 0 is the arm stretched horizontally. Links are uniform thin rods:
  centre of mass at mid-length, barycentric inertia m l^2 / 12. The values below are
  defaults; sim/model.py overwrites them from a scenario's params (l, m, g0).
-->
<mujoco model="planar3r">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81">
    <flag autoreset="disable"/>
  </option>

  <default>
    <default class="arm">
      <!-- No range: a hinge wraps freely (a scenario may limit it, params.joint_range). -->
      <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>
      <default class="visual">
        <geom type="capsule" size="0.02" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="link" rgba="0.25 0.45 0.75 1"/>
  </asset>

  <worldbody>
    <light name="front" pos="0 -3 2" dir="0 1 -0.5"/>
    <geom name="base" class="visual" type="cylinder" size="0.04 0.03" zaxis="0 1 0"
          rgba="0.4 0.4 0.45 1"/>
    <body name="link1" childclass="arm">
      <joint name="q1"/>
      <inertial pos="0.25 0 0" mass="4" diaginertia="1e-6 0.08333333 0.08333333"/>
      <geom name="link1_geom" class="visual" fromto="0 0 0 0.5 0 0" material="link"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="q2"/>
        <inertial pos="0.2 0 0" mass="3" diaginertia="1e-6 0.04 0.04"/>
        <geom name="link2_geom" class="visual" fromto="0 0 0 0.4 0 0" material="link"/>
        <body name="link3" pos="0.4 0 0">
          <joint name="q3"/>
          <inertial pos="0.15 0 0" mass="2" diaginertia="1e-6 0.015 0.015"/>
          <geom name="link3_geom" class="visual" fromto="0 0 0 0.3 0 0" material="link"/>
          <site name="ee" pos="0.3 0 0" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="tau1" joint="q1"/>
    <motor name="tau2" joint="q2"/>
    <motor name="tau3" joint="q3"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0"/>
  </keyframe>
</mujoco>
