name: ex2_printed_k
description: >-
  Erratum E9 on its own: the corrected state-to-rest law of ex2_rpr_scaled, time scaled by
  the printed k of (16), k = (1/T) sqrt(2 |qdot0_i*| / A_max_i*), instead of the minimum
  k = 2 |qdot0_i*| / (A_max_i* T). The corrected motion's peak acceleration falls as 1/k
  (not 1/k^2), so the printed k leaves the peak of max_i |qddot_i| / A_max_i away from 1:
  the peak_accel_ratio check fails. The robot still stops at rest at T' (q_f, qdot_T pass).
expect: {fail: [peak_accel_ratio]}
errata: [E9]
model: rpr
initial:
  q: [0.785, 0.25, -0.785]   # [rad, m, rad]
  qdot: [1.2, 0.3, -1.5]     # [rad/s, m/s, rad/s]
controller:
  type: stop_to_rest
  T: 0.8                     # [s] before scaling
  A_max: [2.0, 1.0, 3.0]     # [rad/s^2, m/s^2, rad/s^2]
  scale_time: true
  time_scaling: printed
duration: 2.0                # [s]
timestep: 1.0e-4             # [s]
