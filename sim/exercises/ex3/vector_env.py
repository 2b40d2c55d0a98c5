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


