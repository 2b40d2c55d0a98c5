name: diverge
description: >
  Built to diverge (robustness, issue 9): exercise 1's law [i] with an enormous task gain
  kp = 3e4 1/s: kp * timestep = 30, far past the bound kp * timestep < 2 of the discrete
  task loop e(k+1) = (1 - kp h) e(k), on the RPR without torque limits. The task error
  grows about fourfold a step (measured) until MuJoCo flags a huge control, velocity and
  acceleration at step 10. Expected: exit 3 naming
  the step, the time, the joint and the warning, with the steps run before it recorded.
model: rpr
initial:
  q: [0.7853981633974483, 0.25, -0.7853981633974483]   # q-bar [rad, m, rad]
task:
  pdot_d: [0.2, -0.2]   # [m/s]
controller:
  type: min_energy_velocity
  kp: 3.0e+4            # [1/s] the divergent gain
  kv: 200.0             # [1/s]
duration: 0.5           # [s]
timestep: 0.001         # [s]
