<!--
  Planar RPR robot of exercise 1 (exam 2022-01-11), moving on a horizontal plane.

  Joint axes are vertical (z), so gravity does no work. Exam coordinates (x, y) are the
  world's (x, y). Links are uniform thin rods: centre of mass at mid-length and
  barycentric inertia m l^2 / 12 about z. Direct kinematics of the end effector P:
    p = (l1 c1 - q2 s1 + l3 c13,  l1 s1 + q2 c1 + l3 s13).
  Link 2 slides through the end of link 1, perpendicular to it, and spans q2 - l2 ... q2
  along that direction. The payload (mp, Ip) sits at P.

  The values below are the exam's data; sim/model.py overwrites every one of them from a
  scenario's params (l1 l2 l3 m1 m2 m3 mp Ip), so this file is the single model for all
  variants. The obstacle of exercise 1 is added by the builder when a scenario has one.
  Geoms are visual only (contype=conaffinity=0): the inertia is explicit per body.
-->
<mujoco model="rpr">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler">
    <flag autoreset="disable"/>
  </option>

  <default>
    <default class="rpr">
      <joint damping="0" armature="0" frictionloss="0"/>
      <motor ctrllimited="false"/>
      <default class="visual">
        <geom type="capsule" size="0.015" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="link" rgba="0.25 0.45 0.75 1"/>
    <material name="payload" rgba="0.9 0.6 0.1 1"/>
    <material name="floor" rgba="0.92 0.92 0.92 1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.01" pos="0 0 -0.05" material="floor"
          contype="0" conaffinity="0"/>
    <site name="origin" pos="0 0 0" size="0.01"/>

    <!-- Link 1: revolute q1 about z, rod along its local x. The hinges have no range:
         they wrap freely (a scenario may limit them, params.joint_range). -->
    <body name="link1" childclass="rpr">
      <joint name="q1" type="hinge" axis="0 0 1"/>
      <inertial pos="0.225 0 0" mass="10" diaginertia="1e-6 0.16875 0.16875"/>
      <geom name="link1_geom" class="visual" fromto="0 0 0 0.45 0 0" material="link"/>

      <!-- Link 2: prismatic q2 along link 1's normal, through the end of link 1. -->
      <body name="link2" pos="0.45 0 0">
        <joint name="q2" type="slide" axis="0 1 0" range="0 0.7"/>
        <inertial pos="0 -0.35 0" mass="10" diaginertia="0.40833333 1e-6 0.40833333"/>
        <geom name="link2_geom" class="visual" fromto="0 -0.7 0 0 0 0" material="link"/>

        <!-- Link 3: revolute q3 at the end of link 2; at q3 = 0 it is parallel to link 1. -->
        <body name="link3">
          <joint name="q3" type="hinge" axis="0 0 1"/>
          <inertial pos="0.175 0 0" mass="4" diaginertia="1e-6 0.04083333 0.04083333"/>
          <geom name="link3_geom" class="visual" fromto="0 0 0 0.35 0 0" material="link"/>

          <!-- Payload at the end effector P. -->
          <body name="payload" pos="0.35 0 0">
            <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
            <geom name="payload_geom" class="visual" type="sphere" size="0.03" material="payload"/>
            <site name="ee" pos="0 0 0" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Joint torques/forces; the low-level velocity loop of exercise 1 computes them. -->
  <actuator>
    <motor name="tau1" joint="q1" class="rpr"/>
    <motor name="tau2" joint="q2" class="rpr"/>
    <motor name="tau3" joint="q3" class="rpr"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0.78539816 0.25 -0.78539816"/>
  </keyframe>
</mujoco>
