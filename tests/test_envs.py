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


@pytest.mark.parametrize("observation_scale", ["physical", "unit"])
@pytest.mark.parametrize("action_space", ["normalized", "physical"])
@pytest.mark.parametrize("env_id", ENVS)
def test_env_passes_gymnasiums_checker_without_a_warning(env_id, action_space, observation_scale):
    env = gym.make(env_id, action_space=action_space, observation_scale=observation_scale)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if action_space == "physical":  # physical units on purpose: only that advice is expected
            warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENVS)
def test_default_action_space_is_normalized_float32(env_id):
    env = gym.make(env_id)
    space = env.action_space
    assert space.dtype == np.float32
    assert (space.low == -1).all() and (space.high == 1).all()
    assert env.observation_space.dtype == np.float64
    assert np.isfinite(env.observation_space.low).all() and np.isfinite(env.observation_space.high).all()
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float64 and env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(space.sample() * 0.0)
    assert isinstance(reward, float) and not truncated and env.observation_space.contains(obs)
    env.close()


@pytest.mark.parametrize("env_id", ENVS)
def test_normalized_action_maps_affinely_onto_the_physical_bounds(env_id):
    raw = gym.make(env_id).unwrapped
    lo, hi = raw.command_low, raw.command_high
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, lo.shape).astype(np.float32)
    expected = (lo + hi) / 2 + (hi - lo) / 2 * a.astype(np.float64)
    assert np.allclose(raw.to_command(a), expected, rtol=0, atol=1e-12 * np.abs(hi).max())
    assert np.array_equal(raw.to_command(np.full(lo.shape, -1, np.float32)), lo)
    assert np.array_equal(raw.to_command(np.full(lo.shape, 1, np.float32)), hi)
    assert np.array_equal(raw.to_command(np.full(lo.shape, 7, np.float32)), hi)  # clipped
    physical = gym.make(env_id, action_space="physical").unwrapped
    assert physical.action_space.dtype == np.float64
    assert np.array_equal(physical.action_space.low, lo) and np.array_equal(physical.action_space.high, hi)
    assert physical.to_command(expected) == expected.tolist()
    assert physical.to_command(3 * hi) == hi.tolist()


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_command_map_is_the_affine_map_of_the_clipped_action(n):
    """Every size (2 and 3 unrolled) against numpy, on bounds that are not symmetric."""
    from sim.environment import command_map

    rng = np.random.default_rng(n)
    lo = -rng.uniform(1, 5, n)
    hi = rng.uniform(0, 5, n)
    normalized = command_map(lo.tolist(), hi.tolist(), normalized=True)
    physical = command_map(lo.tolist(), hi.tolist(), normalized=False)
    for a in rng.uniform(-1.5, 1.5, (50, n)):
        expected = (lo + hi) / 2 + (hi - lo) / 2 * np.clip(a, -1, 1)
        assert np.allclose(normalized(a.tolist()), expected, rtol=0, atol=1e-15)
        assert physical((5 * a).tolist()) == np.clip(5 * a, lo, hi).tolist()
    a[-1] = np.nan
    assert normalized(a.tolist()) is None and physical(a.tolist()) is None


@pytest.mark.parametrize("env_id", ENVS)
def test_unit_observation_scale_divides_by_the_documented_units(env_id):
    physical = gym.make(env_id)
    unit = gym.make(env_id, observation_scale="unit")
    raw = unit.unwrapped
    rng = np.random.default_rng(1)
    o_p, _ = physical.reset(seed=3)
    o_u, _ = unit.reset(seed=3)
    assert np.abs(o_u).max() <= 1.0  # the scenario's initial state is about [-1, 1]
    actions = rng.uniform(-0.3, 0.3, (20, *unit.action_space.shape)).astype(np.float32)
    for a in actions:
        o_p, *_ = physical.step(a)
        o_u, *_ = unit.step(a)
        assert np.allclose(o_u, o_p / raw.obs_unit, rtol=1e-15, atol=0)
    assert np.allclose(unit.observation_space.high, physical.observation_space.high / raw.obs_unit)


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
    env = gym.make(env_id, scenario=scenario, action_space="physical")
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
    env = gym.make("testbed/PRSegment-v0", action_space="physical")
    raw = env.unwrapped
    env.reset()
    policy = _torque_policy(raw)
    lam = []
    for _ in range(50):
        obs, *_ = env.step(policy(raw.model, raw.data))
        lam.append(obs[5])
    assert np.allclose(lam, result.trajectory.signals["normal_force"][:50, 0], atol=1e-12, rtol=0)


# ex3 in 1 s, at 1 ms, with q1 limited to [1, 2]: the motion presses the carriage on q1 = 1.
Q1_LIMITED = {"params": {"joint_range": {"q1": [1.0, 2.0]}}, "duration": 1.0, "timestep": 1e-3,
              "controller": {"T": 1.0}}


def test_pr_segment_lambda_with_a_limit_on_q1_is_still_the_normal_force():
    """With a limit on q1 qfrc_constraint mixes in its force: lambda comes from efc rows."""
    from sim.environment import load_scenario

    scenario = load_scenario(SCENARIOS / "ex3.yaml", "", Q1_LIMITED)
    reference = runner.run(scenario).trajectory
    env = gym.make("testbed/PRSegment-v0", scenario=scenario, action_space="physical")
    raw = env.unwrapped
    env.reset()
    policy = _torque_policy(raw)
    lam = [env.step(policy(raw.model, raw.data))[0][5] for _ in range(reference.n_steps)]
    assert reference.q[:, 0].min() < 1.0  # the carriage is on its limit
    assert np.allclose(lam, reference.signals["normal_force"][:, 0], atol=1e-12, rtol=0)
    assert raw.lambda_weights is None and "limit" in raw.lambda_weights_refused


def test_collision_terminates_rpr_velocity():
    env = gym.make("testbed/RPRVelocity-v0", scenario=SCENARIOS / "ex1_avoid_i.yaml",
                   action_space="physical")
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

    env = gym.make("testbed/RPRVelocity-v0", action_space="physical")
    raw = env.unwrapped
    env.reset(seed=0)
    o = raw.obstacle
    for action in np.random.default_rng(3).uniform(-0.5, 0.5, size=(40, 3)):
        obs, *_ = env.step(action)
        h = clearance.rpr_clearance(raw.robot.params, raw.data.qpos, np.asarray(o.center), o.radius)
        assert abs(obs[-1] - h.value) <= 1e-12


def test_observation_out_of_bounds_ends_the_episode_and_says_why():
    env = gym.make("testbed/StopToRest-v0", qdot_max=3.0)
    obs, _ = env.reset()
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(np.ones(3, np.float32))
        if terminated:
            break
    assert terminated and not truncated and reward == -env.unwrapped.failure_penalty
    assert "qdot" in info["failure"] and "> 3 left its bound" in info["failure"]
    raw_obs = info["observation"]
    assert np.abs(raw_obs[3:6]).max() > 3.0  # the real observation, unclipped
    assert env.observation_space.contains(obs)  # the returned one, clipped into the space
    assert np.array_equal(obs, np.clip(raw_obs, env.observation_space.low, env.observation_space.high))


def test_diverged_physics_raises_a_simulation_error():
    from sim.errors import SimulationError

    env = gym.make("testbed/StopToRest-v0", torque_limit=1e30, qdot_max=1e300)
    env.reset()
    with pytest.raises(SimulationError, match="BADQACC|non-finite|BADCTRL"):
        for _ in range(10):
            env.step(np.ones(3, np.float32))
