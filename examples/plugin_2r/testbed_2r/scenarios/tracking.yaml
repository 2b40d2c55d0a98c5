# The plug-in's exercise on the plug-in's robot: the 2R tracks a sine per joint with
# computed torque. No file of the testbed names either: pip install -e examples/plugin_2r
description: 2R computed-torque tracking; the error follows ë + Kd ė + Kp e = 0
model: two_r
params: {l1: 0.6, l2: 0.5, m1: 2.0, m2: 1.5}
initial: {q: [0.2, -0.3], qdot: [0.0, 0.0]}
controller: {type: computed_torque, kp: 100.0, kd: 20.0}
reference: {offset: [0.3, -0.2], amplitude: [0.4, 0.3], frequency: [0.5, 0.8]}
duration: 2.0
timestep: 0.0005
