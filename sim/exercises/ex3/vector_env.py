"""testbed/PRSegment-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import numpy as np

from sim.envs.vector import VEL, TestbedVectorEnv
from sim.exercises.ex3.env import PRSegmentEnv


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
        np.take(self.state, self._columns, axis=1, out=self._qv)
        self._s(self._s_now)
        return self._obs

    def _outcome(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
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
