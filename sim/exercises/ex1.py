"""Exercise 1 around the loop: the RPR's kinetic-energy-minimizing velocity command.

Controller types ``min_energy_velocity`` (law [i], eq. (2)) and
``min_energy_velocity_avoid`` (law [ii], eq. (6)), each realized on the simulated robot
by the computed-torque velocity loop of controllers.velocity_loop (bandwidth kv).

Checks at the initial state: the closed forms of sim.analytic (errata E1-E3 applied)
against what the controller computed from MuJoCo in the first step of the run.

- ``J``: eq. (3) vs mj_jacSite; ``M``: eq. (4) vs mj_fullM.
- ``qdot_r_i``: J_M# p'_d, eq. (2), vs the controller's task part.
- ``kinetic_energy_i``: T of that command is at most T of the plain J# p'_d.
- avoid only: ``H_obs`` eq. (7), ``grad_H_obs`` eq. (8), ``qdot_r_ii`` eq. (6).

Checks of the run (when the scenario asks, with ``obstacle.outcome`` and
``task.max_tracking_error``), measured on MuJoCo's states after the run:

- ``min_clearance``: of the link rods (MuJoCo's capsule axes) from the obstacle; > 0
  for outcome "clear", < 0 (the rods cross it) for "collision".
- ``collided``: 1 if the rods touched or crossed the obstacle at any recorded state.
  The obstacle geom is no collider in MuJoCo, by design: the clearance of the thin rods
  is the measure, and a contact would hide the collision this metric reports.
- ``max_tracking_error``: max_t ||p_d(t) - p(t)|| with p the site P.
- ``kinetic_energy_integral``: int T dt with eq. (4) vs with MuJoCo's M, on the states.
- ``joint_range``: how far the run went outside the joint ranges (0: limits never hit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from controllers.min_energy_velocity import MinEnergyVelocity, min_energy_velocity
from controllers.obstacle_avoidance import LINK_GEOMS, ObstacleAvoidance, obstacle_avoidance
from controllers.velocity_loop import VelocityLoop
from controllers.weighted_pseudoinverse import pseudoinverse
from sim.analytic import clearance, rpr
from sim.checks import Check, at_least, at_most, compare, not_above
from sim.errors import ScenarioError
from sim.exercises.common import initial_state
from sim.loop import Trajectory

# Analytic vs MuJoCo of the same quantity at the same state: rounding only.
TOL_EXACT = 1e-9


class AttrProbe:
    """Records an attribute of a law (a float, bool or tuple of floats) each step.

    Args:
        name: key in Trajectory.signals.
        obj: the object holding the attribute.
        attr: its name.
        size: number of floats in one sample.
    """

    def __init__(self, name: str, obj: Any, attr: str, size: int):
        self.name = name
        self.shape = (size,)
        self._obj = obj
        self._attr = attr

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> None:
        """Copy the attribute into ``out``."""
        value = getattr(self._obj, self._attr)
        if self.shape == (1,):
            out[0] = value
        else:
            out[:] = value


@dataclass(frozen=True)
class RunSummary:
    """What the run checks need, measured on the recorded states (N + 1 rows).

    Attributes:
        tracking_error: (N+1,) ||p_d(t) - p(t)|| [m], p from MuJoCo's site.
        clearance: (N+1,) H_obs of MuJoCo's link capsules [m] (empty without obstacle).
        clearance_analytic: (N+1,) the same from the closed-form kinematics [m].
        closest_link: (N+1,) index of the closest link.
        kinetic_energy: (N+1,) T with MuJoCo's M [J].
        kinetic_energy_analytic: (N+1,) T with eq. (4) [J].
        range_violation: max over states and joints of the distance outside the range.
    """

    tracking_error: np.ndarray
    clearance: np.ndarray
    clearance_analytic: np.ndarray
    closest_link: np.ndarray
    kinetic_energy: np.ndarray
    kinetic_energy_analytic: np.ndarray
    range_violation: float


class Experiment:
    """Exercise 1 on the RPR: law [i] or [ii], the velocity loop, probes and checks."""

    def __init__(self, scenario: Any, robot: Any):
        cfg = scenario.controller
        src = scenario.source
        if robot.name != "rpr":
            raise ScenarioError(f"expected model rpr for controller {cfg.type}, got {robot.name}",
                                source=src, key="model")
        if scenario.task is None:
            raise ScenarioError("expected task.pdot_d (2 numbers), got no task", source=src,
                                key="task")
        self.avoid = cfg.type == "min_energy_velocity_avoid"
        obstacle = scenario.obstacle
        if self.avoid and obstacle is None:
            raise ScenarioError("expected an obstacle {center, radius} for law [ii], got none",
                                source=src, key="obstacle")
        period = scenario.timestep * scenario.steps_per_control
        if cfg.kv * period > 1.0:
            raise ScenarioError(
                f"expected kv * control period <= 1 (first-order, no overshoot), got "
                f"{cfg.kv:g} * {period:g} s = {cfg.kv * period:.3g}", source=src,
                key="controller.kv")
        self.scenario = scenario
        self.robot = robot
        self.params = robot.params
        self.q0, self.qdot0 = initial_state(scenario, robot)
        self.pdot_d = np.array(scenario.task.pdot_d, dtype=float)  # (2,) [m/s]
        self.obstacle = obstacle
        self.duration = float(scenario.duration)
        _check_feasible(self.params, self.q0, self.pdot_d, self.duration, obstacle,
                        q2_range=robot.joint_range(1), source=src)
        model = robot.model
        self.law = self._make_law(model)
        self.controller = VelocityLoop(model, self.law, kv=cfg.kv)
        self.probes: list[Any] = [
            AttrProbe("qdot_r", self.law, "qdot_r", 3),
            AttrProbe("qdot_task", self.law, "qdot_task", 3),
            AttrProbe("damped", self.law.pinv, "damped", 1),
        ]
        if self.avoid:
            self.probes += [
                AttrProbe("H_obs", self.law, "H", 1),
                AttrProbe("grad_H_obs", self.law, "grad", 3),
                AttrProbe("fd_fallback", self.law, "used_fd", 1),
            ]
        self._summary: tuple[int, RunSummary] | None = None

    def _make_law(self, model: mujoco.MjModel) -> MinEnergyVelocity:
        cfg = self.scenario.controller
        common = dict(pdot_d=tuple(self.pdot_d), kp=cfg.kp, sigma_min=cfg.sigma_min,
                      damping=cfg.damping)
        if not self.avoid:
            return MinEnergyVelocity(model, **common)
        assert self.obstacle is not None
        return ObstacleAvoidance(model, center=self.obstacle.center, radius=self.obstacle.radius,
                                 alpha=cfg.alpha, switch_tol=cfg.switch_tol, fd_step=cfg.fd_step,
                                 **common)

    # --- closed forms at the initial state ------------------------------------------

    def analytic_initial(self) -> dict[str, Any]:
        """The closed forms at q(0), v = p'_d (the task error is 0 at t = 0)."""
        cfg, p, q = self.scenario.controller, self.params, self.q0
        J = rpr.jacobian(p, q)
        M = rpr.mass_matrix(p, q)
        out: dict[str, Any] = {"J": J, "M": M, "qdot_r_i": min_energy_velocity(
            M, J, self.pdot_d, sigma_min=cfg.sigma_min, damping=cfg.damping)}
        if self.avoid:
            assert self.obstacle is not None
            grad, c, _ = clearance.rpr_gradient(
                p, q, np.array(self.obstacle.center), self.obstacle.radius,
                switch_tol=cfg.switch_tol, fd_step=cfg.fd_step)
            out["H_obs"] = c.value
            out["grad_H_obs"] = grad
            out["qdot_r_ii"] = obstacle_avoidance(M, J, self.pdot_d, grad, alpha=cfg.alpha,
                                                  sigma_min=cfg.sigma_min, damping=cfg.damping)
        return out

    def mujoco_initial(self) -> dict[str, np.ndarray]:
        """J (mj_jacSite) and M (mj_fullM) of MuJoCo at q(0), on a scratch MjData."""
        m = self.robot.model
        d = mujoco.MjData(m)
        d.qpos[:] = self.q0
        d.qvel[:] = self.qdot0
        mujoco.mj_forward(m, d)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        return {"J": jacp[:2].copy(), "M": M}

    # --- the run, measured on MuJoCo's states -----------------------------------------

    def summarize(self, traj: Trajectory) -> RunSummary:
        """Tracking, clearance and kinetic energy of every recorded state."""
        if self._summary is not None and self._summary[0] == id(traj):
            return self._summary[1]
        m = self.robot.model
        d = mujoco.MjData(m)
        n = len(traj.t)
        ee = m.site("ee").id
        geoms = [m.geom(g).id for g in LINK_GEOMS]
        half = m.geom_size[geoms, 1]  # (3,) [m]
        p = np.empty((n, 2))
        seg = np.empty((n, 3, 2, 2))
        T = np.empty(n)
        Mv = np.zeros(m.nv)
        for k in range(n):
            d.qpos[:] = traj.q[k]
            d.qvel[:] = traj.qdot[k]
            mujoco.mj_fwdPosition(m, d)
            p[k] = d.site_xpos[ee, :2]
            # (3, 2) half-axis; a fromto capsule's z axis points from "to" to "from".
            axis = d.geom_xmat[geoms][:, [2, 5]] * half[:, None]
            centre = d.geom_xpos[geoms, :2]
            seg[k, :, 0] = centre + axis
            seg[k, :, 1] = centre - axis
            mujoco.mj_mulM(m, d, Mv, d.qvel)
            T[k] = 0.5 * float(Mv @ d.qvel)
        T_a = np.array([rpr.kinetic_energy(self.params, q, v)
                        for q, v in zip(traj.q, traj.qdot, strict=True)])
        p_d = p[0] + np.outer(traj.t - traj.t[0], self.pdot_d)
        if self.obstacle is not None:
            center = np.array(self.obstacle.center)
            h, link = clearance.min_clearance(seg, center, self.obstacle.radius)
            h_a, _ = clearance.min_clearance(rpr.link_segments(self.params, traj.q), center,
                                             self.obstacle.radius)
        else:
            h = h_a = link = np.empty(0)
        violation = 0.0
        for i in range(self.robot.n):
            rng = self.robot.joint_range(i)
            if rng is not None:
                qi = traj.q[:, i]
                violation = max(violation, float(np.max(rng[0] - qi)), float(np.max(qi - rng[1])))
        s = RunSummary(tracking_error=np.linalg.norm(p_d - p, axis=1), clearance=h,
                       clearance_analytic=h_a, closest_link=link, kinetic_energy=T,
                       kinetic_energy_analytic=T_a, range_violation=max(0.0, violation))
        self._summary = (id(traj), s)
        return s

    # --- checks and metrics -----------------------------------------------------------

    def checks(self, traj: Trajectory) -> list[Check]:
        """The initial-state checks, then the run checks the scenario asks for."""
        a = self.analytic_initial()
        s = self.mujoco_initial()
        sig = traj.signals
        out = [
            compare("J", a["J"], s["J"], TOL_EXACT, note="eq. (3), E1: vs mj_jacSite"),
            compare("M", a["M"], s["M"], TOL_EXACT, note="eq. (4), E2: vs mj_fullM"),
            compare("qdot_r_i", a["qdot_r_i"], sig["qdot_task"][0], TOL_EXACT,
                    note="eq. (2): J_M# pdot_d vs the controller's, from mj_solveM"),
        ]
        # The point of the weighting: less kinetic energy than the plain J# pdot_d.
        M = s["M"]
        qi = sig["qdot_task"][0]
        qp = pseudoinverse(s["J"]) @ self.pdot_d
        t_i, t_p = 0.5 * float(qi @ M @ qi), 0.5 * float(qp @ M @ qp)
        out.append(not_above("kinetic_energy_i", t_i, t_p,
                             note="T of J_M# pdot_d [J] at most T of the plain J# pdot_d"))
        if self.avoid:
            out += [
                compare("H_obs", a["H_obs"], sig["H_obs"][0, 0], TOL_EXACT,
                        note="eq. (7), links as rods; E4: exact P_obs"),
                compare("grad_H_obs", a["grad_H_obs"], sig["grad_H_obs"][0], TOL_EXACT,
                        note="eq. (8) without the 1/2, E3: vs mj_jac at the closest point"),
                compare("qdot_r_ii", a["qdot_r_ii"], sig["qdot_r"][0], TOL_EXACT,
                        note="eq. (6)"),
            ]
        out += self._run_checks(traj)
        return out

    def _run_checks(self, traj: Trajectory) -> list[Check]:
        task, obstacle = self.scenario.task, self.obstacle
        outcome = obstacle.outcome if obstacle is not None else None
        if task.max_tracking_error is None and outcome is None:
            return []
        r = self.summarize(traj)
        out: list[Check] = []
        if outcome is not None:
            h = float(r.clearance.min())
            collided = float(h <= 0.0)
            if outcome == "clear":
                out += [
                    at_least("min_clearance", h, 0.0, note="of the link rods [m], over the run"),
                    compare("collided", 0.0, collided, 0.0, note="rods never touch the obstacle"),
                ]
            else:
                out += [
                    _below("min_clearance", h, 0.0,
                           note="[m] negative: the rods cross the obstacle, and it is reported"),
                    compare("collided", 1.0, collided, 0.0,
                            note="law [i] ignores the obstacle: the collision is reported"),
                ]
        if task.max_tracking_error is not None:
            out.append(at_most("max_tracking_error", float(r.tracking_error.max()),
                               task.max_tracking_error, note="max ||p_d(t) - p(t)|| [m]"))
        e_sim = _integral(traj.t, r.kinetic_energy)
        e_a = _integral(traj.t, r.kinetic_energy_analytic)
        out.append(compare("kinetic_energy_integral", e_a, e_sim, TOL_EXACT * max(1.0, abs(e_a)),
                           note="int T dt [J s]: eq. (4) vs MuJoCo's M on the run's states"))
        out.append(at_most("joint_range", r.range_violation, 0.0,
                           note="[rad | m] outside the joint ranges (q2 in [0, l2])"))
        return out

    def metrics(self, traj: Trajectory) -> dict[str, Any]:
        """Named numbers of the run."""
        r = self.summarize(traj)
        sig = traj.signals
        m: dict[str, Any] = {
            "max_tracking_error": float(r.tracking_error.max()),
            "final_tracking_error": float(r.tracking_error[-1]),
            "kinetic_energy_integral": _integral(traj.t, r.kinetic_energy),
            "damped_solves": int(sig["damped"].sum()),
            "max_abs_tau": np.abs(traj.ctrl).max(axis=0).tolist(),
            "qdot_r_0": sig["qdot_r"][0].tolist(),
        }
        limits = self.params.tau_max
        if limits is not None:
            m["saturated_steps"] = int((np.abs(traj.ctrl) > np.array(limits)).any(axis=1).sum())
        if self.obstacle is not None:
            k = int(np.argmin(r.clearance))
            m["min_clearance"] = float(r.clearance[k])
            m["min_clearance_time"] = float(traj.t[k])
            m["min_clearance_link"] = int(r.closest_link[k]) + 1
            m["collided"] = int(r.clearance[k] <= 0.0)
        if self.avoid:
            m["fd_fallbacks"] = int(sig["fd_fallback"].sum())
        return m


