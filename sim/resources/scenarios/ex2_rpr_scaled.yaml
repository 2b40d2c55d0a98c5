name: ex2_rpr_scaled
description: >-
  Exercise 2 [iii], scaled: the run of ex2_rpr with its motion time scaled to T' = k T,
  k = 2 |qdot0_i*| / (A_max_i* T) = 1.5 (errata E9), before running. The peak of
  max_i |qddot_i| / A_max_i is then exactly 1, reached by joint i* = q1 (index 0) at t = 0,
  and the robot still stops at q0 + T' qdot0 / 3. Timestep 1e-4 s (see ex2_rpr).
model: rpr
initial:
  q: [0.785, 0.25, -0.785]   # [rad, m, rad]
  qdot: [1.2, 0.3, -1.5]     # [rad/s, m/s, rad/s]
controller:
  type: stop_to_rest
  T: 0.8                     # [s] before scaling
  A_max: [2.0, 1.0, 3.0]     # [rad/s^2, m/s^2, rad/s^2]
  scale_time: true
duration: 2.0                # [s]
timestep: 1.0e-4             # [s]
sweep:
  qdot_max: [1.5, 0.3, 1.5]  # [rad/s, m/s, rad/s] |qdot0_i| bound of the random initial states
