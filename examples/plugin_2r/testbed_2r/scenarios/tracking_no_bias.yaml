# A wrong law, run through the same checks: without c + g the error leaves the closed form.
description: computed torque without c + g (fails error_dynamics and qddot_0)
model: two_r
initial: {q: [0.2, -0.3], qdot: [0.0, 0.0]}
controller: {type: computed_torque, kp: 100.0, kd: 20.0, law: testbed_2r.wrong_laws:NoBias}
reference: {offset: [0.3, -0.2], amplitude: [0.4, 0.3], frequency: [0.5, 0.8]}
duration: 2.0
timestep: 0.0005
expect: {fail: [error_dynamics, qddot_0]}
