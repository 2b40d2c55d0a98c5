"""Gymnasium environments: the env checker, seeding, and the same bits as testbed run."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim.envs  # noqa: F401 (registers the environments)
from sim import runner
from tests.conftest import SCENARIOS

ENVS = {
    "testbed/RPRVelocity-v0": "ex1_avoid_ii.yaml",
    "testbed/PRSegment-v0": "ex3.yaml",
    "testbed/StopToRest-v0": "ex2_planar3r.yaml",
}


@pytest.mark.parametrize("env_id", ENVS)
def test_env_passes_gymnasiums_checker(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        # The checker recommends [-1, 1] action boxes; ours are physical units on purpose.
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENVS)
def test_spaces_are_float64_and_finite(env_id):
    env = gym.make(env_id)
    for space in (env.observation_space, env.action_space):
        assert space.dtype == np.float64
        assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float64 and env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0.0)
    assert isinstance(reward, float) and not truncated
    env.close()


@pytest.mark.parametrize("env_id", ["testbed/StopToRest-v0", "testbed/RPRVelocity-v0"])
def test_seeded_random_resets_repeat(env_id):
    env = gym.make(env_id)
    a, _ = env.reset(seed=7, options={"randomize": True, "qdot_max": 0.5})
    b, _ = env.reset(seed=8, options={"randomize": True, "qdot_max": 0.5})
    c, _ = env.reset(seed=7, options={"randomize": True, "qdot_max": 0.5})
    assert np.array_equal(a, c) and not np.array_equal(a, b)
    env.close()


def _same_as_testbed_run(env_id, policy_of):
    """Run the exam's law as the policy through the env; compare with testbed run."""
    scenario = SCENARIOS / ENVS[env_id]
    reference = runner.run(scenario).trajectory
    env = gym.make(env_id, scenario=scenario)
    raw = env.unwrapped
    obs, _ = env.reset()
    policy = policy_of(raw)
    q = [raw.data.qpos.copy()]
    truncated = terminated = False
    while not (truncated or terminated):
        obs, _, terminated, truncated, info = env.step(policy(raw.model, raw.data))
        assert "failure" not in info
        q.append(raw.data.qpos.copy())
    q = np.array(q)
    # Truncated at the scenario's duration, or (PRSegment) terminated at B at rest.
    assert len(q) == len(reference.q) or terminated and len(q) > 0.9 * len(reference.q)
    assert np.abs(q - reference.q[: len(q)]).max() <= 1e-12
    env.close()


def _torque_policy(raw):
    """The exam's controller (it writes data.ctrl) as a policy returning that torque."""
    controller = raw.experiment.controller
    controller.reset(raw.model, raw.data)

    def policy(m, d):
        controller(m, d)
        return d.ctrl.copy()

    return policy


def _velocity_policy(raw):
    """Exercise 1's law [ii] as a policy returning its command qdot_r."""
    law = raw.experiment.law
    law.reset(raw.model, raw.data)
    return lambda m, d: np.array(law(m, d))


def test_stop_to_rest_env_reproduces_testbed_run():
    _same_as_testbed_run("testbed/StopToRest-v0", _torque_policy)


def test_pr_segment_env_reproduces_testbed_run():
    _same_as_testbed_run("testbed/PRSegment-v0", _torque_policy)


def test_rpr_velocity_env_reproduces_testbed_run():
    _same_as_testbed_run("testbed/RPRVelocity-v0", _velocity_policy)


def test_pr_segment_lambda_is_the_normal_force_of_the_run():
    """The observation's lambda is the probe testbed run records (normal force at P)."""
    result = runner.run(SCENARIOS / "ex3.yaml")
    env = gym.make("testbed/PRSegment-v0")
    raw = env.unwrapped
    env.reset()
    policy = _torque_policy(raw)
    lam = []
    for _ in range(50):
        obs, *_ = env.step(policy(raw.model, raw.data))
        lam.append(obs[5])
    assert np.allclose(lam, result.trajectory.signals["normal_force"][:50, 0], atol=1e-12, rtol=0)


def test_collision_terminates_rpr_velocity():
    env = gym.make("testbed/RPRVelocity-v0", scenario=SCENARIOS / "ex1_avoid_i.yaml")
    raw = env.unwrapped
    env.reset()
    law = raw.experiment.law
    law.reset(raw.model, raw.data)
    for _ in range(2000):
        obs, reward, terminated, truncated, info = env.step(np.array(law(raw.model, raw.data)))
        if terminated or truncated:
            break
    assert terminated and info["collision"] and obs[-1] <= 0.0


def test_scenario_overrides_by_keyword():
    env = gym.make("testbed/RPRVelocity-v0", obstacle={"center": [1.5, 1.5]})
    assert np.allclose(env.unwrapped.scenario.obstacle.center, [1.5, 1.5])
    assert env.unwrapped.scenario.obstacle.radius == 0.05


def test_rgb_array_render():
    env = gym.make("testbed/StopToRest-v0", render_mode="rgb_array", width=160, height=120)
    env.reset()
    image = env.render()
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8 and image.std() > 0
    env.close()


def test_non_finite_action_is_refused():
    env = gym.make("testbed/StopToRest-v0")
    env.reset()
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0]))


def test_rpr_velocity_clearance_is_the_closed_form_of_eq_7():
    """The observation's H_obs (MuJoCo's capsule axes) equals sim.analytic.clearance."""
    from sim.analytic import clearance

    env = gym.make("testbed/RPRVelocity-v0")
    raw = env.unwrapped
    env.reset(seed=0)
    o = raw.obstacle
    for action in np.random.default_rng(3).uniform(-0.5, 0.5, size=(40, 3)):
        obs, *_ = env.step(action)
        h = clearance.rpr_clearance(raw.robot.params, raw.data.qpos, np.asarray(o.center), o.radius)
        assert abs(obs[-1] - h.value) <= 1e-12
