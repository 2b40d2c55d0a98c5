"""Exercise 1 around the loop: the RPR's kinetic-energy-minimizing velocity command.

Controller types ``min_energy_velocity`` (law [i], eq. (2)) and
``min_energy_velocity_avoid`` (law [ii], eq. (6)). The law under test (the exam's, or a
user's through sim.law) returns q'_r; the testbed realizes it with the computed-torque
velocity loop of sim.actuation (bandwidth kv), and records it.

Every check reads what MuJoCo recorded (states, the applied command q'_r) and a closed
form of sim.analytic that no law calls: the minimization of [i] is solved by its KKT
system (sim.analytic.min_energy), never through J_M#.

Model checks (the exam's closed forms of the RPR vs MuJoCo, at q(0)):

- ``J``: eq. (3) vs mj_jacSite (E1); ``M``: eq. (4) vs mj_fullM (E2).
- with an obstacle: ``H_obs``: eq. (7) on the exam's rods vs MuJoCo's capsule axes (E4);
  law [ii]: ``grad_H_obs``: eq. (8) without the 1/2 (E3) vs central differences of
  H_obs on MuJoCo's geometry.

Requirements (any correct law), at every control step of the run:

- ``task_velocity``: J q'_r = p'_d + kp (p_d - p), J from mj_jacSite, p from site ee.
- law [i]: ``qdot_r_i``, the command at t = 0 vs the least-energy command (5), and
  ``kinetic_energy_excess``, T(q'_r) above the least T among commands with the same
  J q'_r, over the run, on the closed-form J and M.
- ``max_tracking_error`` (with ``task.max_tracking_error``), ``min_clearance`` (with
  ``obstacle.outcome: clear``: at least ``obstacle.min_clearance``), ``joint_range``.

Design (eq. (6), the exam's choice of law [ii]):

- ``qdot_r_ii``: the command at t = 0 vs alpha grad H + its least-energy correction.
- ``min_clearance`` with ``outcome: collision``: law [i] ignores the obstacle, and the
  collision is reported (the obstacle geom is no collider in MuJoCo, by design).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import mujoco
import numpy as np

from sim.actuation import VelocityLoop
from sim.analytic import clearance, min_energy, rpr
from sim.checks import Check, at_least, below, compare, not_above
from sim.curves import Curve
from sim.diagnosis import Reference, Term, diagnosis_rows, law_command
from sim.errors import ScenarioError
from sim.exercises import ControllerType, Environment, Exercise
from sim.exercises.common import initial_state, law_under_test, make_setup
from sim.loop import Trajectory
from sim.params import NonNegative, Positive, Vec2
from sim.robots.rpr import LINK_GEOMS
from sim.schema import ControllerConfig, Section

if TYPE_CHECKING:
    from sim.model import Robot
    from sim.scenario import Scenario

# --- Scenario sections of this exercise ---------------------------------------


class Obstacle(Section):
    """A circular obstacle in the plane of the RPR (exercise 1)."""

    center: Vec2  # [m]
    radius: Positive  # [m]
    # What the run must show about the body and the obstacle (checked): "clear"
    # (min_clearance >= min_clearance below), "collision" (the law ignores the obstacle and the
    # run reports that the rods crossed it); None: clearance reported as metrics only.
    outcome: Literal["clear", "collision"] | None = None
    # [m] the clearance "clear" must keep over the run: touching (0) is not clear
    min_clearance: Positive = 1e-3


class Task(Section):
    """End-effector task of exercise 1: p_d(t) = p(0) + pdot_d t."""

    pdot_d: Vec2  # [m/s]
    # [m] bound on max_t |p_d(t) - p(t)| (checked); None: tracking reported as a metric only
    max_tracking_error: Positive | None = None


class MinEnergyVelocityConfig(ControllerConfig):
    """Exercise 1 [i], eq. (2): qdot_r = J_M# (pdot_d + kp (p_d - p))."""

    type: Literal["min_energy_velocity"]
    kp: NonNegative = 0.0  # [1/s] task-space position gain; 0: the exam's open-loop value
    kv: Positive = 200.0  # [1/s] bandwidth of the low-level joint velocity loop
    sigma_min: Positive = 1e-4  # below this singular value of J M^-1 J^T: damped solve
    damping: Positive = 1e-3  # damping of that solve


