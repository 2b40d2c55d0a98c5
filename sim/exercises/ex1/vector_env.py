"""testbed/RPRVelocity-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import numpy as np

from sim.actuation import _dense_addresses
from sim.envs.vector import TestbedVectorEnv
from sim.exercises.ex1.env import RPRVelocityEnv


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
