name: ex1_i
description: >
  Exercise 1 [i], eq. (2): the kinetic-energy-minimizing command J_M# pdot_d of the RPR
  at q = (pi/4, 0.25, -pi/4), pdot_d = (1, -1), computed from MuJoCo's M and J and
  realized by the velocity loop. Printed (5): qdot_r = (-2.1371, 0.0818, -0.0217).
errata: [E1, E2]
model: rpr
initial:
  q: [0.7853981633974483, 0.25, -0.7853981633974483]   # q-bar [rad, m, rad]
task:
  pdot_d: [1.0, -1.0]                                   # [m/s]
controller:
  type: min_energy_velocity
  kp: 0.0          # [1/s] the exam's open-loop command
  kv: 200.0        # [rad/s] bandwidth of the joint velocity loop
duration: 0.001    # [s] one step: the checks are about the command at q-bar
timestep: 0.001    # [s]
