name: ex2_qdot0
description: >-
  Exercise 2's state-to-rest law on the 3R arm of ex2_planar3r, over a grid of the first
  two joints' initial velocities (the third as in the scenario): how does the error of
  q(T) grow with |qdot0|? Runs batched (mujoco.batch), the law vectorized across episodes.
model: planar3r
initial:
  q: [0.3, -0.5, 0.8]        # [rad]
  qdot: [1.6, -1.2, 2.0]     # [rad/s]
controller: {type: stop_to_rest, T: 1.5}
duration: 2.5
timestep: 1.0e-4
sweep:
  initial.qdot.0: {grid: {from: -3.0, to: 3.0, n: 9}}   # [rad/s]
  initial.qdot.1: {grid: {from: -3.0, to: 3.0, n: 9}}   # [rad/s]
