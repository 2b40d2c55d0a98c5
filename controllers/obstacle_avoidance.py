"""Kinetic-energy-minimizing command with null-space obstacle avoidance, exercise 1 [ii].

Eq. (6)::

    q'_r^[ii] = J_M# v + alpha (I - J_M# J) grad H_obs
              = alpha grad H_obs + J_M# (v - alpha J grad H_obs),

with v = p'_d + kp (p_d - p) as in eq. (2) and H_obs the clearance of eq. (7). The
null-space term moves the body away from the obstacle without changing J q'_r = v.

The clearance is measured on MuJoCo's own geometry: the link geoms are capsules
(thin rods) whose axis segments the law reads from ``geom_xpos``/``geom_xmat``. The
gradient is eq. (8) with erratum E3 (no 1/2), (da/dq)^T (a - P_obs)/||a - P_obs||, at
the closest point a of link k. da/dq is exact rigid-body kinematics taken from the
end-effector Jacobian J_P that eq. (2) already needs: the robot is planar (hinge axes
s_i z with s_i = +-1, slide axes in the plane, checked when built) and every dof moves
P, so a hinge column is s_i z x (a - o_i) = J_P,i + s_i z x (a - P), a slide column is
J_P,i, and a dof that does not move link k gives 0: what ``mj_jac`` at a would return,
without the call. Where the closest link switches (footnote 2) the gradient is central
differences of H_obs instead, evaluated with mj_kinematics on a scratch MjData, and
counted. ``obstacle_avoidance`` is the plain numpy reference of eq. (6) and
``clearance_gradient_reference`` the one of (8) through ``mj_jac``.
``BatchedObstacleAvoidance`` is the law for many episodes at once (mujoco.batch).

The step path (``__call__``) is one call of the compiled kernel of the batched form on
this one episode (controllers.kernels.obstacle_avoidance; J from ``cdof``, M^-1 J^T on
MuJoCo's factor, the clearance, the gradient and (6), every intermediate a scalar),
through its one-episode entry: four arrays, the MjData's fields as offsets into one view
of its main buffer bound once (``bind``, ``main_buffer_view``), and one read of its
results. ``reference`` is the same step in plain Python floats, which a test holds the
kernel to (1e-12): two MuJoCo calls (mj_jacSite, mj_solveM, inside
WeightedPseudoinverse.update), the three rods of the RPR unrolled (the same operations
as the loop of ``_closest``, so the same bits), and the two applications of J_M# in (6)
sharing one 2x2 solve.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from controllers.min_energy_velocity import (
    BatchedMinEnergyVelocity,
    MinEnergyVelocity,
    option_source,
)
from controllers.weighted_pseudoinverse import weighted_pseudoinverse
from sim.buffers import main_buffer_view
from sim.robots.rpr import LINK_GEOMS

if TYPE_CHECKING:
    from mujoco.batch import Batch

_sqrt = math.sqrt
_hypot = math.hypot
# ``closest`` before a first step: a distance to it is nan, never above a tolerance.
_NO_POINT = (math.nan, math.nan)

# Closest feature of the body: (H [m], link, a_x, a_y [m], gap to the next link [m],
# b_x, b_y: the next link's point nearest P_obs [m]).
Closest = tuple[float, int, float, float, float, float, float]


class ObstacleAvoidance(MinEnergyVelocity):
    """q'_r^[ii] of eq. (6) along the line p_d(t) = p(0) + p'_d t.

    A law of the sim.law contract: ``ObstacleAvoidance(model, setup)`` reads what
    MinEnergyVelocity reads, plus ``obstacle.{center, radius}`` and
    ``controller.{alpha, switch_tol, fd_step}``; a keyword argument overrides the setup.

    Args:
        model: the compiled RPR model.
        setup: the scenario's data (sim.law), or None when every keyword is given.
        pdot_d: (2,) desired end-effector velocity [m/s].
        center: (2,) obstacle centre P_obs [m].
        radius: obstacle radius r [m].
        alpha: step size of the null-space gradient term [rad^2/(m s) ...] (>= 0).
        kp: task-space position gain [1/s].
        sigma_min: threshold of the damped solve (see WeightedPseudoinverse).
        damping: damping of that solve.
        switch_tol: a jump of the closest point, or a tie between two links at points
            farther apart, larger than this counts as a switch [m].
        fd_step: step of the central differences at a switch [rad | m].
        link_geoms: names of the capsule geoms that make up the body, in link order.
        site: name of the end-effector site P.
        kernel: run the step in the compiled kernel of the batched form (one episode;
            controllers.kernels.obstacle_avoidance) rather than in the Python floats of
            ``reference``, which a test holds it to (1e-12). With it, ``pinv``'s J, X
            and ``damped`` are the kernel's; its ``rows`` are not filled.

    Attributes:
        qdot_r: (3,) tuple, the last command q'_r^[ii].
        qdot_task: (3,) tuple, its task part J_M# v (= q'_r^[i] at the same state).
        H: clearance H_obs at the last state [m] (signed).
        grad: (3,) tuple, grad H_obs at the last state.
        closest: (2,) tuple, closest point a of the body [m] ((nan, nan) before a step).
        link: index of the closest link.
        used_fd: whether the last gradient came from finite differences.
        n_fd: number of finite-difference gradients since construction.
    """

    def __init__(self, model: mujoco.MjModel, setup: Mapping[str, Any] | None = None, *,
                 pdot_d: Sequence[float] | None = None, center: Sequence[float] | None = None,
                 radius: float | None = None, alpha: float | None = None,
                 kp: float | None = None, sigma_min: float | None = None,
                 damping: float | None = None, switch_tol: float | None = None,
                 fd_step: float | None = None, link_geoms: Sequence[str] = LINK_GEOMS,
                 site: str = "ee", kernel: bool = True):
        super().__init__(model, setup, pdot_d=pdot_d, kp=kp, sigma_min=sigma_min,
                         damping=damping, site=site)
        cfg, obstacle = option_source(setup, "controller"), option_source(setup, "obstacle")
        center = obstacle["center"] if center is None else center
        radius = obstacle["radius"] if radius is None else radius
        alpha = cfg.get("alpha", 1.0) if alpha is None else alpha
        switch_tol = cfg.get("switch_tol", 1e-3) if switch_tol is None else switch_tol
        fd_step = cfg.get("fd_step", 1e-3) if fd_step is None else fd_step
        self.center = (float(center[0]), float(center[1]))  # [m]
        self.radius = float(radius)  # [m]
        self.alpha = float(alpha)
        self.switch_tol = float(switch_tol)  # [m]
        self.fd_step = float(fd_step)  # [rad | m]
        self.geom_ids = [model.geom(g).id for g in link_geoms]
        for name, g in zip(link_geoms, self.geom_ids, strict=True):
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
                raise ValueError(f"expected geom {name!r} to be a capsule (a rod)")
        self.body_ids = [int(model.geom_bodyid[g]) for g in self.geom_ids]
        self.half = [float(model.geom_size[g, 1]) for g in self.geom_ids]  # [m] half-lengths
        # The link geoms are read as one slice of rows [lo, hi) of geom_xpos / geom_xmat.
        self._lo = min(self.geom_ids)
        self._hi = max(self.geom_ids) + 1
        # Per row of the slice: the half-length of its rod (0 for a row that is no link)
        # and the link index it belongs to.
        half_rows = [0.0] * (self._hi - self._lo)
        link_of = [-1] * (self._hi - self._lo)
        for k, (g, h) in enumerate(zip(self.geom_ids, self.half, strict=True)):
            if h <= 0.0 or link_of[g - self._lo] != -1:
                raise ValueError(f"expected link geom {link_geoms[k]!r} of positive length, "
                                 f"once, got half-length {h}")
            half_rows[g - self._lo] = h
            link_of[g - self._lo] = k
        self._half_rows = tuple(half_rows)
        self._link_of = tuple(link_of)
        # The step's clearance is unrolled when the rows are the three links in order;
        # it clamps each rod's s to [-h, h] with these bounds (h0, h1, h2, -h0, -h1, -h2).
        self._unrolled = self._link_of == (0, 1, 2)
        self._clamps = (*half_rows, *(-h for h in half_rows)) if self._unrolled else ()
        self._coef = _gradient_coefficients(model, self.body_ids, self.geom_ids, self.site_id)
        self.H = math.inf  # [m]
        self.grad: tuple[float, ...] = (0.0,) * model.nv  # (3,)
        self.closest = _NO_POINT  # (2,) [m]
        self.used_fd = False
        self.link = -1
        self.n_fd = 0
        # Scratch data of the central differences: they set its qpos and run mj_kinematics,
        # so one per model serves every run (an MjData costs ~0.4 ms to allocate).
        self._fd_model = model
        self._fd_data = mujoco.MjData(model)
        self._fd_grad = np.zeros(model.nv)  # (3,)
        self._gpos = np.zeros((self._hi - self._lo, 3))  # views on data, bound in bind()
        self._gaxis = np.zeros((self._hi - self._lo, 2))
        self._pos3 = self._axis3 = np.zeros(9).data
        self._kernel = _Kernel1(model, self) if kernel else None

    def bind(self, data: mujoco.MjData) -> None:
        """Bind the views of ``data`` the step reads (done by ``reset``)."""
        super().bind(data)
        if self._kernel is not None:
            self._kernel.bind(data)
        lo, hi = self._lo, self._hi
        self._gpos = data.geom_xpos[lo:hi]  # (k, 3) capsule centres [m]
        self._gaxis = data.geom_xmat[lo:hi, 2:6:3]  # (k, 2) x, y of each capsule's z axis
        if self._unrolled:  # flat (9,) views: one 1-D tolist each
            self._pos3 = data.geom_xpos[lo:hi].reshape(-1).data  # centres x, y, z
            self._axis3 = data.geom_xmat[lo:hi].reshape(-1)[2::3].data  # z axes

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Start the line here; forget the previous closest point."""
        super().reset(model, data)
        self.closest = _NO_POINT  # no previous step: no jump of the closest point
        if self._kernel is not None:
            self._kernel.reset(self)
        if model is not self._fd_model:
            self._fd_model = model
            self._fd_data = mujoco.MjData(model)

    def _closest(self, pos: list[list[float]], axis: list[list[float]]) -> Closest:
        """Signed H_obs, eq. (7), of capsules with centres ``pos`` and z axes ``axis``."""
        cx, cy = self.center
        best = second = math.inf  # squared distances [m^2]
        # Both overwritten: link and a by the first rod (any finite distance is < inf), b by
        # the second; with one rod gap is inf and b is never read.
        link = -1  # pragma: no mutate (overwritten, see above)
        ax = ay = bx = by = 0.0  # pragma: no mutate (overwritten, see above)
        k = 0
        # strict: pos, axis and the half-lengths are all rows lo:hi (no mutate: equivalent).
        for (x, y, _), (zx, zy), h in zip(pos, axis, self._half_rows, strict=True):  # pragma: no mutate
            if h > 0.0:  # a link rod; other rows of the slice are skipped
                # The rod is centre + s z, s in [-h, h], z a unit vector in the plane.
                s = (cx - x) * zx + (cy - y) * zy
                if s > h:  # pragma: no mutate (>= is equivalent: at s = h, s = h)
                    s = h
                elif s < -h:  # pragma: no mutate (<= is equivalent: at s = -h, s = -h)
                    s = -h
                px = x + s * zx
                py = y + s * zy
                dx = px - cx
                dy = py - cy
                dist = dx * dx + dy * dy
                if dist < best:
                    second, bx, by = best, ax, ay
                    best, link, ax, ay = dist, self._link_of[k], px, py
                elif dist < second:  # pragma: no mutate (<= picks another rod at the same distance)
                    second, bx, by = dist, px, py
            k += 1
        near = _sqrt(best)
        return near - self.radius, link, ax, ay, _sqrt(second) - near, bx, by

    def clearance_of(self, data: mujoco.MjData) -> Closest:
        """Signed H_obs of the body in ``data`` (kinematics computed), eq. (7).

        Returns:
            (H [m], closest link, a_x, a_y [m], gap to the next link [m], b_x, b_y: the
            next link's point nearest P_obs [m]).
        """
        lo, hi = self._lo, self._hi
        return self._closest(data.geom_xpos[lo:hi].tolist(),
                             data.geom_xmat[lo:hi, 2:6:3].tolist())

    def clearance(self) -> float:
        """Signed H_obs [m], eq. (7), of the data last bound (kinematics computed).

        clearance_of(data)[0] without its closest point, for a caller that measures
        H_obs each step (the RPRVelocity environment): the three rods unrolled as in
        ``__call__``, read through the bound views (the same bits as clearance_of).
        """
        if not self._unrolled:
            return self._closest(self._gpos.tolist(), self._gaxis.tolist())[0]
        cx, cy = self.center
        h0, h1, h2, n0, n1, n2 = self._clamps
        x0, y0, _, x1, y1, _, x2, y2, _ = self._pos3.tolist()
        zx0, zy0, _, zx1, zy1, _, zx2, zy2, _ = self._axis3.tolist()
        s = (cx - x0) * zx0 + (cy - y0) * zy0
        s = h0 if s > h0 else n0 if s < n0 else s  # pragma: no mutate (>=, <= clamp to the same s)
        dx = x0 + s * zx0 - cx
        dy = y0 + s * zy0 - cy
        d0 = dx * dx + dy * dy  # squared distances [m^2]
        s = (cx - x1) * zx1 + (cy - y1) * zy1
        s = h1 if s > h1 else n1 if s < n1 else s  # pragma: no mutate (>=, <= clamp to the same s)
        dx = x1 + s * zx1 - cx
        dy = y1 + s * zy1 - cy
        d1 = dx * dx + dy * dy
        s = (cx - x2) * zx2 + (cy - y2) * zy2
        s = h2 if s > h2 else n2 if s < n2 else s  # pragma: no mutate (>=, <= clamp to the same s)
        dx = x2 + s * zx2 - cx
        dy = y2 + s * zy2 - cy
        d2 = dx * dx + dy * dy
        return _sqrt(min(d0, d1, d2)) - self.radius

    def _gradient_fd(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """Central differences of H_obs in q (footnote 2)."""
        return self.gradient_fd_at(model, data.qpos)

    def gradient_fd_at(self, model: mujoco.MjModel, qpos: np.ndarray) -> tuple[float, ...]:
        """Central differences of H_obs at the configuration ``qpos`` (nq,), footnote 2.

        On the law's scratch MjData (mj_kinematics), so ``qpos`` may come from anywhere:
        the batched form calls it for the episodes whose closest link switched.
        """
        fd = self._fd_data
        out = self._fd_grad
        fd.qpos[:] = qpos
        step = self.fd_step
        for i in range(model.nv):
            q0 = float(qpos[i])
            fd.qpos[i] = q0 + step
            mujoco.mj_kinematics(model, fd)
            hp = self.clearance_of(fd)[0]
            fd.qpos[i] = q0 - step
            mujoco.mj_kinematics(model, fd)
            hm = self.clearance_of(fd)[0]
            fd.qpos[i] = q0
            out[i] = (hp - hm) / (2.0 * step)
        return tuple(out.tolist())

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """q'_r^[ii] (3,) at the current state (after mj_step1); also kept in ``qdot_r``.

        Sets ``qdot_task``, ``H``, ``grad``, ``closest``, ``link``, ``used_fd`` and
        ``error`` too: the compiled kernel's (``kernel``), or ``reference``'s.
        """
        k = self._kernel
        if k is None:
            return self.reference(model, data)
        if data is not self._data:
            self.bind(data)
        k.fl_mv[k._time_at] = data.time
        if k.step(*k.args):  # footnote 2: central differences, then eq. (6) again
            k.out[_K_GRAD:_K_GRAD + 3, 0] = self._gradient_fd(model, data)
            k.finish(k.fd_ids, k.par, k.out)
            self.n_fd += 1
            self.used_fd = True
        else:
            self.used_fd = False
        ints = k.ints_mv
        if ints[1]:  # ONE_DAMPED
            self.pinv.damped = True
            self.pinv.n_damped += 1
        else:
            self.pinv.damped = False
        # The result rows (kernel's OUT layout), read once; the names index them.
        v = k.flat.tolist()
        self.qdot_task = (v[3], v[4], v[5])
        self.grad = (v[6], v[7], v[8])
        self.H = v[9]
        self.closest = (v[10], v[11])
        self.link = ints[0]  # ONE_LINK
        self.error = (v[29], v[30])
        self.qdot_r = r = (v[0], v[1], v[2])
        return r

    def reference(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """``__call__`` in Python floats: the documented step the kernel is held to."""
        # Task velocity v, eq. (2) (law [i]'s block; J and J_M# updated in rows).
        v0, v1, px, py = self._task(model, data)
        # J's rows, each read once (an attribute read per statement: a tuple display
        # of them would build and unpack a tuple).
        rows = self._rows
        jx0 = rows.jx0
        jx1 = rows.jx1
        jx2 = rows.jx2
        jy0 = rows.jy0
        jy1 = rows.jy1
        jy2 = rows.jy2
        # Clearance (7) and its closest point a.
        cx, cy = self.center
        if self._unrolled:
            # _closest unrolled for rows 0, 1, 2: the same operations in the same order
            # (the same bits), without the loop's per-row overhead.
            h0, h1, h2, n0, n1, n2 = self._clamps
            x0, y0, _, x1, y1, _, x2, y2, _ = self._pos3.tolist()
            zx0, zy0, _, zx1, zy1, _, zx2, zy2, _ = self._axis3.tolist()
            s = (cx - x0) * zx0 + (cy - y0) * zy0
            s = h0 if s > h0 else n0 if s < n0 else s  # pragma: no mutate (>=, <= clamp to the same s)
            ax = x0 + s * zx0
            ay = y0 + s * zy0
            s = (cx - x1) * zx1 + (cy - y1) * zy1
            s = h1 if s > h1 else n1 if s < n1 else s  # pragma: no mutate (>=, <= clamp to the same s)
            p1x = x1 + s * zx1
            p1y = y1 + s * zy1
            s = (cx - x2) * zx2 + (cy - y2) * zy2
            s = h2 if s > h2 else n2 if s < n2 else s  # pragma: no mutate (>=, <= clamp to the same s)
            p2x = x2 + s * zx2
            p2y = y2 + s * zy2
            dx = ax - cx
            dy = ay - cy
            best = dx * dx + dy * dy  # squared distances [m^2]
            dx = p1x - cx
            dy = p1y - cy
            d1 = dx * dx + dy * dy
            dx = p2x - cx
            dy = p2y - cy
            d2 = dx * dx + dy * dy
            link = 0
            if d1 < best:
                second, bx, by = best, ax, ay
                best, link, ax, ay = d1, 1, p1x, p1y
            else:
                second, bx, by = d1, p1x, p1y
            if d2 < best:
                second, bx, by = best, ax, ay
                best, link, ax, ay = d2, 2, p2x, p2y
            elif d2 < second:
                second, bx, by = d2, p2x, p2y
            norm = _sqrt(best)  # ||a - P_obs|| [m]
            h = norm - self.radius
            gap = _sqrt(second) - norm
        else:
            h, link, ax, ay, gap, bx, by = self._closest(self._gpos.tolist(),
                                                         self._gaxis.tolist())
            norm = h + self.radius
        prev = self.closest
        self.H = h
        self.closest = (ax, ay)
        self.link = link
        nx = ax - cx
        ny = ay - cy
        tol = self.switch_tol
        # Footnote 2: the closest point jumped, or two links tie at distinct points.
        if _hypot(ax - prev[0], ay - prev[1]) > tol \
                or gap < tol and _hypot(bx - ax, by - ay) > tol or norm <= 1e-12:
            self.grad = g0, g1, g2 = self._gradient_fd(model, data)
            self.used_fd = True
            self.n_fd += 1
        else:
            # Eq. (8), erratum E3: (da/dq)^T n, n = (a - P_obs) / ||a - P_obs||, with
            # da/dq_i = m_i J_P,i + r_i z x (a - P) (module docstring).
            nx /= norm
            ny /= norm
            m0, m1, m2, r0, r1, r2 = self._coef[link]
            w = (ax - px) * ny - (ay - py) * nx  # (z x (a - P)) . n [m]
            self.grad = g0, g1, g2 = (m0 * (jx0 * nx + jy0 * ny) + r0 * w,
                                      m1 * (jx1 * nx + jy1 * ny) + r1 * w,
                                      m2 * (jx2 * nx + jy2 * ny) + r2 * w)
            self.used_fd = False
        # Eq. (6): q'_r^[ii] = alpha grad + J_M# (v - alpha J grad), and its task part
        # J_M# v.
        wx0 = rows.wx0
        wx1 = rows.wx1
        wx2 = rows.wx2
        wy0 = rows.wy0
        wy1 = rows.wy1
        wy2 = rows.wy2
        self.qdot_task = (wx0 * v0 + wy0 * v1, wx1 * v0 + wy1 * v1, wx2 * v0 + wy2 * v1)
        al = self.alpha
        u0 = v0 - al * (jx0 * g0 + jx1 * g1 + jx2 * g2)  # v - alpha J grad (2,) [m/s]
        u1 = v1 - al * (jy0 * g0 + jy1 * g1 + jy2 * g2)
        self.qdot_r = r = (al * g0 + wx0 * u0 + wy0 * u1, al * g1 + wx1 * u0 + wy1 * u1,
                           al * g2 + wx2 * u0 + wy2 * u1)
        return r


class BatchedObstacleAvoidance(BatchedMinEnergyVelocity):
    """q'_r^[ii] of eq. (6) for the nsim episodes of a mujoco.batch.Batch at once.

    Built from one ``ObstacleAvoidance`` per episode (obstacle, alpha, switch_tol, the
    rods' half-lengths), it runs the same steps as arrays over the episodes: the
    clearance (7) of the rods from the batch's geom frames, the closest and the
    second-closest link (the same tie-breaking as the one-episode form: the first link
    wins a tie), the switch test of footnote 2, eq. (8) on the batch's Jacobian, and
    (6). Where an episode's closest link switched, its gradient is the central
    differences of its own one-episode law (``gradient_fd_at``, on that episode's
    model): a Python call for those episodes only, at those steps only.

    As in BatchedMinEnergyVelocity, the buffers are component-major ((2, k, nsim) for
    the rods' x and y, so that both coordinates go through one call), allocated once.
    The results (q'_r, J_M# v, grad, H, a, the error, and the pseudoinverse's J,
    M^-1 J^T and inverse) are rows of one (R, nsim) buffer, the layout of the compiled
    kernel (controllers.kernels.obstacle_avoidance): with ``kernel``, ``__call__``
    runs it, one call over the episodes on numba's threads, every intermediate a
    scalar; ``reference`` is the numpy form above, the documented one, which a test
    holds the kernel to (1e-12). The parameters are read at ``reset``.

    Args:
        model: the compiled model (the structure every episode shares).
        batch: the persistent mujoco.batch.Batch.
        laws: one law per episode, in the batch's order.
        models: each episode's model (for the central differences).
        kernel: run the compiled kernel (numba; compiled on first use, cached on disk)
            rather than the numpy reference.

    Attributes:
        H: (nsim,) clearance H_obs at the last state [m] (signed).
        grad: (nsim, nv) grad H_obs at the last state.
        closest: (nsim, 2) the closest points a [m] (nan before a first step).
        link: (nsim,) index of the closest link.
        used_fd: (nsim,) whether the last gradient came from finite differences.
    """

    def __init__(self, model: mujoco.MjModel, batch: Batch, laws: Sequence[ObstacleAvoidance],
                 models: Sequence[mujoco.MjModel], *, kernel: bool = True):
        super().__init__(model, batch, laws)
        first = laws[0]
        for law in laws:
            if (law._lo, law._hi, law._link_of, law._coef) != (first._lo, first._hi,
                                                              first._link_of, first._coef):
                raise ValueError("expected the same link geoms and joint structure in every "
                                 "episode")
        nsim, nv = int(batch.nsim), int(model.nv)
        self._laws = list(laws)
        self._models = list(models)
        self._qpos = batch.bind("qpos")
        self._gpos = batch.bind("geom_xpos")  # (nsim, ngeom, 3)
        self._gmat = batch.bind("geom_xmat")  # (nsim, ngeom, 9)
        rows = [r for r, k in enumerate(first._link_of) if k >= 0]
        ids = [r + first._lo for r in rows]  # geom ids of the rods, in slice order
        # A slice where the rods are consecutive geoms (a view, no gather).
        self._rows: slice | list[int] = (slice(ids[0], ids[-1] + 1)
                                         if ids == list(range(ids[0], ids[-1] + 1)) else ids)
        self._link_of = np.array([first._link_of[r] for r in rows])
        k = len(rows)
        self._half = np.array([[law._half_rows[r] for r in rows] for law in laws]).T  # (k, nsim)
        self._nhalf = -self._half
        self.center = np.array([law.center for law in laws]).T  # (2, nsim) [m]
        self.radius = np.array([law.radius for law in laws])  # (nsim,) [m]
        self.alpha = np.array([law.alpha for law in laws])  # (nsim,)
        self.switch_tol = np.array([law.switch_tol for law in laws])  # (nsim,) [m]
        self._coefT = np.array(first._coef).T  # (2 nv, links): m_i, r_i of each link
        # The results, rows of one buffer (the kernel's OUT layout): q'_r, J_M# v, grad,
        # H, a, J, M^-1 J^T, (J M^-1 J^T)^-1, y, p_d - P; the attributes are its views.
        out = self._out = np.zeros((_OUT_ROWS, nsim))
        pinv = self.pinv
        self.qdot_rT = out[0:nv]
        self.qdot_r = self.qdot_rT.T
        self._taskT = out[nv:2 * nv]  # apart from qdot_r here
        self.qdot_task = self._taskT.T
        self._gradT = out[2 * nv:3 * nv]
        self.grad = self._gradT.T
        self.H = out[3 * nv]
        self.H[:] = np.inf
        self._closestT = out[3 * nv + 1:3 * nv + 3]
        self._closestT[:] = np.nan
        self.closest = self._closestT.T
        at = 3 * nv + 3
        pinv._JT = out[at:at + 2 * nv].reshape(2, nv, nsim)
        pinv.J = pinv._JT.transpose(2, 0, 1)
        pinv._XT = out[at + 2 * nv:at + 4 * nv].reshape(2, nv, nsim)
        pinv.X = pinv._XT.transpose(2, 1, 0)
        at += 4 * nv
        pinv._invT = out[at:at + 3]
        pinv.inv = pinv._invT.T
        self._y = out[at + 3:at + 5]
        self._eT = out[at + 5:at + 7]
        self.error = self._eT.T
        self.link = np.full(nsim, -1)
        self.used_fd = np.zeros(nsim, dtype=bool)
        self._kernel = _Kernel(model, self, batch) if kernel else None
        self._ar = np.arange(nsim)  # episode e's entry of a flat (k * nsim,) row
        self._pos = np.zeros((2, k, nsim))  # x, y of each rod's centre [m]
        self._axis = np.zeros((2, k, nsim))  # x, y of each rod's z axis
        # The batch's centres and z axes (entries 2 and 5 of geom_xmat) as (2, k, nsim)
        # views, made once; rods that are not consecutive geoms are gathered per step.
        self._views = None if not isinstance(self._rows, slice) else (
            self._gpos[:, self._rows, 0:2].transpose(2, 1, 0),
            self._gmat[:, self._rows, 2:6:3].transpose(2, 1, 0))  # pragma: no mutate (2:7:3 is 2, 5 too)
        self._diff = np.zeros((2, k, nsim))
        self._pt = np.zeros((2, k, nsim))  # each rod's point nearest P_obs [m]
        self._s = np.zeros((k, nsim))
        self._dist = np.zeros((k, nsim))  # squared distances [m^2]
        self._a = np.zeros((2, nsim))  # closest point a [m]
        self._pair = np.zeros((2, nsim))
        self._n = np.zeros((2, nsim))
        self._w = np.zeros(nsim)
        self._row = np.zeros(nsim)
        self._gtmp = np.zeros((nv, nsim))
        self._jg = np.zeros((2, nv, nsim))
        self._js = np.zeros((2, nsim))
        self._z = np.zeros((2, nsim))

    def reset(self) -> None:
        """Start the lines here; forget the previous closest points; read the parameters."""
        super().reset()
        self._closestT[:] = np.nan
        if self._kernel is not None:
            self._kernel.pack(self)

    def _clearance(self) -> tuple[np.ndarray, ...]:
        """Closest point a, its distance, the gap to the next link and its point b."""
        ar, rows = self._ar, self._rows
        pos, axis, diff, s, pt, dist = (self._pos, self._axis, self._diff, self._s, self._pt,
                                        self._dist)
        if self._views is not None:
            np.copyto(pos, self._views[0])
            np.copyto(axis, self._views[1])
        else:
            np.copyto(pos, self._gpos[:, rows, 0:2].transpose(2, 1, 0))
            np.copyto(axis, self._gmat[:, rows][:, :, (2, 5)].transpose(2, 1, 0))
        c = self.center[:, None]  # (2, 1, nsim)
        # The rod is centre + s z, s in [-h, h]: s = (P_obs - centre) . z, clamped.
        np.subtract(c, pos, out=diff)
        diff *= axis
        np.add(diff[0], diff[1], out=s)
        np.minimum(s, self._half, out=s)
        np.maximum(s, self._nhalf, out=s)
        np.multiply(s, axis, out=pt)
        pt += pos
        np.subtract(pt, c, out=diff)
        diff *= diff
        np.add(diff[0], diff[1], out=dist)  # (k, nsim) squared distances [m^2]
        # The closest rod k and the next one j of each episode, as entries k nsim + e of
        # the flat rows (np.take: cheaper than fancy indexing).
        nsim = dist.shape[1]
        flat, points = dist.reshape(-1), pt.reshape(2, -1)  # pragma: no mutate (numpy reads -2 as -1)
        k = np.argmin(dist, axis=0)
        np.take(self._link_of, k, out=self.link)
        k *= nsim
        k += ar
        norm = np.take(flat, k)
        a = self._a
        np.take(points, k, axis=1, out=a)
        np.put(flat, k, np.inf)
        j = np.argmin(dist, axis=0)
        j *= nsim
        j += ar
        np.sqrt(norm, out=norm)
        gap = np.sqrt(np.take(flat, j))
        gap -= norm
        return a, norm, gap, np.take(points, j, axis=1)

    def __call__(self) -> np.ndarray:
        """q'_r^[ii] (nv, nsim) at the episodes' current states (a buffer, component-major).

        The compiled kernel's, or (without ``kernel``) the numpy reference's.
        """
        if self._kernel is None:
            return self.reference()
        fd = self._kernel.step()
        if fd is not None:  # footnote 2: central differences, then eq. (6) again
            g = self._gradT
            for e in fd.tolist():
                g[:, e] = self._laws[e].gradient_fd_at(self._models[e], self._qpos[e])
            self._kernel.finish(fd)
        return self.qdot_rT

    def reference(self) -> np.ndarray:
        """q'_r^[ii] (nv, nsim) in numpy: the documented form the kernel is held to."""
        pinv = self.pinv
        pinv.update()
        self._task()
        a, norm, gap, b = self._clearance()
        pair, row = self._pair, self._row
        np.subtract(norm, self.radius, out=self.H)
        prev = self._closestT
        tol = self.switch_tol
        # Footnote 2: the closest point jumped, or two links tie at distinct points
        # (a first step has no previous point: nan compares false).
        np.subtract(a, prev, out=pair)
        np.hypot(pair[0], pair[1], out=row)
        fd = row > tol
        np.subtract(b, a, out=pair)
        np.hypot(pair[0], pair[1], out=row)
        fd |= (gap < tol) & (row > tol)
        fd |= norm <= 1e-12
        prev[:] = a
        # Eq. (8), erratum E3: (da/dq)^T n, da/dq_i = m_i J_P,i + r_i z x (a - P).
        n, w = self._n, self._w
        np.subtract(a, self.center, out=n)
        n /= norm
        np.subtract(a, self._pT, out=pair)  # a - P
        np.multiply(pair[0], n[1], out=w)
        np.multiply(pair[1], n[0], out=row)
        w -= row  # (z x (a - P)) . n [m]
        coef = self._coefT[:, self.link]  # (2 nv, nsim)
        nv = self._gradT.shape[0]
        JT, g, jg = pinv._JT, self._gradT, self._jg
        np.multiply(JT, n[:, None], out=jg)
        np.add(jg[0], jg[1], out=g)  # J_P,i . n
        g *= coef[:nv]
        np.multiply(coef[nv:], w, out=self._gtmp)
        g += self._gtmp
        if fd.any():
            for e in np.flatnonzero(fd).tolist():
                g[:, e] = self._laws[e].gradient_fd_at(self._models[e], self._qpos[e])
        self.used_fd[:] = fd
        # Eq. (6), both applications of J_M# fused: q'_r = alpha grad + M^-1 J^T z,
        # z = y - alpha (J M^-1 J^T)^-1 J grad, and J_M# v = M^-1 J^T y.
        self._apply(self._y, self._taskT)
        js, z, inv = self._js, self._z, pinv._invT
        np.multiply(JT, g, out=jg)
        np.add(jg[:, 0], jg[:, 1], out=js)  # J grad, summed in dof order
        for i in range(2, nv):
            js += jg[:, i]
        js *= self.alpha
        np.multiply(inv[0:2], js[0], out=pair)
        np.subtract(self._y, pair, out=z)
        np.multiply(inv[1:3], js[1], out=pair)
        z -= pair
        r = self.qdot_rT
        self._apply(z, r)
        np.multiply(self.alpha, g, out=self._gtmp)
        r += self._gtmp
        return r


# Rows of BatchedObstacleAvoidance's result buffer for nv = 3 (the kernel's OUT layout).
_OUT_ROWS = 31


class _Kernel:
    """The compiled kernel's arguments, gathered once, and its two calls.

    The batch's fields are bound views (persistent across steps); the parameters are
    packed into one (P, nsim) buffer at ``pack`` (the law's reset).
    """

    def __init__(self, model: mujoco.MjModel, law: BatchedObstacleAvoidance, batch: Batch):
        from controllers.kernels import obstacle_avoidance as kernel  # numba, compiled on first use

        nv = int(model.nv)
        if nv != kernel.NV or kernel.OUT_ROWS != _OUT_ROWS:
            raise ValueError(f"expected {kernel.NV} dofs, got nv = {nv}")
        pinv = law.pinv
        site = pinv.site_id
        root = int(model.body_rootid[model.site_bodyid[site]])
        mask = np.ones(nv) if pinv._mask is None else pinv._mask[:, 0].copy()
        fac = np.array([(r, adr, c) for r, row in enumerate(pinv._rows) for adr, c in row],
                       dtype=np.int64).reshape(-1, 3)
        ids = (list(range(law._rows.start, law._rows.stop)) if isinstance(law._rows, slice)
               else list(law._rows))
        rods = np.array([ids, law._link_of.tolist()], dtype=np.int64).T.copy()
        coef = np.ascontiguousarray(law._coefT.T)  # (links, 2 nv)
        nsim = int(batch.nsim)
        self._k = kernel
        self.par = np.zeros((kernel.PAR_HALF + len(ids), nsim))
        self._args = (batch.bind("cdof"), batch.bind("site_xpos"), batch.bind("subtree_com"),
                      batch.bind("qLD"), batch.bind("qLDiagInv"), batch.bind("geom_xpos"),
                      batch.bind("geom_xmat"), batch.bind("time"),
                      np.array([site, root], dtype=np.int64), mask, fac, rods, coef,
                      self.par, law._out, law.link, pinv.damped, law.used_fd)
        self._fd = law.used_fd

    def pack(self, law: BatchedObstacleAvoidance) -> None:
        """The law's parameters into ``par`` (the kernel's PAR rows)."""
        k, par = self._k, self.par
        par[k.PAR_PDOT:k.PAR_PDOT + 2] = law.pdot_d
        par[k.PAR_KP] = law.kp
        par[k.PAR_P0:k.PAR_P0 + 2] = law.p0
        par[k.PAR_T0] = law.t0
        par[k.PAR_SIGMA] = law.pinv.sigma_min
        par[k.PAR_DAMP] = law.pinv.damping
        par[k.PAR_CENTER:k.PAR_CENTER + 2] = law.center
        par[k.PAR_RADIUS] = law.radius
        par[k.PAR_ALPHA] = law.alpha
        par[k.PAR_TOL] = law.switch_tol
        par[k.PAR_HALF:] = law._half

    def step(self) -> np.ndarray | None:
        """Run the kernel; the episodes whose gradient must be central differences, or None."""
        if self._k.avoidance_step(*self._args) == 0:
            return None
        return np.flatnonzero(self._fd)

    def finish(self, ids: np.ndarray) -> None:
        """Eq. (6) again for the episodes ``ids``, their gradient replaced."""
        self._k.avoidance_finish(ids, self.par, self._args[14])


# Row of the gradient in the kernel's OUT layout (checked against the kernel at build).
_K_GRAD = 6


class _Kernel1:
    """The compiled kernel of one ObstacleAvoidance: the batched kernel on one episode.

    Its entry ``avoidance_step_one`` takes four arrays (numba unboxes each argument at
    every call): one float64 view of the bound MjData's main buffer over the fields
    the step reads (persistent: MuJoCo never moves them), the integer tables with the
    fields' offsets, the constants (the parameters packed at ``reset``, the time copied
    in at each step, the mask and the gradient's coefficients), and the results.
    """

    def __init__(self, model: mujoco.MjModel, law: ObstacleAvoidance):
        from controllers.kernels import obstacle_avoidance as kernel  # numba, compiled on first use

        nv = int(model.nv)
        # ``__call__`` reads the result rows by these indices.
        if (nv != kernel.NV or kernel.OUT_GRAD != _K_GRAD or kernel.OUT_ROWS != _OUT_ROWS
                or (kernel.OUT_QDOT, kernel.OUT_TASK, kernel.OUT_H, kernel.OUT_A, kernel.OUT_E)
                != (0, 3, 9, 10, 29) or (kernel.ONE_LINK, kernel.ONE_DAMPED) != (0, 1)):
            raise ValueError(f"expected {kernel.NV} dofs, got nv = {nv}")
        site = law.site_id
        self._k = kernel
        self.step = kernel.avoidance_step_one
        self.finish = kernel.avoidance_finish
        self.fd_ids = np.zeros(1, dtype=np.int64)
        # The rods in geom order, as ``reference`` scans them (the first wins a tie).
        rows = [r for r, link in enumerate(law._link_of) if link >= 0]
        rods = [[law._lo + r, law._link_of[r]] for r in rows]
        self._half = np.array([law._half_rows[r] for r in rows])  # [m]
        fac = _factor_entries(model)
        ints = np.zeros(kernel.ONE_TABLES + fac.size + 2 * len(rods), dtype=np.int64)
        ints[kernel.ONE_SITE] = site
        ints[kernel.ONE_ROOT] = int(model.body_rootid[model.site_bodyid[site]])
        ints[kernel.ONE_NFAC], ints[kernel.ONE_NROD] = len(fac), len(rods)
        ints[kernel.ONE_TABLES:] = [*fac.reshape(-1).tolist(), *(x for r in rods for x in r)]
        self.ints = ints
        # fl: the parameters (PAR rows), the time, the mask (every dof moves P, checked by
        # _gradient_coefficients: the whole chain) and the gradient's coefficients.
        n_par = kernel.PAR_HALF + len(rods)
        coef = np.array(law._coef, dtype=float).reshape(-1)  # (links x 2 nv)
        self.fl = np.concatenate([np.zeros(n_par + 1), np.ones(nv), coef])
        self.par = self.fl[:n_par].reshape(n_par, 1)  # the same memory
        self._time_at = n_par
        self.out = np.zeros((_OUT_ROWS, 1))
        self.flat = self.out.reshape(-1)  # the same memory: one tolist reads the results
        # The same memory as memoryviews: item reads and writes skip numpy's dispatch.
        self.fl_mv, self.ints_mv = self.fl.data, self.ints.data
        # The pseudoinverse's J and M^-1 J^T rows are the kernel's.
        law.pinv.J = self.out[kernel.OUT_J:kernel.OUT_J + 2 * nv, 0].reshape(2, nv)
        law.pinv.X = self.out[kernel.OUT_X:kernel.OUT_X + 2 * nv, 0].reshape(2, nv)
        self.args: tuple[Any, ...] = ()
        self._data: mujoco.MjData | None = None

    def bind(self, data: mujoco.MjData) -> None:
        """The kernel's arguments on ``data``'s fields."""
        k, ints = self._k, self.ints
        buf, offsets = main_buffer_view(data, (data.cdof, data.site_xpos, data.subtree_com,
                                               data.qLD, data.qLDiagInv, data.geom_xpos,
                                               data.geom_xmat))
        (ints[k.ONE_CDOF], ints[k.ONE_XPOS], ints[k.ONE_COM], ints[k.ONE_QLD],
         ints[k.ONE_DINV], ints[k.ONE_GPOS], ints[k.ONE_GMAT]) = offsets
        ints[k.ONE_NSITE] = data.site_xpos.shape[0]
        ints[k.ONE_NBODY] = data.subtree_com.shape[0]
        ints[k.ONE_NM] = data.qLD.shape[0]
        ints[k.ONE_NGEOM] = data.geom_xpos.shape[0]
        self._data = data  # buf reads its memory: it must live as long
        self.args = (buf, ints, self.fl, self.out)

    def reset(self, law: ObstacleAvoidance) -> None:
        """The law's parameters into ``par``; no previous closest point."""
        k, par = self._k, self.par
        par[k.PAR_PDOT:k.PAR_PDOT + 2, 0] = law.pdot_d
        par[k.PAR_KP, 0] = law.kp
        par[k.PAR_P0:k.PAR_P0 + 2, 0] = law.p0
        par[k.PAR_T0, 0] = law.t0
        par[k.PAR_SIGMA, 0] = law.pinv.sigma_min
        par[k.PAR_DAMP, 0] = law.pinv.damping
        par[k.PAR_CENTER:k.PAR_CENTER + 2, 0] = law.center
        par[k.PAR_RADIUS, 0] = law.radius
        par[k.PAR_ALPHA, 0] = law.alpha
        par[k.PAR_TOL, 0] = law.switch_tol
        par[k.PAR_HALF:, 0] = self._half
        self.out[k.OUT_A:k.OUT_A + 2] = np.nan


def _factor_entries(model: mujoco.MjModel) -> np.ndarray:
    """(n, 3) int64: each off-diagonal entry of MuJoCo's factor (row, address in qLD, column).

    Rows in increasing order, as BatchedWeightedPseudoinverse walks them (the diagonal
    is the last entry of each row of MuJoCo's CSR layout of M).
    """
    out = []
    for r in range(model.nv):
        start, count = int(model.M_rowadr[r]), int(model.M_rownnz[r])
        cols = model.M_colind[start:start + count].tolist()
        if cols[-1] != r:
            raise ValueError("expected the diagonal last in each row of MuJoCo's factor")
        out += [(r, start + k, int(c)) for k, c in enumerate(cols[:-1])]
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def _gradient_coefficients(model: mujoco.MjModel, bodies: Sequence[int], geoms: Sequence[int],
                           site: int) -> list[tuple[float, ...]]:
    """Per link body: (m_0..m_{n-1}, r_0..r_{n-1}) of da/dq_i = m_i J_P,i + r_i z x (a - P).

    m_i is 1 if dof i moves the body, else 0; r_i = m_i s_i for a hinge of world axis
    s_i z (s_i = +-1), 0 for a slide. Raises ValueError unless the robot is planar in x, y
    (hinge axes along z, slide axes and link rods in the plane) with every dof moving
    the site P: that is what makes the formula exact, and the rods' z axes unit vectors
    of the plane at every configuration (rotations about z keep them there).
    """
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    site_body = int(model.site_bodyid[site])

    def moves(dof: int, body: int) -> bool:
        target = int(model.dof_bodyid[dof])
        while body > 0:
            if body == target:
                return True
            body = int(model.body_parentid[body])
        return False

    sign = []
    for i in range(model.nv):
        jnt = int(model.dof_jntid[i])
        axis = d.xaxis[jnt]
        kind = model.jnt_type[jnt]
        if kind == mujoco.mjtJoint.mjJNT_HINGE and abs(abs(axis[2]) - 1.0) < 1e-12:
            sign.append(1.0 if axis[2] > 0 else -1.0)
        elif kind == mujoco.mjtJoint.mjJNT_SLIDE and abs(axis[2]) < 1e-12:
            sign.append(0.0)
        else:
            raise ValueError(f"expected dof {i} to be a hinge about z or a slide in the x, y "
                             f"plane, got joint type {int(kind)} with axis {axis.tolist()}")
        if not moves(i, site_body):
            raise ValueError(f"expected dof {i} to move the end-effector site")
    for g in geoms:
        if abs(d.geom_xmat[g, 8]) > 1e-12:
            raise ValueError(f"expected link rod {model.geom(g).name!r} in the x, y plane, got "
                             f"axis {d.geom_xmat[g].reshape(3, 3)[:, 2].tolist()}")
    out = []
    for b in bodies:
        m = [1.0 if moves(i, b) else 0.0 for i in range(model.nv)]
        out.append((*m, *(mi * si for mi, si in zip(m, sign, strict=True))))
    return out


def clearance_gradient_reference(model: mujoco.MjModel, data: mujoco.MjData, body: int,
                                 a: Sequence[float], center: Sequence[float]) -> np.ndarray:
    """Reference eq. (8), E3: (da/dq)^T (a - P_obs)/||a - P_obs|| (nv,), da/dq from mj_jac.

    Args:
        model: the compiled model.
        data: its data, kinematics computed.
        body: id of the body the closest point a is fixed to.
        a: (2,) closest point [m], in the plane z = 0 of the links.
        center: (2,) obstacle centre P_obs [m].
    """
    jac = np.zeros((3, model.nv))
    point = np.zeros(3)  # a, in the plane z = 0 of the links
    point[:2] = a
    mujoco.mj_jac(model, data, jac, None, point, body)
    n = np.asarray(a, float) - np.asarray(center, float)
    return jac[:2].T @ (n / np.linalg.norm(n))


# No damping by default; sigma_min's default mutated alone is equivalent (no damping to add,
# and the flag is dropped).
def obstacle_avoidance(M: np.ndarray, J: np.ndarray, v: np.ndarray, grad: np.ndarray, *,
                       alpha: float,
                       sigma_min: float = 0.0,  # pragma: no mutate
                       damping: float = 0.0) -> np.ndarray:
    """Reference eq. (6) in plain numpy: J_M# v + alpha (I - J_M# J) grad (n,)."""
    JM, _ = weighted_pseudoinverse(M, J, sigma_min=sigma_min, damping=damping)
    n = len(M)
    return JM @ np.asarray(v, float) + alpha * (np.eye(n) - JM @ J) @ np.asarray(grad, float)
