name: ex2_rpr
description: >-
  Exercise 2 [iii]: the RPR on the horizontal plane (g = 0), T = 0.8 s, with acceleration
  bounds A_max that the unscaled motion violates (peak ratio 1.5 on q1, at t = 0). Check k:
  the closed form k = 2 |qdot0_i*| / (A_max_i* T) (E9) equals the measured peak of
  max_i |qddot_i| / A_max_i. Timestep 1e-4 s so that q(T) is met to 1e-3 (Euler's
  O(h |qdot0|) error); q2 stays inside [0, l2], away from the joint limits.
model: rpr
initial:
  q: [0.785, 0.25, -0.785]   # [rad, m, rad]
  qdot: [1.2, 0.3, -1.5]     # [rad/s, m/s, rad/s]
controller:
  type: stop_to_rest
  T: 0.8                     # [s]
  A_max: [2.0, 1.0, 3.0]     # [rad/s^2, m/s^2, rad/s^2]
duration: 1.5                # [s]
timestep: 1.0e-4             # [s]
sweep:
  qdot_max: [1.5, 0.3, 1.5]  # [rad/s, m/s, rad/s] |qdot0_i| bound of the random initial states
