<!--
  PR robot of exercise 3 (exam 2022-01-11) in the vertical plane, its end effector P held
  on the line through A and B.

  Exam coordinates (x, y), y vertical, are the world's (x, z); gravity is -g0 along z.
  q1: prismatic along the vertical (carriage of mass m1); q2: revolute about -y, so that
  q2 > 0 turns link 2 from +x towards +z. Link 2 has its centre of mass at d2 from joint 2
  and barycentric inertia I2; P is at distance L. Direct kinematics:
    p = (L c2, q1 + L s2).

  The constraint: a light guide body slides on a frictionless rail along AB (joint s,
  s = 0 at A, s = |AB| at B) and a connect equality holds the site "ee" on link 2 at the
  site "rail_point" on the guide. The guide adds one coordinate (nq = nv = 3) that the
  robot's dynamics do not see: M is block diagonal, M[2, 2] = guide mass.
  The values below are the exam's data; sim/model.py overwrites them from a scenario's
  params (L d2 m1 m2 I2 g0 A B), and places the rail on A, B.
-->
<mujoco model="pr_segment">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81">
    <flag autoreset="disable"/>
  </option>

  <default>
    <default class="pr">
      <joint damping="0" armature="0" frictionloss="0"/>
      <default class="visual">
        <geom type="capsule" size="0.02" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="link" rgba="0.25 0.45 0.75 1"/>
    <material name="carriage" rgba="0.4 0.4 0.45 1"/>
    <material name="rail" rgba="0.8 0.2 0.2 0.8"/>
  </asset>

  <worldbody>
    <light name="front" pos="0.5 -3 1.5" dir="0 1 0"/>
    <!-- Vertical guide of the prismatic joint, for the picture. -->
    <geom name="column" class="visual" fromto="0 0 -0.5 0 0 3" size="0.01" rgba="0.6 0.6 0.6 1"/>

    <!-- Carriage: prismatic q1 along the vertical. -->
    <body name="carriage" childclass="pr">
      <joint name="q1" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="15" diaginertia="1e-3 1e-3 1e-3"/>
      <geom name="carriage_geom" class="visual" type="box" size="0.05 0.03 0.05" material="carriage"/>

      <!-- Link 2: revolute q2, centre of mass at d2, P at L. -->
      <body name="link2">
        <joint name="q2" type="hinge" axis="0 -1 0" range="-3.14159265 3.14159265"/>
        <inertial pos="0.6 0 0" mass="8" diaginertia="1e-6 1.2 1.2"/>
        <geom name="link2_geom" class="visual" fromto="0 0 0 1 0 0" material="link"/>
        <site name="ee" pos="1 0 0" size="0.015"/>
      </body>
    </body>

    <!-- Rail on the line AB: origin at A, axis along B - A. -->
    <body name="guide" pos="0.7 0 2" childclass="pr">
      <joint name="s" type="slide" axis="-0.19611614 0 -0.98058068"/>
      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/>
      <site name="rail_point" pos="0 0 0" size="0.01"/>
    </body>
    <site name="A" pos="0.7 0 2" size="0.02" rgba="0 0.6 0 1"/>
    <site name="B" pos="0.5 0 1" size="0.02" rgba="0.6 0 0 1"/>
    <geom name="segment" class="visual" fromto="0.7 0 2 0.5 0 1" size="0.006" material="rail"/>
  </worldbody>

  <equality>
    <connect name="on_segment" site1="ee" site2="rail_point"/>
  </equality>

  <actuator>
    <motor name="f1" joint="q1" class="pr"/>
    <motor name="tau2" joint="q2" class="pr"/>
  </actuator>

  <keyframe>
    <!-- P at A: q2 = arccos(xA / L), q1 = yA - L sin q2, s = 0. -->
    <key name="home" qpos="1.28585716 0.79539883 0"/>
  </keyframe>
</mujoco>