def _check_feasible(p: Any, q0: np.ndarray, pdot_d: np.ndarray, duration: float,
                    obstacle: Any, *, q2_range: tuple[float, float] | None,
                    source: str) -> None:
    """Refuse, before any stepping, a body starting in the obstacle or a path out of reach.

    Raises:
        ScenarioError: H_obs(q0) <= 0 (eq. (7)), or the desired line p_d(t) = p(0) +
            pdot_d t, t in [0, duration], leaves the annulus of ``reach``.
    """
    if obstacle is not None:
        c = clearance.rpr_clearance(p, q0, np.array(obstacle.center, dtype=float),
                                    obstacle.radius)
        if c.value <= 0.0:
            raise ScenarioError(
                f"expected the robot's body outside the obstacle at t = 0 (H_obs(q0) > 0, "
                f"eq. (7)), got H_obs = {c.value:.4g} m: link {c.link + 1} starts inside it",
                source=source, key="initial.q")
    r_min, r_max = rpr.reach(p, q2_range)
    p0 = rpr.fk(p, q0)  # (2,) [m]
    # |p_d(t)| is convex in t: its largest value is at an end, its smallest at the foot
    # of the perpendicular from the base (clipped to [0, duration]).
    vv = float(pdot_d @ pdot_d)
    t_near = 0.0 if vv == 0.0 else min(max(-float(p0 @ pdot_d) / vv, 0.0), duration)
    t_far = duration if np.linalg.norm(p0 + pdot_d * duration) >= np.linalg.norm(p0) else 0.0
    r_near = float(np.linalg.norm(p0 + pdot_d * t_near))
    r_far = float(np.linalg.norm(p0 + pdot_d * t_far))
    tol = 1e-9  # [m] rounding of fk
    if r_far > r_max + tol or r_near < r_min - tol:
        t, r = (t_far, r_far) if r_far > r_max + tol else (t_near, r_near)
        raise ScenarioError(
            f"expected the desired path p_d(t) = p(0) + pdot_d t, t in [0, {duration:g}] s, "
            f"within the RPR's reach {r_min:.4g} m <= |p| <= {r_max:.4g} m, got "
            f"|p_d({t:.4g} s)| = {r:.4g} m", source=source, key="task.pdot_d")


def _integral(t: np.ndarray, y: np.ndarray) -> float:
    """Trapezoidal integral of y over t."""
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _below(name: str, simulated: float, bound: float, *, note: str = "") -> Check:
    """Check that a measured quantity is strictly below ``bound`` (error: how far above)."""
    s = float(simulated)
    excess = max(0.0, s - bound) if math.isfinite(s) else math.inf
    return Check(name=name, analytic=float(bound), simulated=s, error=excess, tol=0.0,
                 passed=bool(math.isfinite(s) and s < bound), note=note)
