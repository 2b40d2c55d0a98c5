"""Native vector environments: N episodes of one testbed environment on mujoco.batch.

``gymnasium.make_vec("testbed/StopToRest-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` (and the other two) builds one of these. A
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

from sim.actuation import _dense_addresses
from sim.environment import TestbedEnv
from sim.errors import SimulationError
from sim.exercises.ex1.env import RPRVelocityEnv
from sim.exercises.ex2.env import StopToRestEnv
from sim.exercises.ex3.env import PRSegmentEnv

_VEL = mujoco.mjtStage.mjSTAGE_VEL.value
_NONE = mujoco.mjtStage.mjSTAGE_NONE.value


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
    stage = _VEL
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
        b.reset(ids=ids, stage=_NONE)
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


class StopToRestVectorEnv(TestbedVectorEnv):
    """testbed/StopToRest-v0, N at a time (see StopToRestEnv)."""

    env_class = StopToRestEnv
    stage = _NONE  # q, qdot and t are state: nothing derived is read

    def _observe(self) -> np.ndarray:
        return np.concatenate([self.qpos, self.qvel, self.time[:, None]], axis=1)

    def _reward(self, obs: np.ndarray) -> np.ndarray:
        v = self.qvel
        r = np.einsum("ij,ij->i", v, v)
        return np.multiply(r, -self.proto.dt, out=r)


class PRSegmentVectorEnv(TestbedVectorEnv):
    """testbed/PRSegment-v0, N at a time (see PRSegmentEnv).

    lambda: efc_force lives in the arena and cannot be bound, so lambda is read from
    qfrc_constraint of the last physics step (sim.exercises.ex3.exercise.lambda_weights): the
    vector env refuses a model where another constraint than the equality can act on
    the sliders q1 and s (a limit on q1, say).
    """

    env_class = PRSegmentEnv
    proto: PRSegmentEnv
    # P (site_xpos) at the new state: the velocity stage, which the persistent batch's
    # next step continues from (mjSTAGE_POS alone would cost 80 % more: it does not).
    stage = _VEL

    def _bind(self) -> None:
        b, p, n = self.batch, self.proto, self.num_envs
        w = p.lambda_weights
        if w is None:
            raise ValueError("the PRSegment vector env reads lambda from qfrc_constraint: "
                             f"{p.lambda_weights_refused}")
        self._w = np.zeros(self.model.nv)  # lambda = w . qfrc_constraint
        self._w[w.q1], self._w[w.s] = w.w_q1, w.w_s
        self._u3 = np.array([p._u[0], 0.0, p._u[1]])  # AB's direction u in the world (x, y, z)
        self._au = p._a[0] * p._u[0] + p._a[1] * p._u[1]  # A . u [m]
        self.qfrc_constraint = b.bind("qfrc_constraint")
        self.site_xpos = b.bind("site_xpos")
        self._p = self.site_xpos[:, p._site]  # (N, 3) P, live
        self._q2, self._v2 = self.qpos[:, 0:2], self.qvel[:, 0:2]  # (N, 2) q, qdot, live
        self._lam = np.zeros(n)
        self._s_now = np.zeros(n)  # s at the current state [m]
        self._s_prev = np.zeros(n)  # s before the last step [m]

    def _s(self, out: np.ndarray) -> np.ndarray:
        """(N,) s = (P - A) . u, into ``out``."""
        np.matmul(self._p, self._u3, out=out)
        out -= self._au
        return out

    def _on_reset(self, ids: np.ndarray) -> None:
        self._lam[ids] = 0.0
        self._s_now[ids] = self._s(np.empty(self.num_envs))[ids]

    def _advance(self, ids: np.ndarray | None) -> None:
        # s before the step; _observe refills the other buffer with s after it.
        self._s_prev, self._s_now = self._s_now, self._s_prev
        self.batch.step(ids=ids, nstep=self.spc, stage=self.stage)
        if ids is None:
            np.matmul(self.qfrc_constraint, self._w, out=self._lam)
        else:
            self._lam[ids] = (self.qfrc_constraint @ self._w)[ids]

    def _observe(self) -> np.ndarray:
        s = self._s(self._s_now)
        return np.concatenate((self._q2, self._v2, s[:, None], self._lam[:, None]), axis=1)

    def _reward(self, obs: np.ndarray) -> np.ndarray:
        p = self.proto
        penalty = np.abs(self._lam)
        penalty *= p.force_penalty
        penalty *= p.dt
        r = np.subtract(self._s_now, self._s_prev)
        r -= penalty
        return r

    def _terminated(self, obs: np.ndarray) -> np.ndarray:
        p = self.proto
        at_b = np.abs(self._s_now - p.length) < p.goal_tol
        if not at_b.any():
            return at_b  # the common case: no episode at B
        return at_b & (np.abs(self._v2).max(axis=1) < p.goal_tol)


class RPRVelocityVectorEnv(TestbedVectorEnv):
    """testbed/RPRVelocity-v0, N at a time (see RPRVelocityEnv).

    The velocity loop tau = M kv (q'_r - q') + c + g runs on the batch's M (the six
    entries of the serial chain's lower triangle, gathered into the full 3 x 3) and
    qfrc_bias, as VelocityLoop does; the clearance H_obs of the rods is eq. (7) on the
    batch's geom frames, in the operations of ObstacleAvoidance.clearance.
    """

    env_class = RPRVelocityEnv
    proto: RPRVelocityEnv

    def _bind(self) -> None:
        b, m, n = self.batch, self.model, self.num_envs
        adr = _dense_addresses(m) if m.nv == 3 else None
        if adr is None:
            raise ValueError("the RPRVelocity vector env expects 3 dofs of a serial chain")
        # data.M indices of M[i, j], row by row, from the lower triangle's (M00, M10, M11,
        # M20, M21, M22).
        self._m9 = np.array([adr[k] for k in (0, 1, 3, 1, 2, 4, 3, 4, 5)])
        self.M, self.bias = b.bind("M"), b.bind("qfrc_bias")
        self._M9 = np.zeros((n, 9))  # (N, 9) M row by row
        self._e = np.zeros((n, 3))  # (N, 3) kv (q'_r - q')
        self._tau = np.zeros((n, 3))  # (N, 3) M kv (q'_r - q')
        self.site_xpos = b.bind("site_xpos")
        self._pxy = self.site_xpos[:, self.proto._site, 0:2]  # (N, 2) p, live
        self.geom_xpos, self.geom_xmat = b.bind("geom_xpos"), b.bind("geom_xmat")
        self._pdot = np.array(self.proto._pdot)  # (2,) p'_d [m/s]
        self._p0 = np.zeros((n, 2))
        # (N, no) the observation, filled in place by _observe; its columns as live views.
        self._obs = obs = np.zeros((n, 11))
        self._err = obs[:, 8:10]  # (N, 2) p_d - p [m]
        self._h = obs[:, 10]  # (N,) H_obs [m]
        rods = self.proto._rods
        if rods is None:
            self._h[:] = self.proto._h_far
        else:
            rows = [k for k, h in enumerate(rods._half_rows) if h > 0.0]
            geoms = rods._lo + np.array(rows)  # the link geoms
            k = len(rows)
            self._rod_half = np.array([rods._half_rows[r] for r in rows])[:, None]  # (k, 1) [m]
            self._rod_c = (float(rods.center[0]), float(rods.center[1]))  # P_obs [m]
            # Component-major (k, N) rows, gathered by two takes each step: ufuncs on
            # contiguous rows of N run several times faster than on (N, k) strided views.
            # Rows of each episode's flat geom_xpos (ngeom x 3) and geom_xmat (ngeom x 9),
            # as live (3 ngeom, N) and (9 ngeom, N) views: x, y of each rod's centre, and
            # z_x, z_y of its z axis (the matrix's column 2).
            self._xpos_t = self.geom_xpos.reshape(n, -1).T
            self._xmat_t = self.geom_xmat.reshape(n, -1).T
            self._pos_rows = np.concatenate([3 * geoms, 3 * geoms + 1])
            self._axis_rows = np.concatenate([9 * geoms + 2, 9 * geoms + 5])
            self._rod_g = np.zeros((4, k, n))  # (4, k, N) x, y, z_x, z_y [m, m, -, -]
            self._rod_pos = self._rod_g[0:2].reshape(2 * k, n)  # views of its rows
            self._rod_axis = self._rod_g[2:4].reshape(2 * k, n)
            self._rod_dx = np.zeros((k, n))  # (k, N) scratch [m]: P_obs - x
            self._rod_dy = np.zeros((k, n))  # the y component of the same
            self._rod_s = np.zeros((k, n))  # (k, N) s [m], then the y part of a - P_obs
            self._rod_t = np.zeros((k, n))  # (k, N) scratch, then |a - P_obs|^2 [m^2]

    def _on_reset(self, ids: np.ndarray) -> None:
        self._p0[ids] = self._pxy[ids]

    def _apply(self, command: np.ndarray) -> None:
        e = self._e
        np.subtract(command, self.qvel, out=e)
        np.multiply(e, self.proto.command.kv, out=e)
        np.take(self.M, self._m9, axis=1, out=self._M9)
        np.einsum("nij,nj->ni", self._M9.reshape(-1, 3, 3), e, out=self._tau)
        np.add(self._tau, self.bias, out=self.ctrl)

    def _clearance(self, out: np.ndarray) -> np.ndarray:
        """(N,) H_obs into ``out``: ObstacleAvoidance.clearance's operations over (k, N).

        For each rod (centre x, unit axis z in the plane, half-length h):
        s = clip((P_obs - x) . z, -h, h), a = x + s z, and H_obs = min |a - P_obs| - r;
        one ufunc per operation on each component's (k, N) rows, the min pairwise over
        the k rods.
        """
        rods = self.proto._rods
        if rods is None:
            return out  # filled with the single env's far value at construction
        np.take(self._xpos_t, self._pos_rows, axis=0, out=self._rod_pos)
        np.take(self._xmat_t, self._axis_rows, axis=0, out=self._rod_axis)
        x, y, zx, zy = self._rod_g
        cx, cy = self._rod_c
        dx, dy, s, t = self._rod_dx, self._rod_dy, self._rod_s, self._rod_t
        np.subtract(cx, x, out=dx)  # P_obs - x
        np.subtract(cy, y, out=dy)
        np.multiply(dx, zx, out=s)  # (P_obs - x) . z
        np.multiply(dy, zy, out=t)
        s += t
        h = self._rod_half
        np.minimum(s, h, out=s)  # clip to [-h, h]
        np.maximum(s, -h, out=s)
        np.multiply(s, zx, out=t)  # a - P_obs = x + s z - P_obs = s z - (P_obs - x)
        t -= dx
        np.multiply(s, zy, out=s)
        s -= dy
        t *= t  # |a - P_obs|^2
        s *= s
        t += s
        np.copyto(out, t[0])
        for j in range(1, len(t)):  # over the rods (k = 3), not the episodes
            np.minimum(out, t[j], out=out)
        np.sqrt(out, out=out)
        out -= rods.radius
        return out

    def _observe(self) -> np.ndarray:
        obs, e = self._obs, self._err
        np.copyto(obs[:, 0:3], self.qpos)
        np.copyto(obs[:, 3:6], self.qvel)
        p = obs[:, 6:8]
        np.copyto(p, self._pxy)
        np.multiply(self.time[:, None], self._pdot, out=e)  # p_d - p = p(0) + p'_d t - p
        e += self._p0
        e -= p
        self._clearance(self._h)
        return obs

    def _reward(self, obs: np.ndarray) -> np.ndarray:
        r = np.hypot(self._err[:, 0], self._err[:, 1])
        hit = self._h <= 0.0
        if hit.any():
            r[hit] += self.proto.collision_penalty
        np.negative(r, out=r)
        return r

    def _terminated(self, obs: np.ndarray) -> np.ndarray:
        return self._h <= 0.0
