name: ex2_as_printed
description: >-
  Exercise 2 with the printed formulas (13)-(16), which lose a factor T: the RPR (g = 0)
  with T = 1.5 s and A_max, time scaled by the printed k of (16) to T' = 2 s, under the
  printed law (15). Expected to fail: plan_qdot_0 (E5: the printed plan starts at
  qdot0 / T', not at the robot's qdot0), q_f (E7: printed q0 + qdot0/3 vs the simulated
  q(T')), qdot_T and rest_drift (E8: the robot is still moving at qdot0 (1 - 1/T') at T'
  and drifts on). qddot_0 and peak_accel_ratio pass: the printed (14), (15) and (16) agree
  with each other (a peak of 1 under the printed law); the printed k = 1.333 is not the
  k = 2.667 the corrected plan needs (E9, shown on its own by ex2_printed_k).
  Timestep 1e-4 s as in ex2_rpr.
expect: {fail: [q_f, qdot_T, rest_drift, plan_qdot_0]}
errata: [E5, E6, E7, E8]
model: rpr
initial:
  q: [0.3, 0.25, -0.785]     # [rad, m, rad]
  qdot: [1.2, 0.15, -0.9]    # [rad/s, m/s, rad/s]
controller:
  type: stop_to_rest
  T: 1.5                     # [s] before scaling
  A_max: [0.6, 1.0, 1.2]     # [rad/s^2, m/s^2, rad/s^2]
  scale_time: true
  formulas: printed
duration: 3.0                # [s]
timestep: 1.0e-4             # [s]
