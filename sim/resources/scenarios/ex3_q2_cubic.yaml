name: ex3_q2_cubic
description: >-
  Exercise 3 with the second timing option: the cubic on the pseudo-coordinate q2
  instead of the path length, same law (25) with zero contact force. tau(0) =
  (189.80, 29.08) [N, N m] (E14), vdot_d(0) = 6 (y_A - y_B)(q2_B - q2_A) / T^2 = 0.3777.
errata: [E11, E14]
model: pr_segment
params:
  L: 1.0
  d2: 0.6
  m1: 15.0
  m2: 8.0
  I2: 1.2
  g0: 9.81
  A: [0.7, 2.0]
  B: [0.5, 1.0]
controller:
  type: constrained_inverse_dynamics
  T: 2.0
  timing: q2_cubic
duration: 2.0
# 0.2 ms: Euler's drift of the open-loop law at B is h T vdot_d(0) / 2 in q2 (0.35 mm of P).
timestep: 0.0002
integrator: euler
