"""The native vector env (mujoco.batch) against N single environments."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sim  # noqa: F401 (registers the environments)
from sim import resources
from sim.envs.vector import TestbedVectorEnv

IDS = ["testbed/StopToRest-v0", "testbed/PRSegment-v0", "testbed/RPRVelocity-v0"]
N = 4


def _actions(env_id, steps, n, space, seed=0):
    rng = np.random.default_rng(seed)
    scale = 0.02 if env_id.endswith("StopToRest-v0") else 0.3
    return (scale * rng.uniform(-1, 1, (steps, n, *space.shape))).astype(space.dtype)


@pytest.mark.parametrize("env_id", IDS)
def test_vector_env_matches_single_envs(env_id):
    # Short episodes (an autoreset within the test) at a 1 ms step.
    kwargs = {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01}}
    if env_id.endswith("RPRVelocity-v0"):
        kwargs = {"duration": 0.02}
    options = {"randomize": True, "qdot_max": 0.5} if not env_id.endswith("PRSegment-v0") else None
    _matches_single_envs(env_id, kwargs, options)


@pytest.mark.parametrize("qdot2", [0.0, 10.0])
def test_pr_segment_vector_env_ends_at_b_at_rest_as_single_envs(qdot2):
    """goal_tol 1.5 m puts A within reach of B: at rest the first step ends the episode, at
    10 rad/s on q2 (3.6 rad/s after the step) it does not."""
    kwargs = {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01}, "goal_tol": 1.5}
    first = _matches_single_envs("testbed/PRSegment-v0", kwargs, {"qdot": [0.0, qdot2, 0.0]})
    assert first.all() if qdot2 == 0.0 else not first.any()


@pytest.mark.parametrize("seed", [16, 56])
def test_rpr_velocity_vector_env_collisions_as_single_envs(seed):
    """Random starts of these seeds put some arms in the obstacle: penalty and end."""
    first = _matches_single_envs("testbed/RPRVelocity-v0", {"duration": 0.02},
                                 {"randomize": True, "qdot_max": 0.5}, seed=seed)
    assert first.any() and not first.all()


def _matches_single_envs(env_id, kwargs, options, seed=5):
    """Step the vector env beside N single envs; the terminated flags of the first step."""
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv, TestbedVectorEnv)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    singles = [gym.make(env_id, **kwargs) for _ in range(N)]
    obs_v, _ = venv.reset(seed=seed, options=options)
    obs_s = np.array([e.reset(seed=seed + i, options=options)[0] for i, e in enumerate(singles)])
    assert np.abs(obs_v - obs_s).max() <= 1e-12
    steps = int(round(kwargs["duration"] / singles[0].unwrapped.dt)) + 3  # past one autoreset
    done = np.zeros(N, dtype=bool)
    n_resets = 0
    first = None
    for a in _actions(env_id, steps, N, venv.single_action_space):
        obs_v, r_v, term_v, trunc_v, info = venv.step(a)
        first = term_v.copy() if first is None else first
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP: this step resets the episode
                o, _ = e.reset(options=options)
                r, term, trunc = 0.0, False, False
                n_resets += 1
            else:
                o, r, term, trunc, _ = e.step(a[i])
            assert np.abs(obs_v[i] - o).max() <= 1e-12 * max(1.0, np.abs(o).max())
            assert abs(r_v[i] - r) <= 1e-12 and term_v[i] == term and trunc_v[i] == trunc
            done[i] = term or trunc
    assert n_resets >= N
    venv.close()
    return first


def test_vector_env_seeds_and_spaces_follow_gymnasium():
    venv = gym.make_vec("testbed/StopToRest-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert venv.single_action_space == gym.make("testbed/StopToRest-v0").action_space
    assert venv.action_space.shape == (3, 3) and venv.observation_space.shape == (3, 7)
    a, info = venv.reset(seed=1, options={"randomize": True})
    assert info["time"].shape == (3,) and info["_time"].all()  # gymnasium's `_key` masks
    b, _ = venv.reset(seed=1, options={"randomize": True})
    assert np.array_equal(a, b) and not np.array_equal(a[0], a[1])
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 3), np.float32))


def test_vector_env_reports_an_observation_out_of_bounds():
    venv = gym.make_vec("testbed/StopToRest-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        qdot_max=3.0)
    venv.reset(seed=0)
    a = np.ones((2, 3), np.float32)
    a[1] = 0.0
    for _ in range(1000):
        obs, reward, terminated, truncated, info = venv.step(a)
        if terminated[0]:
            break
    assert terminated[0] and info["_failure"][0] and not info["_failure"][1]
    assert "left its bound" in info["failure"][0] and reward[0] == -venv.proto.failure_penalty
    assert venv.observation_space.contains(obs.astype(np.float64))


def test_vector_env_raises_on_diverged_physics_naming_the_episode():
    from sim.errors import SimulationError

    venv = gym.make_vec("testbed/StopToRest-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        torque_limit=1e30, qdot_max=1e300)
    venv.reset(seed=0)
    a = np.zeros((3, 3), np.float32)
    a[2] = 1.0
    with pytest.raises(SimulationError, match="episode 2"):
        for _ in range(10):
            venv.step(a)


def test_pr_segment_vector_env_refuses_a_limit_on_q1():
    """lambda from qfrc_constraint would include the limit's force: refused, saying why."""
    from tests.test_envs import Q1_LIMITED

    with pytest.raises(ValueError, match="qfrc_constraint: a limit acts on dof 0"):
        gym.make_vec("testbed/PRSegment-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     **Q1_LIMITED)


def test_each_vector_env_lives_in_its_exercise_package_and_sim_envs_names_none():
    """#23: the record's vector_entry_point reaches the class; nothing in sim/envs names it."""
    from pathlib import Path

    from sim import registry

    envs_dir = Path(__file__).resolve().parents[1] / "sim" / "envs"
    source = "\n".join(p.read_text(encoding="utf-8") for p in sorted(envs_dir.glob("*.py")))
    found = 0
    for exercise in registry.all_exercises():
        for env_id, env in exercise.environments.items():
            if env.vector_entry_point is None:
                continue
            module, cls = env.vector_entry_point.split(":")
            package = env.entry_point.split(":")[0].rsplit(".", 1)[0]
            assert module.startswith(package + "."), (env_id, module, package)
            venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
            assert type(venv).__name__ == cls and isinstance(venv, TestbedVectorEnv)
            venv.close()
            single = env.entry_point.split(":")[1]
            assert cls not in source and single not in source, (env_id, cls)
            found += 1
    assert found >= 3


@pytest.mark.parametrize("action_space", ["normalized", "physical"])
def test_vector_env_commands_are_the_single_envs_with_asymmetric_bounds(action_space):
    """mid + half * clip(a) (or clip(a, lo, hi)) row by row, bit for bit, where mid != 0."""
    from sim.exercises.ex2.env import StopToRestEnv
    from sim.exercises.ex2.vector_env import StopToRestVectorEnv

    class Shifted(StopToRestEnv):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self._set_spaces(command_low=[-3.0, -1.0, 0.5], command_high=[5.0, 2.0, 0.75],
                             obs_low=self.observation_space.low, obs_high=self.observation_space.high,
                             obs_unit=self.obs_unit, obs_names=self.obs_names)

    class ShiftedVector(StopToRestVectorEnv):
        env_class = Shifted

    venv = ShiftedVector(5, action_space=action_space)
    single = Shifted(action_space=action_space)
    assert venv._mid is not None
    rng = np.random.default_rng(3)
    scale = 1.5 if action_space == "normalized" else 6.0
    for dtype in (np.float32, np.float64):
        a = (scale * rng.uniform(-1, 1, (5, 3))).astype(dtype)
        u = venv.to_command(a)
        for i in range(5):
            assert u[i].tolist() == single.to_command(a[i])
    with pytest.raises(ValueError, match="finite"):
        venv.to_command(np.full((5, 3), np.inf))
    venv.close()


def test_vector_env_unit_scale_matches_single_envs_with_physical_actions():
    """The physical action path and the unit scaling of the observation, through a reset."""
    kwargs = {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01},
              "action_space": "physical", "observation_scale": "unit"}
    _matches_single_envs("testbed/StopToRest-v0", kwargs, {"randomize": True, "qdot_max": 0.5})


