name: ex1_avoid_ii
description: >
  Exercise 1 [ii] along the line of ex1_avoid_i past the same obstacle: the null-space term alpha (I - J_M# J) grad H_obs of (6) slides link 2 up (q2 grows, inside [0, l2]) and turns joints 1 and 3 so that P still follows the line; the rods never touch the obstacle and the tracking error stays under 5 mm.
model: rpr
params:
  tau_max: [1000.0, 1000.0, 200.0]   # [N, N, N m] motor limits of the velocity loop
initial:
  q: [0.7853981633974483, 0.25, -0.7853981633974483]   # q-bar [rad, m, rad], at rest
obstacle:
  center: [0.58, -0.21]   # [m] on the path of link 2's lower end under law [i]
  radius: 0.05            # [m]
  outcome: clear
task:
  pdot_d: [0.2, -0.2]            # [m/s] p_d(t) = p(0) + pdot_d t
  max_tracking_error: 0.005      # [m]
controller:
  type: min_energy_velocity_avoid
  alpha: 0.2       # null-space step: 1 would drive q2 to its limit l2 within the run
  kp: 20.0         # [1/s] task-space position gain
  kv: 200.0        # [rad/s] bandwidth of the joint velocity loop
duration: 1.5      # [s]
timestep: 0.001    # [s]
