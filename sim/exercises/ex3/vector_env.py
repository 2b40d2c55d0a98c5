"""testbed/PRSegment-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import numpy as np

from sim.envs.vector import VEL, TestbedVectorEnv
from sim.exercises.ex3.env import PRSegmentEnv
from sim.kernels import jit


class PRSegmentVectorEnv(TestbedVectorEnv):
    """testbed/PRSegment-v0, N at a time (see PRSegmentEnv).

    lambda: efc_force lives in the arena and cannot be bound, so lambda is read from
    qfrc_constraint of the last physics step (sim.exercises.ex3.exercise.lambda_weights): the
    vector env refuses a model where another constraint than the equality can act on
    the sliders q1 and s (a limit on q1, say).

    Compiled (the default): the observation and the reward are one kernel
    (``_observe_rewarded``); the numpy operations stay as its reference
    (``compiled=False``; tests: the two agree to 1e-12).
    """

    env_class = PRSegmentEnv
    proto: PRSegmentEnv
    # P (site_xpos) at the new state: the velocity stage, which the persistent batch's
    # next step continues from (mjSTAGE_POS alone would cost 80 % more: it does not).
    stage = VEL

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
        # The state's columns of q1, q2, q1', q2' (the robot's joints lead qpos and qvel).
        size = self.state.itemsize
        q = (self.qpos.ctypes.data - self.state.ctypes.data) // size
        v = (self.qvel.ctypes.data - self.state.ctypes.data) // size
        self._columns = np.array([q, q + 1, v, v + 1])
        # (N, 8): the observation (q (2), qdot (2), s, lambda), then s before the step
        # and |lambda|, so that the reward is one product with its weights below.
        self._buf = buf = np.zeros((n, 8))
        self._obs = buf[:, 0:6]
        self._qv = buf[:, 0:4]
        self._v = buf[:, 2:4]  # (N, 2) qdot
        self._s_now, self._lam = buf[:, 4], buf[:, 5]  # (N,) s [m], lambda [N]
        self._s_prev, self._lam_abs = buf[:, 6], buf[:, 7]
        # reward = (s - s_prev) - force_penalty |lambda| dt, over columns 4..7.
        self._reward_w = np.array([1.0, 0.0, -1.0, -p.force_penalty * p.dt])
        self._d = np.zeros(n)  # (N,) |s - |AB|| [m]
        self._reward = np.zeros(n)  # the kernel's reward and goal (new arrays each step)
        self._goal = np.zeros(n, dtype=bool)
        self._any_at_b = False
        # The arguments of _observe_rewarded but its outputs: live views and constants.
        self._observe_args = (self.state, self._columns, self._p, self._u3, float(self._au),
                              float(self._reward_w[3]), float(p.length), float(p.goal_tol),
                              buf)

    def _s(self, out: np.ndarray) -> np.ndarray:
        """(N,) s = (P - A) . u, into ``out``."""
        np.matmul(self._p, self._u3, out=out)
        out -= self._au
        return out

    def _on_reset(self, ids: np.ndarray) -> None:
        # lambda of no step yet: 0 as in the single env (qfrc_constraint holds reset's).
        self._lam[ids] = 0.0

    def _advance(self, ids: np.ndarray | None) -> None:
        np.copyto(self._s_prev, self._s_now)  # s before the step
        self.batch.step(ids=ids, nstep=self.spc, stage=self.stage)
        if ids is None:
            np.matmul(self.qfrc_constraint, self._w, out=self._lam)
        else:
            self._lam[ids] = (self.qfrc_constraint @ self._w)[ids]

    def _observe(self) -> np.ndarray:
        if self.compiled:
            n = self.num_envs
            self._reward, self._goal = reward, goal = np.empty(n), np.empty(n, dtype=bool)
            self._any_at_b = _observe_rewarded(*self._observe_args, reward, goal)
            return self._obs
        np.take(self.state, self._columns, axis=1, out=self._qv)
        self._s(self._s_now)
        return self._obs

    def _outcome(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        if self.compiled:  # computed with the observation
            return self._reward, self._goal, bool(self._any_at_b)
        p = self.proto
        np.abs(self._lam, out=self._lam_abs)
        reward = np.matmul(self._buf[:, 4:8], self._reward_w)
        d = np.subtract(self._s_now, p.length, out=self._d)
        np.abs(d, out=d)
        at_b = d < p.goal_tol
        if at_b.tobytes() == self._no_episode:
            return reward, at_b, False  # the common case: no episode at B
        goal = at_b & (np.abs(self._v).max(axis=1) < p.goal_tol)
        return reward, goal, True


@jit
def _observe_rewarded(state: np.ndarray, columns: np.ndarray, p: np.ndarray, u3: np.ndarray,
                      au: float, w_force: float, length: float, goal_tol: float,
                      buf: np.ndarray, reward: np.ndarray, goal: np.ndarray) -> bool:
    """The observation into buf (N, 8), the reward and the goal; whether any P is at B.

    buf: q (2), qdot (2), s, lambda, s before the step, |lambda|, as
    PRSegmentVectorEnv's numpy path lays it out (lambda and s before the step already
    there). s = P . u - A . u; reward = (s - s_prev) + w_force |lambda| (w_force =
    -force_penalty dt); the goal: |s - |AB|| < goal_tol with |qdot| < goal_tol.
    """
    any_at_b = False
    for e in range(buf.shape[0]):
        for j in range(4):
            buf[e, j] = state[e, columns[j]]
        s = p[e, 0] * u3[0] + p[e, 1] * u3[1] + p[e, 2] * u3[2] - au
        buf[e, 4] = s
        lam_abs = abs(buf[e, 5])
        buf[e, 7] = lam_abs
        reward[e] = (s - buf[e, 6]) + w_force * lam_abs
        at_b = abs(s - length) < goal_tol
        any_at_b |= at_b
        goal[e] = at_b and max(abs(buf[e, 2]), abs(buf[e, 3])) < goal_tol
    return any_at_b