# The compiled kernels against the numpy operations they replace (compiled=False): the
# exam's scenario of each env, random starts, actions beyond their bounds (clipped), the
# goal at B (goal_tol 1.5 m), collisions (seed 16 puts arms in the obstacle), an
# observation out of its bounds (qdot_max 3) and RPRVelocity without an obstacle.
KERNEL_CASES = [
    ("testbed/StopToRest-v0", {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01},
                               "qdot_max": 3.0}, {"randomize": True}, 3.0),
    ("testbed/StopToRest-v0", {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01},
                               "action_space": "physical", "observation_scale": "unit"},
     {"randomize": True}, 30.0),
    ("testbed/PRSegment-v0", {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01}},
     None, 1.5),
    ("testbed/PRSegment-v0", {"duration": 0.02, "timestep": 1e-3, "controller": {"T": 0.01},
                              "goal_tol": 1.5}, None, 0.0),
    ("testbed/RPRVelocity-v0", {"duration": 0.02}, {"randomize": True, "qdot_max": 0.5}, 1.5),
    ("testbed/RPRVelocity-v0", {"duration": 0.02,
                                "scenario": resources.scenarios() / "ex1_i.yaml"},
     {"randomize": True, "qdot_max": 0.5}, 1.5),
]


@pytest.mark.parametrize(("env_id", "kwargs", "options", "scale"), KERNEL_CASES)
def test_vector_env_kernels_match_their_numpy_reference(env_id, kwargs, options, scale):
    """Observations, rewards and flags to 1e-12, over autoresets; the same episodes end."""
    n = 6
    fast = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    ref = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                       compiled=False, **kwargs)
    assert fast.compiled and not ref.compiled
    if "scenario" in kwargs:
        assert fast.proto._rods is None  # no obstacle: H_obs is the env's far value
    obs_f, _ = fast.reset(seed=16, options=options)
    obs_r, _ = ref.reset(seed=16, options=options)
    assert np.abs(obs_f - obs_r).max() <= 1e-12
    rng = np.random.default_rng(1)
    space = fast.action_space
    ended = 0
    for _ in range(int(round(kwargs["duration"] / fast.proto.dt)) + 3):
        a = (scale * rng.uniform(-1, 1, space.shape)).astype(space.dtype)
        obs_f, r_f, term_f, trunc_f, info_f = fast.step(a)
        obs_r, r_r, term_r, trunc_r, info_r = ref.step(a)
        assert np.abs(obs_f - obs_r).max() <= 1e-12 * max(1.0, np.abs(obs_r).max())
        assert np.abs(r_f - r_r).max() <= 1e-12
        assert np.array_equal(term_f, term_r) and np.array_equal(trunc_f, trunc_r)
        assert np.array_equal(info_f.get("_failure", []), info_r.get("_failure", []))
        ended += int(term_r.sum())
    if scale == 0.0 or env_id.endswith("RPRVelocity-v0") and "scenario" not in kwargs:
        assert ended > 0  # the goal at B, a collision: the branch after the common case ran
    fast.close()
    ref.close()


