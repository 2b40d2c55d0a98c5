name: ex3
description: >-
  Exercise 3: the PR robot's end effector held on segment AB, rest-to-rest from A to B in
  T = 2 s with a cubic on the path length and zero contact force, law (25). The exam stops
  before tau(0); the corrected forms give tau(0) = (185.78, 28.65) [N, N m] (E14), with
  vdot_d(0) = 0.4201 (E13, not sddot_d(0) = 1.5297) and F(q0) = (-4.2707, 1) (E11).
errata: [E10, E11, E12, E13, E14]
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
  timing: path_cubic
duration: 2.0
# 0.2 ms: Euler's drift of the open-loop law at B is h T vdot_d(0) / 2 in q2 (0.35 mm of P).
timestep: 0.0002
integrator: euler
