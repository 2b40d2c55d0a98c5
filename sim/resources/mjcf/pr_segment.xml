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

  Fidelity of the constraint (exercise 3, issue 5). MuJoCo's equality is soft: its
  regularization is R = (1 - d)/d * w, with d the impedance (solimp) and w the inverse
  weights of the two bodies at qpos0, dominated by the guide's 1/mass. A step in the
  force demand is met at first only in the ratio A/(A + R) (A: the robot's mobility
  normal to the line); the deficit decays within a few time constants (solref). Under
  slowly varying demands the force is exact and the softness shows only as a violation.
  A heavier guide makes R smaller, but its inertia loads P along the line (the controller
  does not know it is there): a force m_guide sddot along AB, whose reaction normal to
  the line is a spurious lambda, and a drag on the motion that matters when the robot's
  own inertia along the path is small. Its weight is cancelled (gravcomp).
  Choice: guide 0.3 g with gravcomp, solimp d = 0.9999 (MuJoCo's maximum), solref (1 ms, 1),
  Euler at 0.2 ms (scenarios/ex3*.yaml).
  Measured error budget (tests/test_ex3.py, tests/test_constraint_fidelity.py):
    law (25) at the exam's data, A -> B in T = 2 s:
      max |normal force| 2.7e-4 N (bar 0.01 N): the guide's inertia, plus an O(h) part
        from Euler's step (the state moves with the new velocity, Adot qdot was of the old);
      max distance of P from the line 3.2e-9 m (bar 1e-4 m);
      |P(T) - B| 0.35 mm (bar 1 mm), |qdot(T)| 3.7e-4: Euler's O(h) drift of the open-loop
        law, h T qddot2_d(0) / 2 in q2 (0.35 mm of P at 0.2 ms, 1.8 mm at 1 ms);
      first-step accelerations (sddot_0, vdot_d_0, F_q0) within 5e-5 relative.
    seeded random torques ramped in over 0.1 s, pushing P off the line with 10-40 N:
      normal force vs lambda of (24) within 1.3 % (bar 2 %), vdot vs (23) within 0.8 %,
      P within 5e-6 m of the line; at 0.5 ms (time constant = 2 steps) within 1.0 %.
    a step in the force demand (torques switched on at t = 0): 38 % low at the first
      step, 2 % after 5 ms, 0.04 % after 10 ms.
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

      <!-- Link 2: revolute q2, centre of mass at d2, P at L; no range, it wraps freely. -->
      <body name="link2">
        <joint name="q2" type="hinge" axis="0 -1 0"/>
        <inertial pos="0.6 0 0" mass="8" diaginertia="1e-6 1.2 1.2"/>
        <geom name="link2_geom" class="visual" fromto="0 0 0 1 0 0" material="link"/>
        <site name="ee" pos="1 0 0" size="0.015"/>
      </body>
    </body>

    <!-- Rail on the line AB: origin at A, axis along B - A. -->
    <body name="guide" pos="0.7 0 2" childclass="pr" gravcomp="1">
      <joint name="s" type="slide" axis="-0.19611614 0 -0.98058068"/>
      <inertial pos="0 0 0" mass="0.0003" diaginertia="1e-10 1e-10 1e-10"/>
      <site name="rail_point" pos="0 0 0" size="0.01"/>
    </body>
    <site name="A" pos="0.7 0 2" size="0.02" rgba="0 0.6 0 1"/>
    <site name="B" pos="0.5 0 1" size="0.02" rgba="0.6 0 0 1"/>
    <geom name="segment" class="visual" fromto="0.7 0 2 0.5 0 1" size="0.006" material="rail"/>
  </worldbody>

  <equality>
    <!-- Stiffest soft constraint MuJoCo allows (impedance 0.9999 = mjMAXIMP), critically
         damped with time constant 1 ms (5 timesteps at the scenarios' 0.2 ms; MuJoCo raises
         it to 2 timesteps at larger ones). -->
    <connect name="on_segment" site1="ee" site2="rail_point"
             solref="0.001 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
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