def test_vector_env_action_map_and_bounds_kernels_match_numpy():
    """The action map bit for bit (float32 and float64, beyond the bounds), and the bounds'
    clip with its flag, a NaN included (fmax and fmin give the bound: changed)."""
    from sim.envs.vector import _action_map, _clip

    venv = gym.make_vec("testbed/PRSegment-v0", num_envs=5, vectorization_mode="vector_entry_point")
    ref = gym.make_vec("testbed/PRSegment-v0", num_envs=5, vectorization_mode="vector_entry_point",
                       compiled=False)
    rng = np.random.default_rng(4)
    for dtype in (np.float32, np.float64):
        a = (1.5 * rng.uniform(-1, 1, (5, 2))).astype(dtype)
        assert venv.to_command(a).tobytes() == ref.to_command(a).tobytes()
    u = np.zeros((5, 2))
    bad = np.zeros((5, 2))
    bad[3, 1] = np.nan
    assert not _action_map(bad, venv._a_lo, venv._a_hi, venv._half, venv._mid_or_zero, True, u)
    assert not u.any()  # nothing written
    lo, hi = venv._o_lo, venv._o_hi
    obs = rng.uniform(0.5, 1.0, lo.shape) * (lo + hi) / 2
    for change in (None, (1, 2, 2 * hi[1, 2]), (4, 0, 2 * lo[4, 0]), (2, 5, np.nan)):
        o = obs.copy()
        if change is not None:
            o[change[0], change[1]] = change[2]
        out = np.zeros_like(o)
        flag = _clip(o, lo, hi, out)
        assert flag == (change is not None)
        assert out.tobytes() == np.fmin(np.fmax(o, lo), hi).tobytes()
        assert flag == ref._clipped(o, np.zeros_like(o))
    venv.close()
    ref.close()
