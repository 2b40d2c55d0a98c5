"""Native vector environments: N episodes of one testbed environment on mujoco.batch.

``gymnasium.make_vec("testbed/StopToRest-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` builds the vector env that the exercise's
record names (its Environment's ``vector_entry_point``), a subclass of TestbedVectorEnv
defined beside the exercise's single environment (``sim/exercises/<ex>/vector_env.py``). A
single environment of the same kind (the prototype) gives the scenario, the model, the
spaces and the per-step constants; the N episodes are the rows of a persistent
``mujoco.batch.Batch`` (one MjData each, stepped on a thread pool), and the action
mapping, observation, reward and bounds are (N, ...) numpy arrays. Each batched step is
mj_step followed by the velocity stage at the new state, so what the vector env reads is
what the single environment reads after its loop's mj_step1 (tests: to 1e-12).

Autoreset follows gymnasium's AutoresetMode.NEXT_STEP: the step after an episode ended
resets it (reward 0, not terminated, not truncated) and returns its first observation;
an autoreset uses the options of the last reset() (random starts stay random), where
SyncVectorEnv passes none.
Episode i of ``reset(seed=s)`` is seeded s + i, as SyncVectorEnv seeds its envs. Infos
hold ``time`` (N,) and, for an episode whose observation left its bounds, ``failure``
(with the ``_failure`` mask); a MuJoCo warning or a non-finite state raises
SimulationError naming the episode.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from mujoco import batch as mjbatch

from sim.environment import TestbedEnv
from sim.errors import SimulationError

VEL = mujoco.mjtStage.mjSTAGE_VEL.value
NONE = mujoco.mjtStage.mjSTAGE_NONE.value


class TestbedVectorEnv(gym.vector.VectorEnv):
    """N episodes of a testbed environment, stepped together by mujoco.batch.

    Args:
        num_envs: number of episodes N.
        nthread: threads of the batch (0: all CPUs).
        **kwargs: the single environment's (scenario, action_space, overrides...).
    """

    __test__ = False
    env_class: Any = TestbedEnv  # the single environment's class, set by each kind
    # The stages computed at the new state after each step: what the kind reads of it.
    stage = VEL
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, *, nthread: int = 0, **kwargs: Any):
        if num_envs < 1:
            raise ValueError(f"expected num_envs >= 1, got {num_envs}")
        self.proto = proto = self.env_class(**kwargs)
        self.num_envs = n = int(num_envs)
        self.single_action_space = proto.action_space
        self.single_observation_space = proto.observation_space
        self.action_space = batch_space(proto.action_space, n)
        self.observation_space = batch_space(proto.observation_space, n)
        self.model = m = proto.model
        self.spc = proto.sim.steps_per_control
        self.batch = b = mjbatch.Batch(m, nsim=n, nthread=nthread, persistent=True)
        self.qpos, self.qvel, self.ctrl, self.time = (b.bind("qpos"), b.bind("qvel"),
                                                      b.bind("ctrl"), b.bind("time"))
        self._bind()
        mid = (proto.command_low + proto.command_high) / 2
        self._mid = mid if mid.any() else None
        self._half = (proto.command_high - proto.command_low) / 2
        self._o_lo = np.array(proto._o_lo)
        self._o_hi = np.array(proto._o_hi)
        self._inv = None if proto._inv_unit is None else np.array(proto._inv_unit)
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]
        self._autoreset = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)
        self._all.flags.writeable = False  # the `_time` mask of every info
        self._options: dict[str, Any] = {}
        self._t_end = proto._t_end
        self._u = np.zeros((n, *proto.action_space.shape))  # (N, na) physical commands
        self.state = b.state  # (N, nstate) the integration state of each episode

    # --- what each kind defines ----------------------------------------------------

    def _bind(self) -> None:
        """Bind the batch's derived fields the kind reads."""

    def _observe(self) -> np.ndarray:
        """(N, no) physical observations of the current states."""
        raise NotImplementedError

    def _reward(self, obs: np.ndarray) -> np.ndarray:
        """(N,) rewards of the step just taken."""
        raise NotImplementedError

    def _terminated(self, obs: np.ndarray) -> np.ndarray:
        """(N,) goal reached."""
        return np.zeros(self.num_envs, dtype=bool)

    def _on_reset(self, ids: np.ndarray) -> None:
        """Per-episode state of the kind at the start of episodes ``ids``."""

    def _apply(self, command: np.ndarray) -> None:
        """Write the (N, na) physical commands as controls."""
        self.ctrl[:] = command

    def _advance(self, ids: np.ndarray | None) -> None:
        """One control period of the episodes ``ids`` (None: all)."""
        self.batch.step(ids=ids, nstep=self.spc, stage=self.stage)

    # --- gymnasium API ---------------------------------------------------------------

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Start every episode (seeded seed + i), as the single env's reset."""
        if seed is not None:
            seeds = list(seed) if isinstance(seed, list | tuple) else [seed + i for i in range(self.num_envs)]
            self._rngs = [np.random.default_rng(s) for s in seeds]
        self._options = options or {}
        self._reset_ids(np.arange(self.num_envs))
        self._autoreset[:] = False
        obs = self._observe()
        return self._scaled(obs), {"time": self.time.copy(), "_time": self._all}

    def _reset_ids(self, ids: np.ndarray) -> None:
        proto = self.proto
        b = self.batch
        b.reset(ids=ids, stage=NONE)
        for i in ids.tolist():
            proto.np_random = self._rngs[i]  # the draw of episode i, with its own generator
            q, qdot = proto.initial_state(self._options)
            self.qpos[i] = q
            self.qvel[i] = qdot
        b.forward(ids=ids)  # as Simulation.reset: mj_forward at t = 0
        self._on_reset(ids)

    def _scaled(self, obs: np.ndarray) -> np.ndarray:
        """The observations returned: a new array (a kind may observe into its buffer)."""
        return obs.copy() if self._inv is None else obs * self._inv

    def to_command(self, actions: Any) -> np.ndarray:
        """(N, na) physical commands of the actions (clipped), as the single env's.

        The same operations as TestbedEnv.to_command, in float64: mid + half * clip(a),
        as ufuncs into one buffer (a float32 action is cast exactly by the first).
        """
        a = actions if type(actions) is np.ndarray else np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"expected actions of shape {self.action_space.shape}, got {a.shape}")
        # One reduction; a NaN or an inf makes the sum one (so may a float32 overflow: then
        # look element by element).
        if not math.isfinite(a.sum()) and not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        u = self._u
        if self.proto.action_mode == "normalized":
            np.maximum(a, -1.0, out=u)
            np.minimum(u, 1.0, out=u)
            np.multiply(self._half, u, out=u)
            if self._mid is not None:  # None: symmetric bounds, mid = 0 (as the single env)
                np.add(self._mid, u, out=u)
        else:
            np.maximum(a, self.proto.command_low, out=u)
            np.minimum(u, self.proto.command_high, out=u)
        return u

    def step(self, actions: Any):
        """Step every episode; those that ended in the last step are reset instead."""
        command = self.to_command(actions)
        done = self._autoreset
        stepping = None if not done.any() else np.flatnonzero(~done)
        self._apply(command)
        if stepping is None or len(stepping):
            self._advance(stepping)
        self._check()
        if stepping is not None:
            self._reset_ids(np.flatnonzero(done))
        obs = self._observe()
        reward = self._reward(obs)
        terminated = self._terminated(obs)
        truncated = self.time >= self._t_end
        info: dict[str, Any] = {"time": self.time.copy(), "_time": self._all}
        if not ((obs >= self._o_lo).all() and (obs <= self._o_hi).all()):
            out = ((obs < self._o_lo) | (obs > self._o_hi)).any(axis=1) & ~done
            self._failures(obs, out, info)
            reward[out] = -self.proto.failure_penalty
            terminated |= out
            truncated &= ~out
            obs = np.clip(obs, self._o_lo, self._o_hi)
        if stepping is not None:
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
        self._autoreset = terminated | truncated
        return self._scaled(obs), reward, terminated, truncated, info

    def _failures(self, obs: np.ndarray, out: np.ndarray, info: dict[str, Any]) -> None:
        names = self.proto.obs_names
        failure = np.full(self.num_envs, "", dtype=object)
        for i in np.flatnonzero(out).tolist():
            j = int(np.argmax((obs[i] < self._o_lo) | (obs[i] > self._o_hi)))
            side = f"< {self._o_lo[j]:g}" if obs[i, j] < self._o_lo[j] else f"> {self._o_hi[j]:g}"
            failure[i] = (f"observation {names[j]} = {obs[i, j]:.6g} {side} left its bound at "
                          f"t = {self.time[i]:.6g} s (speed or workspace limit)")
        info["failure"], info["_failure"] = failure, out.copy()
        info["observation"], info["_observation"] = self._scaled(obs.copy()), out.copy()

    def _check(self) -> None:
        b = self.batch
        # MuJoCo's checks in each mj_step (qpos, qvel, qacc finite and within mjMAXVAL)
        # raise a warning counter at any divergence, as the single env's loop reads them.
        if not b.warning.any():
            return  # the common case in one reduction
        # (N, nwarn, 2): mjWarningStat's lastinfo, number; a warning raises the number.
        warned = b.warning[:, :, 1].any(axis=1)
        bad = warned | ~np.isfinite(self.qpos).all(axis=1) | ~np.isfinite(self.qvel).all(axis=1)
        if bad.any():
            e = int(np.argmax(bad))
            names = [mujoco.mjtWarning(i).name.removeprefix("mjWARN_")
                     for i in range(b.warning.shape[1]) if b.warning[e, i, 1]]
            h = self.model.opt.timestep
            step = int(round(float(self.time[e]) / h))
            raise SimulationError(f"episode {e}: {'warning' if names else 'non-finite state'}",
                                  step=step, time=step * h, warning=", ".join(names) or None)

    def close(self, **kwargs: Any) -> None:
        """Release the prototype."""
        self.proto.close()