class MinEnergyVelocityAvoidConfig(MinEnergyVelocityConfig):
    """Exercise 1 [ii], eq. (6): adds alpha (I - J_M# J) grad H_obs."""

    type: Literal["min_energy_velocity_avoid"]  # type: ignore[assignment]
    alpha: NonNegative = 1.0  # step size of the null-space gradient term
    # Footnote 2: where the closest link switches (or two links are within switch_tol of
    # each other), grad H_obs is taken by central differences of step fd_step.
    switch_tol: Positive = 1e-3  # [m]
    fd_step: Positive = 1e-3  # [rad | m]


# --- The experiment -----------------------------------------------------------

# Analytic vs MuJoCo of the same quantity at the same state: rounding only.
TOL_EXACT = 1e-9
# The least-energy command: a correct law computed another way (M^-1 by another
# factorization, J_M# or the KKT system) agrees to rounding, ~1e-13 at the exam's data;
# the plain pseudoinverse is 0.1 rad/s off.
TOL_COMMAND = 1e-8  # [rad/s, m/s]
# Law [ii] at t = 0: grad H_obs by central differences instead of eq. (8) moves the
# command by alpha times the O(step^2) error of the differences, projected: 1.2e-6 at the
# scenario's default fd_step = 1e-3 on ex1_avoid_ii, 1e-8 at step 1e-4. The printed 1/2
# (E3) moves it by ~0.5 alpha.
TOL_COMMAND_II = 1e-4  # [rad/s, m/s]
# J q'_r = v: the rounding of a 2x2 solve; a command realizing another task velocity
# (no kp term, a plain 0) misses by the order of |v|.
TOL_TASK = 1e-8  # [m/s]
# Kinetic energy above the least: quadratic in the distance from the minimizer, so a
# command 1e-4 rad/s off it has an excess of ~1e-8 J at the exam's data; the plain
# pseudoinverse has 2.15 J.
TOL_EXCESS = 1e-9  # [J]
# Central differences of H_obs on MuJoCo's geometry vs eq. (8): third-order terms of a
# point-to-circle distance, 4e-8 at step 1e-4 at the exam's data.
FD_STEP = 1e-4  # [rad | m]
TOL_GRAD = 1e-6


class AttrProbe:
    """Records an attribute of a law (a float, bool or tuple of floats) each step.

    For the plots of a law that offers diagnostics (the exam's laws do); no check reads
    these signals.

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
        if self.shape == (1,):  # pragma: no mutate (out[:] = a scalar is the same)
            out[0] = value
        else:
            out[:] = value


# The diagnostics a law may offer, recorded for the plots: (signal, attribute path, size).
DIAGNOSTICS = (("qdot_task", "qdot_task", 3), ("damped", "pinv.damped", 1),
               ("H_obs", "H", 1), ("grad_H_obs", "grad", 3), ("fd_fallback", "used_fd", 1))


def diagnostic_probes(law: Any) -> list[AttrProbe]:
    """Probes of the DIAGNOSTICS ``law`` has (none for a law that has none)."""
    out = []
    for name, path, size in DIAGNOSTICS:
        *owners, attr = path.split(".")
        obj = law
        for o in owners:
            obj = getattr(obj, o, None)
        if obj is not None and hasattr(obj, attr):
            out.append(AttrProbe(name, obj, attr, size))
    return out


def capsule_segments(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(3, 2, 2) end points of the link capsules' axes in the plane [m] (kinematics done)."""
    geoms = [m.geom(g).id for g in LINK_GEOMS]
    half = m.geom_size[geoms, 1]  # (3,) [m]
    # (3, 2) half-axis; a fromto capsule's z axis points from "to" to "from".
    axis = d.geom_xmat[geoms][:, [2, 5]] * half[:, None]
    centre = d.geom_xpos[geoms, :2]
    return np.stack([centre + axis, centre - axis], axis=1)


