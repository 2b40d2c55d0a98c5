name: ex1_avoid_i
description: >
  Exercise 1 [i] along a line past an obstacle: law (2) minimizes kinetic energy and ignores the obstacle, so the lower part of link 2 sweeps through it. The run must report the collision (min_clearance < 0; metric collided = 1) while tracking the line under 5 mm. Its twin ex1_avoid_ii adds the null-space term of (6) and stays clear.
model: rpr
params:
  tau_max: [1000.0, 1000.0, 200.0]   # [N, N, N m] motor limits of the velocity loop
initial:
  q: [0.7853981633974483, 0.25, -0.7853981633974483]   # q-bar [rad, m, rad], at rest
obstacle:
  center: [0.58, -0.21]   # [m] on the path of link 2's lower end under law [i]
  radius: 0.05            # [m]
  outcome: collision
task:
  pdot_d: [0.2, -0.2]            # [m/s] p_d(t) = p(0) + pdot_d t
  max_tracking_error: 0.005      # [m]
controller:
  type: min_energy_velocity
  kp: 20.0         # [1/s] task-space position gain
  kv: 200.0        # [rad/s] bandwidth of the joint velocity loop
duration: 1.5      # [s]
timestep: 0.001    # [s]
