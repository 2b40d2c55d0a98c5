name: ex3_segment_end
description: >-
  Exercise 3's law (25) over the end point B of the segment, from the exam's A: for which
  B does the robot stay on AB with zero normal force and arrive at B at rest in T? A grid
  of x_B and y_B; points the method cannot take (|x_B| >= L, a vertical or horizontal
  segment) are refused by the set-up and shown as infeasible. testbed sweep draws it;
  testbed run runs the exam's point.
model: pr_segment
params: {L: 1.0, d2: 0.6, m1: 15.0, m2: 8.0, I2: 1.2, g0: 9.81, A: [0.7, 2.0], B: [0.5, 1.0]}
controller: {type: constrained_inverse_dynamics, T: 2.0, timing: path_cubic}
duration: 2.0
timestep: 0.0002
sweep:
  params.B.0: {grid: {from: -0.4, to: 1.0, n: 8}}   # [m] x_B, up to the reach L
  params.B.1: {grid: {from: 0.2, to: 1.8, n: 6}}    # [m] y_B
