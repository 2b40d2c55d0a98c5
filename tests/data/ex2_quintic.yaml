name: ex2_quintic
description: >-
  Exercise 2 with a law of another design: a quintic state-to-rest plan that starts with
  zero acceleration and stops in q0 + 2 T qdot0 / 5 (tests/laws/ex2.py:Quintic). With
  design: own it is judged by the task's requirements (at rest at T, coordinated, tau
  continuous); the exam's closed forms of its cubic (q_f, qddot_0) are left out.
model: planar3r
design: own
initial:
  q: [0.3, -0.5, 0.8]        # [rad]
  qdot: [1.6, -1.2, 2.0]     # [rad/s]
controller:
  type: stop_to_rest
  T: 1.5                     # [s]
  law: ../laws/ex2.py:Quintic
duration: 2.5                # [s]
timestep: 1.0e-4             # [s]
