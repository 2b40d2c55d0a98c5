name: ex3_as_printed
description: >-
  Exercise 3 with the printed law: F(q0) = (4.27, 1) without its minus sign (E11) and
  vdot_d = sddot_d, the path acceleration taken for the pseudo-acceleration v = D qdot
  (E13). The printed numbers give tau(0) = (381.03, 61.15), not (185.78, 28.65); the
  command pushes P against the line (a normal force appears) and P does not stop at B.
expect: {fail: [F_q0, lambda_max, p_T, qdot_T, Delta, sddot_0, vdot_d_0, tau_0]}
errata: [E11, E13, E14]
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
  formulas: printed
duration: 2.0
timestep: 0.0002
integrator: euler
