"""Drive testbed/PRSegment-v0 with the exam's constrained inverse dynamics as the policy.

    .venv/bin/python examples/gym_exam_policy.py

The environment is the packaged scenario ex3.yaml stepped by the testbed's own loop;
the exam's law (25) reads the state and returns the torque as the action, in physical
units (action_space="physical"; the default action space is [-1, 1]).
"""

import gymnasium as gym

import sim.envs  # noqa: F401 (registers the testbed/... environments)

env = gym.make("testbed/PRSegment-v0", action_space="physical")  # the packaged ex3.yaml
obs, info = env.reset(seed=0)
law = env.unwrapped.experiment.controller  # the exam's law (25), lambda_d = 0
law.reset(env.unwrapped.model, env.unwrapped.data)

total, done = 0.0, False
while not done:
    law(env.unwrapped.model, env.unwrapped.data)  # writes the torque into data.ctrl
    obs, reward, terminated, truncated, info = env.step(env.unwrapped.data.ctrl.copy())
    total += reward
    done = terminated or truncated

outcome = info.get("failure") or ("at B at rest" if terminated else "time limit")
print(f"t = {info['time']:.3f} s: s = {obs[4]:.4f} m along AB, lambda = {obs[5]:.2e} N, "
      f"return {total:.4f}, {outcome}")