@dataclass(frozen=True)
class RunSummary:
    """What the run checks need, measured on the recorded states (N + 1 rows).

    Attributes:
        p: (N+1, 2) site ee in the plane [m].
        jacobian: (N+1, 2, 3) mj_jacSite of site ee.
        tracking_error: (N+1,) ||p_d(t) - p(t)|| [m].
        clearance: (N+1,) H_obs of MuJoCo's link capsules [m] (empty without obstacle).
        closest_link: (N+1,) index of the closest link.
        kinetic_energy: (N+1,) T with MuJoCo's M [J].
        range_margin: min over states and limited joints of the distance inside the
            range [rad | m] (negative: outside; inf without limited joints).
    """

    p: np.ndarray
    jacobian: np.ndarray
    tracking_error: np.ndarray
    clearance: np.ndarray
    closest_link: np.ndarray
    kinetic_energy: np.ndarray
    range_margin: float


class Experiment:
    """Exercise 1 on the RPR: law [i] or [ii], the velocity loop, and the checks."""

    def __init__(self, scenario: Scenario, robot: Robot, *, law: Any = None):
        cfg = scenario.config_as(MinEnergyVelocityConfig)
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
        self.setup = make_setup(scenario, robot, self.q0, self.qdot0)
        self.law, self.law_name = law_under_test(scenario, robot, law, self.setup)
        self.controller = VelocityLoop(robot.model, self.law, kv=cfg.kv)
        self.probes: list[Any] = diagnostic_probes(self.law)
        self._summary: tuple[int, RunSummary] | None = None

    # --- closed forms at the initial state ------------------------------------------

    def analytic_initial(self) -> dict[str, Any]:
        """The closed forms at q(0), v = p'_d (the task error is 0 at t = 0)."""
        p, q = self.params, self.q0
        J = rpr.jacobian(p, q)
        M = rpr.mass_matrix(p, q)
        out: dict[str, Any] = {"J": J, "M": M,
                               "qdot_r_i": min_energy.least_energy_command(M, J, self.pdot_d)}
        if self.obstacle is not None:
            center = np.array(self.obstacle.center)
            out["H_obs"] = clearance.rpr_clearance(p, q, center, self.obstacle.radius).value
            if self.avoid:
                cfg = self.scenario.config_as(MinEnergyVelocityAvoidConfig)
                grad, _, _ = clearance.rpr_gradient(p, q, center, self.obstacle.radius,
                                                    switch_tol=cfg.switch_tol,
                                                    fd_step=cfg.fd_step)
                out["grad_H_obs"] = grad
                # Eq. (6) is the least-energy correction of alpha grad H to the task.
                out["qdot_r_ii"] = min_energy.least_energy_command(M, J, self.pdot_d,
                                                                   cfg.alpha * grad)
        return out

    def mujoco_initial(self) -> dict[str, Any]:
        """MuJoCo at q(0), on a scratch MjData.

        J (mj_jacSite), M (mj_fullM) and, with an obstacle, H_obs of the capsules and its
        central differences (step FD_STEP).
        """
        m = self.robot.model
        d = mujoco.MjData(m)
        d.qpos[:] = self.q0
        d.qvel[:] = self.qdot0
        mujoco.mj_forward(m, d)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        out: dict[str, Any] = {"J": jacp[:2].copy(), "M": M}
        if self.obstacle is not None:
            center = np.array(self.obstacle.center)

            def h(q: np.ndarray) -> float:
                d.qpos[:] = q
                mujoco.mj_kinematics(m, d)
                seg = capsule_segments(m, d)[None]
                return float(clearance.min_clearance(seg, center, self.obstacle.radius)[0][0])

            out["H_obs"] = h(self.q0)
            grad = np.zeros(m.nv)
            for i in range(m.nv):
                e = np.zeros(m.nv)
                e[i] = FD_STEP
                grad[i] = (h(self.q0 + e) - h(self.q0 - e)) / (2 * FD_STEP)
            out["grad_H_obs"] = grad
        return out

    # --- the run, measured on MuJoCo's states -----------------------------------------

    def summarize(self, traj: Trajectory) -> RunSummary:
        """Kinematics, tracking, clearance and kinetic energy of every recorded state."""
        if self._summary is not None and self._summary[0] == id(traj):
            return self._summary[1]
        m = self.robot.model
        d = mujoco.MjData(m)
        n = len(traj.t)
        ee = m.site("ee").id
        p = np.empty((n, 2))
        jac = np.empty((n, 2, m.nv))
        jacp = np.zeros((3, m.nv))
        seg = np.empty((n, 3, 2, 2))
        T = np.empty(n)
        Mv = np.zeros(m.nv)
        for k in range(n):
            d.qpos[:] = traj.q[k]
            d.qvel[:] = traj.qdot[k]
            mujoco.mj_fwdPosition(m, d)
            p[k] = d.site_xpos[ee, :2]
            mujoco.mj_jacSite(m, d, jacp, None, ee)
            jac[k] = jacp[:2]
            seg[k] = capsule_segments(m, d)
            mujoco.mj_mulM(m, d, Mv, d.qvel)
            T[k] = 0.5 * float(Mv @ d.qvel)
        p_d = p[0] + np.outer(traj.t - traj.t[0], self.pdot_d)
        if self.obstacle is not None:
            h, link = clearance.min_clearance(seg, np.array(self.obstacle.center),
                                              self.obstacle.radius)
        else:
            h = link = np.empty(0)
        margin = np.inf
        for i in range(self.robot.n):
            rng = self.robot.joint_range(i)
            if rng is not None:
                qi = traj.q[:, i]
                margin = min(margin, float(np.min(qi - rng[0])), float(np.min(rng[1] - qi)))
        s = RunSummary(p=p, jacobian=jac, tracking_error=np.linalg.norm(p_d - p, axis=1),
                       clearance=h, closest_link=link, kinetic_energy=T, range_margin=margin)
        self._summary = (id(traj), s)
        return s

    def control_rows(self, traj: Trajectory) -> np.ndarray:
        """Rows of the steps at which the law was called (one per control period)."""
        return np.arange(0, traj.n_steps, self.scenario.steps_per_control)

    def task_velocity(self, traj: Trajectory, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 2) v = p'_d + kp (p_d(t) - p) the task asks for at those rows."""
        r = self.summarize(traj)
        t = traj.t[rows] - traj.t[0]
        p_d = r.p[0] + np.outer(t, self.pdot_d)
        return self.pdot_d + self.scenario.config_as(MinEnergyVelocityConfig).kp * (p_d - r.p[rows])

    def terms(self, traj: Trajectory, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The terms of (2) or (6) (REFERENCE_I, REFERENCE_II) at ``rows``, (len(rows), 3).

        On the closed forms J (3), M (4) of sim.analytic.rpr at the recorded q (E1, E2),
        the task velocity v = p'_d + kp (p_d - p) of the recorded p; J_M# v by the KKT
        system of sim.analytic.min_energy, grad H_obs by eq. (8) without the 1/2 (E3), or
        central differences where the closest link switches.
        """
        p = self.params
        v = self.task_velocity(traj, rows)
        cfg = self.scenario.config_as(MinEnergyVelocityAvoidConfig) if self.avoid else None
        names = ["JM_pinv_pdot", "J_pinv_pdot"] + (["nullspace_grad_H"] if self.avoid else [])
        out = {k: np.empty((len(rows), self.robot.n)) for k in names}
        for j, k in enumerate(rows):
            q = traj.q[k, : self.robot.n]
            J, M = rpr.jacobian(p, q), rpr.mass_matrix(p, q)
            out["JM_pinv_pdot"][j] = min_energy.least_energy_command(M, J, v[j])
            out["J_pinv_pdot"][j] = np.linalg.pinv(J) @ v[j]
            if self.avoid:
                # Law [ii] has both (a narrowing for mypy: with or, the same).
                assert self.obstacle is not None and cfg is not None  # pragma: no mutate
                grad, _, _ = clearance.rpr_gradient(
                    p, q, np.array(self.obstacle.center), self.obstacle.radius,
                    switch_tol=cfg.switch_tol, fd_step=cfg.fd_step)
                # The least-energy correction of alpha grad H: alpha grad H + J_M# (v - J
                # alpha grad H), less J_M# v, is alpha (I - J_M# J) grad H.
                out["nullspace_grad_H"][j] = min_energy.least_energy_command(
                    M, J, v[j], cfg.alpha * grad) - out["JM_pinv_pdot"][j]
        return out

    def known_factors(self) -> dict[str, list[tuple[float, str]]]:
        """Extra factors of a term the diagnosis names by their meaning (sim.diagnosis)."""
        return {"nullspace_grad_H": [(0.5, "the factor 1/2 printed in (8), E3")]}

    def reference_curves(self, traj: Trajectory) -> list[Curve]:
        """What the report draws beside the recorded series (sim.curves).

        The exam's law, (2) or (6), at the recorded states, beside the command q'_r.
        """
        ref = REFERENCE_II if self.avoid else REFERENCE_I
        rows = diagnosis_rows(traj, self.scenario.steps_per_control)
        law = law_command(ref, self.terms(traj, rows))
        return [Curve("command", f"{ref.equation} at the recorded states", traj.t[rows], law)]

    # --- checks and metrics -----------------------------------------------------------

    def checks(self, traj: Trajectory) -> list[Check]:
        """The model checks at q(0), the command checks, then the run's."""
        a = self.analytic_initial()
        s = self.mujoco_initial()
        cmd = traj.command
        out = [
            compare("J", a["J"], s["J"], TOL_EXACT, kind="model",
                    note="eq. (3), E1: vs mj_jacSite", unit="m/rad, 1, m/rad"),
            compare("M", a["M"], s["M"], TOL_EXACT, kind="model",
                    note="eq. (4), E2: vs mj_fullM", unit="kg m^2, kg m, kg"),
        ]
        if self.obstacle is not None:
            out.append(compare("H_obs", a["H_obs"], s["H_obs"], TOL_EXACT, kind="model",
                               note="eq. (7), rods vs MuJoCo's capsules; E4: exact P_obs", unit="m"))
        if self.avoid:
            out.append(compare("grad_H_obs", a["grad_H_obs"], s["grad_H_obs"], TOL_GRAD,
                               kind="model", note="eq. (8) without the 1/2, E3: vs central "
                               f"differences of H_obs on MuJoCo (step {FD_STEP:g})", unit="m/rad, 1, m/rad"))
        # Requirements at every control step: J q'_r = v and, for [i], least energy.
        rows = self.control_rows(traj)
        r = self.summarize(traj)
        v = self.task_velocity(traj, rows)
        realized = np.einsum("kij,kj->ki", r.jacobian[rows], cmd[rows])
        miss = np.abs(realized - v).max(axis=1)
        worst = int(np.argmax(miss))
        out.append(not_above("task_velocity", float(miss[worst]), TOL_TASK,
                             note=f"max |J q'_r - (p'_d + kp (p_d - p))| [m/s], J of "
                             f"mj_jacSite (worst at t = {traj.t[rows[worst]]:.4g} s)", unit="m/s"))
        if not self.avoid:
            out.append(compare("qdot_r_i", a["qdot_r_i"], cmd[0], TOL_COMMAND,
                               note="(2)/(5): q'_r(0) vs the least-energy command (KKT)",
                               unit="rad/s, m/s, rad/s"))
            excess = np.array([min_energy.kinetic_energy_excess(
                rpr.mass_matrix(self.params, traj.q[k]), rpr.jacobian(self.params, traj.q[k]),
                cmd[k]) for k in rows])
            w = int(np.argmax(excess))
            out.append(not_above("kinetic_energy_excess", float(excess[w]), TOL_EXCESS,
                                 note="max T(q'_r) - least T with the same J q'_r [J], eqs. "
                                 f"(3), (4) (worst at t = {traj.t[rows[w]]:.4g} s)", unit="J"))
        else:
            out.append(compare("qdot_r_ii", a["qdot_r_ii"], cmd[0], TOL_COMMAND_II,
                               kind="design", note="eq. (6): q'_r(0) vs alpha grad H + its "
                               "least-energy correction (KKT)", unit="rad/s, m/s, rad/s"))
        out += self._run_checks(traj)
        return out

    def _run_checks(self, traj: Trajectory) -> list[Check]:
        task, obstacle = self.scenario.task, self.obstacle
        r = self.summarize(traj)
        out: list[Check] = []
        if obstacle is not None and obstacle.outcome is not None:
            h = float(r.clearance.min())
            if obstacle.outcome == "clear":
                out.append(at_least("min_clearance", h, obstacle.min_clearance,
                                    note="of the link rods [m], over the run", unit="m"))
            else:
                out.append(below("min_clearance", h, 0.0, kind="design",
                                 note="[m] negative: the rods cross the obstacle, and it is "
                                 "reported", unit="m"))
        if task.max_tracking_error is not None:
            out.append(not_above("max_tracking_error", float(r.tracking_error.max()),
                                 task.max_tracking_error, note="max ||p_d(t) - p(t)|| [m]", unit="m"))
        if np.isfinite(r.range_margin):
            out.append(at_least("joint_range", r.range_margin, 0.0,
                                note="[rad | m] closest approach to a joint limit "
                                "(q2 in [0, l2]); negative: outside", unit="rad | m"))
        return out

    def answer_values(self, traj: Trajectory) -> dict[str, Any]:
        """What the law did, for the user's answers of a law of its own design."""
        return {"qdot_r": traj.command[0].copy()}

    def metrics(self, traj: Trajectory) -> dict[str, Any]:
        """Named numbers of the run."""
        r = self.summarize(traj)
        sig = traj.signals
        m: dict[str, Any] = {
            "max_tracking_error": float(r.tracking_error.max()),
            "final_tracking_error": float(r.tracking_error[-1]),
            "kinetic_energy_integral": _integral(traj.t, r.kinetic_energy),
            "max_abs_tau": np.abs(traj.ctrl).max(axis=0).tolist(),
            "qdot_r_0": traj.command[0].tolist(),
        }
        if "damped" in sig:
            m["damped_solves"] = int(sig["damped"].sum())
        limits = self.params.tau_max
        if limits is not None:
            m["saturated_steps"] = int((np.abs(traj.ctrl) > np.array(limits)).any(axis=1).sum())
        if self.obstacle is not None:
            k = int(np.argmin(r.clearance))
            m["min_clearance"] = float(r.clearance[k])
            m["min_clearance_time"] = float(traj.t[k])
            m["min_clearance_link"] = int(r.closest_link[k]) + 1
            m["collided"] = int(r.clearance[k] <= 0.0)
        if "fd_fallback" in sig:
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


# The unweighted pseudoinverse: a law that meets the task but not the least energy.
_PLAIN_PINV = Term("J_pinv_pdot", "J# pdot",
                   mistake="the unweighted pseudoinverse J# in place of the inertia-weighted J_M#",
                   replaces="JM_pinv_pdot")
# Law [i], eq. (2), and law [ii], eq. (6), term by term as printed (E3: no 1/2 in grad H).
REFERENCE_I = Reference("(2)", (Term("JM_pinv_pdot", "J_M# pdot"), _PLAIN_PINV))
REFERENCE_II = Reference("(6)", (
    Term("JM_pinv_pdot", "J_M# pdot"),
    Term("nullspace_grad_H", "alpha (I - J_M# J) grad H_obs"),
    _PLAIN_PINV,
))


EXERCISE = Exercise(
    name="ex1",
    title="kinetic-energy-minimizing velocity command, with a null-space obstacle term",
    controllers={
        "min_energy_velocity": ControllerType(
            MinEnergyVelocityConfig, "controllers.min_energy_velocity:MinEnergyVelocity"),
        "min_energy_velocity_avoid": ControllerType(
            MinEnergyVelocityAvoidConfig, "controllers.obstacle_avoidance:ObstacleAvoidance"),
    },
    experiment=Experiment,
    sections={"task": Task | None, "obstacle": Obstacle | None},
    variants="sim.exercises.ex1.variants:draw",
    answers="sim.exercises.ex1.answers:ANSWERS",
    environments={"testbed/RPRVelocity-v0": Environment(
        "sim.exercises.ex1.env:RPRVelocityEnv", "sim.exercises.ex1.vector_env:RPRVelocityVectorEnv")},
    batched="sim.exercises.ex1.batched",
    diagnosis={"min_energy_velocity": REFERENCE_I, "min_energy_velocity_avoid": REFERENCE_II},
)
