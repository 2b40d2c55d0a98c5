name: ex1_ii
description: >
  Exercise 1 [ii], eq. (6): the command of [i] plus alpha (I - J_M# J) grad H_obs, with
  the circular obstacle at P_obs = (0.1 + l1 sqrt(2), -0.1) exactly, r = 0.05, alpha = 1.
  Printed (9): qdot_r = (-3.6742, 1.1577, -0.0373); printed H_obs = 0.0911 and
  b = (0.7007, -0.0646) come from P_obs rounded to 0.736 (E4: 0.09142 with the exact
  one), and the gradient is (8) without its 1/2 (E3).
errata: [E1, E2, E3, E4]
model: rpr
initial:
  q: [0.7853981633974483, 0.25, -0.7853981633974483]   # q-bar [rad, m, rad]
obstacle:
  center: [0.7363961030678927, -0.1]                    # [m] 0.1 + 0.45 sqrt(2), -0.1
  radius: 0.05                                          # [m]
task:
  pdot_d: [1.0, -1.0]                                   # [m/s]
controller:
  type: min_energy_velocity_avoid
  alpha: 1.0
  kp: 0.0          # [1/s] the exam's open-loop command
  kv: 200.0        # [rad/s]
duration: 0.001    # [s] one step: the checks are about the command at q-bar
timestep: 0.001    # [s]
