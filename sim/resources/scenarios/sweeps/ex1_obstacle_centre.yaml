name: ex1_obstacle_centre
description: >-
  Exercise 1's law [ii] of ex1_avoid_ii with the obstacle's centre drawn around the
  scenario's (0.58, -0.21) m: where does alpha = 0.2 still keep the rods clear while P
  tracks the line? testbed sweep draws it; testbed run runs the scenario's point.
model: rpr
params:
  tau_max: [1000.0, 1000.0, 200.0]
initial:
  q: [0.7853981633974483, 0.25, -0.7853981633974483]
obstacle: {center: [0.58, -0.21], radius: 0.05, outcome: clear}
task: {pdot_d: [0.2, -0.2], max_tracking_error: 0.005}
controller: {type: min_energy_velocity_avoid, alpha: 0.2, kp: 20.0, kv: 200.0}
duration: 1.5
timestep: 0.001
sweep:
  obstacle.center.0: {uniform: [0.50, 0.66]}   # [m] x of the centre
  obstacle.center.1: {uniform: [-0.29, -0.13]} # [m] y of the centre
