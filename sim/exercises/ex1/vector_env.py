"""testbed/RPRVelocity-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import math

import numpy as np

from sim.actuation import _dense_addresses
from sim.envs.vector import TestbedVectorEnv
from sim.exercises.ex1.env import RPRVelocityEnv
from sim.kernels import jit


class RPRVelocityVectorEnv(TestbedVectorEnv):
    """testbed/RPRVelocity-v0, N at a time (see RPRVelocityEnv).

    The velocity loop tau = M kv (q'_r - q') + c + g runs on the batch's M (the serial
    chain's lower triangle) and qfrc_bias, as VelocityLoop does: the products of every
    stored entry of M with every e_j in one (nM, 3, N) array, of which one matrix
    product sums those of M[i, j] e_j into tau_i. Component-major (..., N) arrays:
    a ufunc runs its inner loop over the N episodes, not over 2 or 3 components. The
    clearance H_obs of the rods is eq. (7) on the batch's geom frames, as
    ObstacleAvoidance.clearance, in complex numbers of the plane (see _clearance).

    Compiled (the default): the velocity loop is one kernel (``_velocity_loop``) and the
    observation with the reward another (``_observe_rewarded``); the numpy operations
    above stay as their reference (``compiled=False``; tests: the two agree to 1e-12).
    """

    env_class = RPRVelocityEnv
    proto: RPRVelocityEnv

    def _bind(self) -> None:
        b, m, n, p = self.batch, self.model, self.num_envs, self.proto
        adr = _dense_addresses(m) if m.nv == 3 else None
        if adr is None:
            raise ValueError("the RPRVelocity vector env expects 3 dofs of a serial chain")
        self._command_out = self._u  # q'_r, which _apply turns into torques
        # (3, nM x 3): kv where the product of data.M's entry k and e_j (row 3 k + j)
        # is a term M[i, j] e_j of tau_i (adr: the lower triangle's (M00, M10, M11, M20,
        # M21, M22); M is symmetric).
        self.M, self.bias = b.bind("M"), b.bind("qfrc_bias")
        n_m = self.M.shape[1]
        lower = [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2)]
        self._sum = np.zeros((3, 3 * n_m))
        for k, (i, j) in zip(adr, lower, strict=True):
            self._sum[i, 3 * k + j] = self._sum[j, 3 * k + i] = p.command.kv
        self._m_t = self.M.T[:, None, :]  # (nM, 1, N) live
        self._dv = np.zeros((1, 3, n))  # (1, 3, N) q'_r - q'
        self._prod = np.zeros((n_m, 3, n))  # (nM, 3, N) M_k e_j
        self._prod_rows = self._prod.reshape(3 * n_m, n)
        self._tau = np.zeros((3, n))  # (3, N) M kv (q'_r - q')
        self.site_xpos = b.bind("site_xpos")
        self._pxy = self.site_xpos[:, p._site, 0:2]  # (N, 2) p, live
        # (N, 14): the observation (q, qdot, p, p_d - p, H_obs), then t and p(0).
        self._buf = buf = np.zeros((n, 14))
        self._obs = buf[:, 0:11]
        self._p, self._err, self._h = buf[:, 6:8], buf[:, 8:10], buf[:, 10]
        self._p0 = buf[:, 12:14]
        self._qv = buf[:, 0:6]
        self._t = buf[:, 11]
        # q and qdot: adjacent in the state rows (mjSTATE_QPOS, then mjSTATE_QVEL).
        size = self.state.itemsize
        q = (self.qpos.ctypes.data - self.state.ctypes.data) // size
        if (self.qvel.ctypes.data - self.qpos.ctypes.data) // size != 3:
            raise ValueError("the RPRVelocity vector env expects nq = 3")
        self._state_qv = self.state[:, q:q + 6]
        self._adr = np.array(adr, dtype=np.int64)  # data.M's (M00, M10, M11, M20, M21, M22)
        self._kv = float(p.command.kv)
        self._pdot_xy = np.array(p._pdot, dtype=np.float64)  # (2,) p'_d [m/s]
        self._lo, self._k = 0, 0  # the rods' geoms (none: H_obs is the env's far value)
        # The kernel's reward and goal of the step (new arrays each step: returned).
        self._reward = np.zeros(n)
        self._hit = np.zeros(n, dtype=bool)
        # p_d - p = p(0) + p'_d t - p: one product over columns 6-13 (p, the error and
        # H_obs, finite, weighted 0; t; p(0)).
        vx, vy = p._pdot
        self._err_w = np.zeros((8, 2))
        self._err_w[0, 0] = self._err_w[1, 1] = -1.0  # - p
        self._err_w[5] = (vx, vy)  # p'_d t
        self._err_w[6, 0] = self._err_w[7, 1] = 1.0  # p(0)
        rods = p._rods
        self.geom_xpos, self.geom_xmat = b.bind("geom_xpos"), b.bind("geom_xmat")
        if rods is None:
            self._rods = False
            self._rod_half = np.zeros((n, 0))
            self._center, self._radius = 0j, 0.0
            self._kernel_args()
            return
        self._rods = True
        rows = [k for k, h in enumerate(rods._half_rows) if h > 0.0]
        lo, k = rods._lo + rows[0], len(rows)  # the link geoms: lo, ..., lo + k - 1
        if rows != list(range(rows[0], rows[0] + k)):
            raise ValueError("the RPRVelocity vector env expects the links' geoms in a row")
        half = np.array([rods._half_rows[r] for r in rows])  # (k,) half-lengths [m]
        self._rod_half = np.ascontiguousarray(np.broadcast_to(half, (n, k)))
        self._lo, self._k = lo, k
        self._radius = float(rods.radius)
        self._center = complex(float(rods.center[0]), float(rods.center[1]))  # P_obs [m]
        # Each rod's centre x + i y, copied from the batch's geom_xpos, and its z axis
        # (the frame's column 2) as z_y + i z_x = i conj(z), from geom_xmat: into
        # buffers of their own (a complex view of geom_xpos would be misaligned).
        self._pos_src = self.geom_xpos[:, lo:lo + k, 0:2]  # (N, k, 2) x, y
        self._axis_src = self.geom_xmat[:, lo:lo + k, 5:1:-3]  # (N, k, 2) z_y, z_x
        self._pos = np.zeros((n, k, 2))
        self._axis = np.zeros((n, k, 2))
        self._rod_x = self._pos.view(complex)[..., 0]  # (N, k) x + i y [m]
        self._rod_iz = self._axis.view(complex)[..., 0]  # (N, k) i conj(z)
        self._w = np.zeros((n, k), complex)  # (N, k) scratch
        self._dist = np.zeros((n, k))  # (N, k) scratch [m]
        self._kernel_args()

    def _kernel_args(self) -> None:
        """The arguments of _observe_rewarded but its outputs: live views and constants."""
        p = self.proto
        self._observe_args = (self._state_qv, self.time, self._pxy, self._pdot_xy,
                              self.geom_xpos, self.geom_xmat, self._lo, self._k,
                              self._rod_half, self._center.real, self._center.imag,
                              self._radius, float(p._h_far), float(p.collision_penalty),
                              self._buf)

    def _on_reset(self, ids: np.ndarray) -> None:
        self._p0[ids] = self._pxy[ids]

    def _apply(self) -> None:
        if self.compiled:
            _velocity_loop(self._u, self.qvel, self.M, self.bias, self._adr, self._kv, self.ctrl)
            return
        np.subtract(self._u.T, self.qvel.T, out=self._dv[0])
        np.multiply(self._m_t, self._dv, out=self._prod)
        np.matmul(self._sum, self._prod_rows, out=self._tau)
        np.add(self._tau.T, self.bias, out=self.ctrl)

    def _clearance(self, out: np.ndarray) -> None:
        """(N,) H_obs into ``out``: ObstacleAvoidance.clearance over (N, k) arrays.

        For each rod (centre x, unit axis z in the plane, half-length h), in complex
        numbers: w = (P_obs - x) i conj(z) = -e + i t, with t the projection of P_obs - x
        on z and e the distance off the axis. The rod's point nearest P_obs is at
        s = clip(t, -h, h) along z, so |a - P_obs| = hypot(|t| - h if |t| > h else 0,
        e), and H_obs = min over the rods - r.
        """
        if not self._rods:
            out[:] = self.proto._h_far  # the single env's value without an obstacle
            return
        w, dist = self._w, self._dist
        np.copyto(self._pos, self._pos_src)
        np.copyto(self._axis, self._axis_src)
        np.subtract(self._center, self._rod_x, out=w)
        np.multiply(w, self._rod_iz, out=w)
        np.abs(w.imag, out=dist)  # |t|
        dist -= self._rod_half
        np.maximum(dist, 0.0, out=dist)  # |t| - h beyond the rod's end, else 0
        np.hypot(dist, w.real, out=dist)
        np.copyto(out, dist[:, 0])  # the min over the rods: pairwise (a reduce costs more)
        for j in range(1, dist.shape[1]):  # over the rods (k = 3), not the episodes
            np.minimum(out, dist[:, j], out=out)
        out -= self._radius

    def _observe(self) -> np.ndarray:
        if self.compiled:
            n = self.num_envs
            self._reward, self._hit = reward, hit = np.empty(n), np.empty(n, dtype=bool)
            self._any_hit = _observe_rewarded(*self._observe_args, reward, hit)
            return self._obs
        buf = self._buf
        np.copyto(self._qv, self._state_qv)
        np.copyto(self._t, self.time)
        np.copyto(self._p, self._pxy)
        np.matmul(buf[:, 6:14], self._err_w, out=self._err)
        self._clearance(self._h)
        return self._obs

    def _outcome(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        if self.compiled:  # computed with the observation
            return self._reward, self._hit, bool(self._any_hit)
        err = self._err
        r = np.hypot(err[:, 0], err[:, 1])
        hit = self._h <= 0.0
        any_hit = hit.tobytes() != self._no_episode
        if any_hit:
            r[hit] += self.proto.collision_penalty
        np.negative(r, out=r)
        return r, hit, any_hit


@jit
def _velocity_loop(u: np.ndarray, qvel: np.ndarray, M: np.ndarray, bias: np.ndarray,
                   adr: np.ndarray, kv: float, ctrl: np.ndarray) -> None:
    """The velocity loop's torques M kv (q'_r - q') + c + g of every episode into ctrl (N, 3).

    adr: the addresses of M00, M10, M11, M20, M21, M22 in each row of M (N, nM).
    """
    for e in range(u.shape[0]):
        d0 = kv * (u[e, 0] - qvel[e, 0])
        d1 = kv * (u[e, 1] - qvel[e, 1])
        d2 = kv * (u[e, 2] - qvel[e, 2])
        m00, m10, m11 = M[e, adr[0]], M[e, adr[1]], M[e, adr[2]]
        m20, m21, m22 = M[e, adr[3]], M[e, adr[4]], M[e, adr[5]]
        ctrl[e, 0] = m00 * d0 + m10 * d1 + m20 * d2 + bias[e, 0]
        ctrl[e, 1] = m10 * d0 + m11 * d1 + m21 * d2 + bias[e, 1]
        ctrl[e, 2] = m20 * d0 + m21 * d1 + m22 * d2 + bias[e, 2]


@jit
def _observe_rewarded(state_qv: np.ndarray, time: np.ndarray, pxy: np.ndarray,
                      pdot: np.ndarray, geom_xpos: np.ndarray, geom_xmat: np.ndarray,
                      lo: int, k: int, half: np.ndarray, cx: float, cy: float, radius: float,
                      h_far: float, penalty: float, buf: np.ndarray, reward: np.ndarray,
                      hit: np.ndarray) -> bool:
    """The observation into buf[:, 0:12] (and t), the reward and the collisions; whether any.

    buf (N, 14): q, qdot, p, p_d - p, H_obs, t, p(0), as RPRVelocityVectorEnv's numpy
    path lays it out. H_obs: for rod r (geom lo + r, centre x, axis z, half-length
    half[:, r]), t the projection of P_obs - x on z and e its distance off the axis;
    |t| - h beyond the rod's end (else 0) and e give the distance, the least over the
    rods less the radius (k = 0: ``h_far``). Reward -|p_d - p|, less ``penalty`` where
    H_obs <= 0 (a collision, which ends the episode).
    """
    any_hit = False
    for e in range(buf.shape[0]):
        for j in range(6):
            buf[e, j] = state_qv[e, j]
        t = time[e]
        buf[e, 11] = t
        px, py = pxy[e, 0], pxy[e, 1]
        buf[e, 6], buf[e, 7] = px, py
        ex = buf[e, 12] + pdot[0] * t - px  # p(0) + p'_d t - p
        ey = buf[e, 13] + pdot[1] * t - py
        buf[e, 8], buf[e, 9] = ex, ey
        h = h_far
        if k > 0:
            d2 = math.inf  # the least squared distance (one root, not one hypot per rod)
            for r in range(k):
                ax, ay = cx - geom_xpos[e, lo + r, 0], cy - geom_xpos[e, lo + r, 1]
                zx, zy = geom_xmat[e, lo + r, 2], geom_xmat[e, lo + r, 5]
                off = ax * zy - ay * zx  # the real part of (P_obs - x) i conj(z)
                along = ax * zx + ay * zy  # its imaginary part, t
                beyond = max(abs(along) - half[e, r], 0.0)
                d2 = min(d2, beyond * beyond + off * off)
            h = math.sqrt(d2) - radius
        buf[e, 10] = h
        r_e = math.sqrt(ex * ex + ey * ey)  # |p_d - p|: no overflow at these sizes
        hit[e] = h <= 0.0
        if hit[e]:
            r_e += penalty
            any_hit = True
        reward[e] = -r_e
    return any_hit
