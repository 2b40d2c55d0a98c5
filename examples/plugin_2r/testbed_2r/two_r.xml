<!--
  Planar 2R arm in the vertical plane (world x-z), joint axes -y: q_i > 0 turns a link
  from +x towards +z, q = 0 is the arm stretched horizontally. Gravity -9.81 along z.
  Links are uniform rods (explicit inertia: centre of mass at mid-length, m l^2 / 12).
  The numbers below are the defaults; testbed_2r/robot.py writes a scenario's params
  (l1 l2 m1 m2 g0) into them.
-->
<mujoco model="two_r">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>
    <geom type="capsule" size="0.02" contype="0" conaffinity="0" density="0" rgba="0.3 0.6 0.3 1"/>
  </default>

  <worldbody>
    <light name="front" pos="0 -3 2" dir="0 1 -0.5"/>
    <body name="link1">
      <joint name="q1"/>
      <inertial pos="0.3 0 0" mass="2" diaginertia="1e-6 0.06 0.06"/>
      <geom name="link1_geom" fromto="0 0 0 0.6 0 0"/>
      <body name="link2" pos="0.6 0 0">
        <joint name="q2"/>
        <inertial pos="0.25 0 0" mass="1.5" diaginertia="1e-6 0.03125 0.03125"/>
        <geom name="link2_geom" fromto="0 0 0 0.5 0 0"/>
        <site name="ee" pos="0.5 0 0" size="0.01"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="tau1" joint="q1"/>
    <motor name="tau2" joint="q2"/>
  </actuator>
</mujoco>
