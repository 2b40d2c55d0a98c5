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
from sim.kernels import jit

VEL = mujoco.mjtStage.mjSTAGE_VEL.value
NONE = mujoco.mjtStage.mjSTAGE_NONE.value


class TestbedVectorEnv(gym.vector.VectorEnv):
    """N episodes of a testbed environment, stepped together by mujoco.batch.

    The step is a fixed sequence of array operations over the N episodes, each into a
    buffer allocated here or into the one fresh array it returns; no Python loop runs
    over the episodes, and an autoreset to the scenario's state (no random start) is one
    assignment for all the episodes that ended. A numpy call on these small arrays costs
    about as much as the arithmetic of all N episodes, so the step is written to make
    few of them: the bounds are one clip into the returned observation, compared with
    the observation byte for byte; "any" of a mask or of the warning counters is a byte
    comparison with zeros (a third of ndarray.any's cost).

    Fast path: with ``compiled`` (the default), the action map and the bounds are one
    call each of a numba kernel (``_action_map``, ``_clip``), and a kind may do the same
    for its observation and reward; ``compiled=False`` runs the numpy operations they
    replace, kept as their reference (tests: the two agree to 1e-12, the action map bit
    for bit).

    Args:
        num_envs: number of episodes N.
        nthread: threads of the batch (0: all CPUs).
        compiled: run the numba kernels (False: their numpy reference).
        **kwargs: the single environment's (scenario, action_space, overrides...).
    """

    __test__ = False
    env_class: Any = TestbedEnv  # the single environment's class, set by each kind
    # The stages computed at the new state after each step: what the kind reads of it.
    stage = VEL
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, *, nthread: int = 0, compiled: bool = True, **kwargs: Any):
        if num_envs < 1:
            raise ValueError(f"expected num_envs >= 1, got {num_envs}")
        self.compiled = bool(compiled)
        self.proto = proto = self.env_class(**kwargs)
        self.num_envs = n = int(num_envs)
        self.single_action_space = proto.action_space
        self.single_observation_space = proto.observation_space
        self.action_space = batch_space(proto.action_space, n)
        self.observation_space = batch_space(proto.observation_space, n)
        self._a_shape = self.action_space.shape
        self.model = m = proto.model
        self.spc = proto.sim.steps_per_control
        self.batch = b = mjbatch.Batch(m, nsim=n, nthread=nthread, persistent=True)
        self.qpos, self.qvel, self.ctrl, self.time = (b.bind("qpos"), b.bind("qvel"),
                                                      b.bind("ctrl"), b.bind("time"))
        self.state = b.state  # (N, nstate) the integration state of each episode
        self._u = np.zeros((n, *proto.action_space.shape))  # (N, na) physical commands
        # Where step writes the physical command: the controls (a kind may take it first).
        self._command_out = self.ctrl

        def rows(v: Any) -> np.ndarray:  # (N, k) copies of a (k,) constant: no broadcasting
            return np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), (n, len(v))))

        na = len(proto.command_low)
        self._normalized = proto.action_mode == "normalized"
        mid = (proto.command_low + proto.command_high) / 2
        self._mid = rows(mid) if mid.any() else None  # None: symmetric bounds, mid = 0
        self._mid_or_zero = rows(mid)  # the kernel's: adding a zero mid changes no bit
        self._half = rows((proto.command_high - proto.command_low) / 2)
        self._a_lo = rows(-np.ones(na)) if self._normalized else rows(proto.command_low)
        self._a_hi = rows(np.ones(na)) if self._normalized else rows(proto.command_high)
        self._a64 = np.zeros((n, na))  # (N, na) the actions as float64, clipped
        self._o_lo = rows(proto._o_lo)  # (N, no) the observation's bounds
        self._o_hi = rows(proto._o_hi)
        self._inv = None if proto._inv_unit is None else rows(proto._inv_unit)
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]
        # (N,) the episodes that ended in the last step (read only: a new mask each time).
        self._none_ended = np.zeros(n, dtype=bool)
        self._none_ended.flags.writeable = False
        self._autoreset = self._none_ended
        self._any_done = False  # whether _autoreset has an episode
        self._no_episode = bytes(n)  # an (N,) bool mask of no episode, as bytes
        self._no_warning = bytes(b.warning.nbytes)
        self._all = np.ones(n, dtype=bool)
        self._all.flags.writeable = False  # the `_time` mask of every info
        self._options: dict[str, Any] = {}
        self._t_end = proto._t_end
        self._bind()

    # --- what each kind defines ----------------------------------------------------

    def _bind(self) -> None:
        """Bind the batch's derived fields the kind reads, and allocate its buffers."""

    def _observe(self) -> np.ndarray:
        """(N, no) physical observations of the current states (may be a buffer of the kind)."""
        raise NotImplementedError

    def _outcome(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Rewards (N,) and goals reached (N,) of the step just taken, and whether any was.

        The two arrays are new ones at each step (the caller returns them).
        """
        raise NotImplementedError

    def _on_reset(self, ids: np.ndarray) -> None:
        """Per-episode state of the kind at the start of episodes ``ids``."""

    def _apply(self) -> None:
        """Turn the physical commands (written into ``_command_out``) into controls."""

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
        self._autoreset = self._none_ended
        self._any_done = False
        obs = self._observe()
        return self._scaled(obs), {"time": self.time.copy(), "_time": self._all}

    def _reset_ids(self, ids: np.ndarray) -> None:
        proto = self.proto
        b = self.batch
        b.reset(ids=ids, stage=NONE)
        if self._options.get("randomize"):
            for i in ids.tolist():
                proto.np_random = self._rngs[i]  # the draw of episode i, with its own generator
                q, qdot = proto.initial_state(self._options)
                self.qpos[i] = q
                self.qvel[i] = qdot
        else:  # the same state for every episode: no draw, one assignment
            q, qdot = proto.initial_state(self._options)
            self.qpos[ids] = q
            self.qvel[ids] = qdot
        b.forward(ids=ids)  # as Simulation.reset: mj_forward at t = 0
        self._on_reset(ids)

    def _scaled(self, obs: np.ndarray) -> np.ndarray:
        """The observations returned: a new array (a kind may observe into its buffer)."""
        return obs.copy() if self._inv is None else obs * self._inv

    def to_command(self, actions: Any) -> np.ndarray:
        """(N, na) physical commands of the actions (clipped), as the single env's.

        The same operations as TestbedEnv.to_command, in float64: mid + half * clip(a).
        """
        return self._command(actions, self._u)

    def _command(self, actions: Any, out: np.ndarray) -> np.ndarray:
        """The physical commands of ``actions`` into ``out``: ufuncs on (N, na) rows.

        A float32 action is cast exactly by the copy.
        """
        a = actions if type(actions) is np.ndarray else np.asarray(actions, dtype=np.float64)
        if a.shape != self._a_shape:
            raise ValueError(f"expected actions of shape {self._a_shape}, got {a.shape}")
        # One reduction; a NaN or an inf makes the sum of squares one (so may a finite
        # float32 beyond 1.8e19: then look element by element).
        if self.compiled:
            if not _action_map(a, self._a_lo, self._a_hi, self._half, self._mid_or_zero,
                               self._normalized, out):
                raise ValueError("actions must be finite")
            return out
        if not math.isfinite(np.vdot(a, a)) and not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        x = self._a64
        np.copyto(x, a)
        np.maximum(x, self._a_lo, out=x)
        if not self._normalized:
            return np.minimum(x, self._a_hi, out=out)
        np.minimum(x, self._a_hi, out=x)
        np.multiply(self._half, x, out=out)
        if self._mid is not None:
            np.add(self._mid, out, out=out)
        return out

    def step(self, actions: Any):
        """Step every episode; those that ended in the last step are reset instead."""
        self._command(actions, self._command_out)
        self._apply()
        any_done = self._any_done
        if any_done:  # NEXT_STEP: the episodes that ended are reset, not stepped
            done = self._autoreset
            stepping = np.flatnonzero(~done)
            if len(stepping):
                self._advance(stepping)
            self._check()
            self._reset_ids(np.flatnonzero(done))
        else:
            self._advance(None)
            if self.batch.warning.tobytes() != self._no_warning:  # else no counter raised
                self._check()
        obs = self._observe()
        reward, terminated, any_terminated = self._outcome(obs)
        truncated = self.time >= self._t_end
        info: dict[str, Any] = {"time": self.time.copy(), "_time": self._all}
        # The bounds: the returned observation is the clipped one (fmax and fmin: a NaN
        # would come out as the bound, and so differ); equal bytes, none left its bounds.
        ret = np.empty(obs.shape)  # the returned observation (np.empty_like: 3 x the cost)
        if self._clipped(obs, ret):
            out = ~np.all((obs >= self._o_lo) & (obs <= self._o_hi), axis=1)
            if any_done:
                out &= ~self._autoreset
            self._failures(obs, out, info)
            reward[out] = -self.proto.failure_penalty
            terminated |= out
            truncated &= ~out
            any_terminated = True
        if any_done:
            done = self._autoreset
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
        if any_terminated or truncated.tobytes() != self._no_episode:
            self._autoreset = ended = terminated | truncated
            self._any_done = ended.tobytes() != self._no_episode
        else:  # the common case: no episode ended
            self._autoreset = self._none_ended
            self._any_done = False
        if self._inv is not None:
            np.multiply(ret, self._inv, out=ret)
        return ret, reward, terminated, truncated, info

    def _clipped(self, obs: np.ndarray, ret: np.ndarray) -> bool:
        """Write obs clipped to its bounds into ``ret``; whether any value differs.

        fmax and fmin: a NaN comes out as the bound, and so differs.
        """
        if self.compiled:
            return bool(_clip(obs, self._o_lo, self._o_hi, ret))
        np.fmax(obs, self._o_lo, out=ret)
        np.fmin(ret, self._o_hi, out=ret)
        return ret.tobytes() != obs.tobytes()

    def _failures(self, obs: np.ndarray, out: np.ndarray, info: dict[str, Any]) -> None:
        names = self.proto.obs_names
        failure = np.full(self.num_envs, "", dtype=object)
        for i in np.flatnonzero(out).tolist():
            lo, hi = self._o_lo[i], self._o_hi[i]
            j = int(np.argmax(~((obs[i] >= lo) & (obs[i] <= hi))))
            side = f"< {lo[j]:g}" if obs[i, j] < lo[j] else f"> {hi[j]:g}"
            failure[i] = (f"observation {names[j]} = {obs[i, j]:.6g} {side} left its bound at "
                          f"t = {self.time[i]:.6g} s (speed or workspace limit)")
        info["failure"], info["_failure"] = failure, out.copy()
        info["observation"], info["_observation"] = self._scaled(obs), out.copy()

    def _check(self) -> None:
        b = self.batch
        # MuJoCo's checks in each mj_step (qpos, qvel, qacc finite and within mjMAXVAL)
        # raise a warning counter at any divergence, as the single env's loop reads them.
        if b.warning.tobytes() == self._no_warning:
            return  # the common case: no counter raised (step tests it before calling)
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


@jit
def _action_map(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, half: np.ndarray,
                mid: np.ndarray, normalized: bool, out: np.ndarray) -> bool:
    """The physical commands of actions ``a`` (N, na) into ``out``; False if one is not finite.

    TestbedVectorEnv._command's numpy operations element by element, in their order
    (a float32 action cast exactly): clip(a, lo, hi), then mid + half * that where the
    actions are normalized. Nothing is written when an action is not finite.
    """
    n, na = a.shape
    for i in range(n):
        for j in range(na):
            if not math.isfinite(a[i, j]):
                return False
    for i in range(n):
        for j in range(na):
            x = max(np.float64(a[i, j]), lo[i, j])
            x = min(x, hi[i, j])
            out[i, j] = mid[i, j] + half[i, j] * x if normalized else x
    return True


@jit
def _clip(obs: np.ndarray, lo: np.ndarray, hi: np.ndarray, out: np.ndarray) -> bool:
    """fmin(fmax(obs, lo), hi) into ``out`` (N, no); whether a value changed (a NaN does)."""
    changed = False
    n, no = obs.shape
    for i in range(n):
        for j in range(no):
            v = obs[i, j]
            x = v if v >= lo[i, j] else lo[i, j]  # a NaN: the bound, as fmax
            x = x if x <= hi[i, j] else hi[i, j]
            out[i, j] = x
            changed |= not (x == v)
    return changed
