name: ex2_planar3r
description: >-
  Exercise 2 [i]-[ii]: the 3R arm under gravity, moving at t = 0, brought to rest in
  exactly T = 1.5 s by tau = M u + c + g with the cubic state-to-rest plan (errata E5-E8
  applied); closed forms q_f = q0 + T qdot0/3 and qddot_0 = -2 qdot0/T, then tau = g(q)
  holds it. Timestep 1e-4 s: semi-implicit Euler with the command held over a step misses
  q(T) by O(h |qdot0|), about 2e-4 rad here, so the closed forms are met to 1e-3 for
  |qdot0| up to 2 rad/s (the sweep's bound).
model: planar3r
initial:
  q: [0.3, -0.5, 0.8]        # [rad]
  qdot: [1.6, -1.2, 2.0]     # [rad/s]
controller:
  type: stop_to_rest
  T: 1.5                     # [s]
duration: 2.5                # [s]
timestep: 1.0e-4             # [s]
sweep:
  qdot_max: [2.0, 2.0, 2.0]  # [rad/s] |qdot0_i| bound of the random initial states
