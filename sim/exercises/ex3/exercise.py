"""Exercise 3 around the loop: the PR on segment AB under the constrained law (25).

The initial state comes from A by the inverse kinematics (q2 = +arccos(x_A / L), at
rest, guide at s = 0), not from the YAML: changing A, B or L is enough. A scenario
that sets ``initial.q`` (or a non-zero ``initial.qdot``) for this controller is refused.

The law under test (the exam's controllers.constrained_inverse_dynamics, or a user's
through sim.law) returns (f1, tau2). Every check reads MuJoCo's recorded run; where the
exam's law uses a closed form (F, vdot_d of sim.analytic.pr_segment), the check's side
is built another way: from MuJoCo's own Jacobian, inertia and gravity at q0, with the
path direction dq/ds = J^-1 u of the site's kinematics (u the unit vector A -> B).

Model checks (the exam's closed forms of the robot vs MuJoCo):

- ``q_0``: inverse kinematics at A vs a Newton solve of MuJoCo's own kinematics
  (mj_kinematics, mj_jacSite) for site ee at A, from q2 = pi/2.
- ``M_q0``, ``g_q0``: M(q0), g(q0) vs mj_fullM and mj_rne at zero velocity (E10).
- ``F_q0``: F(q0) vs the direction MuJoCo's constrained robot moves in at the start,
  qdot / (D qdot) at t = 10 ms. With ``formulas: printed`` the analytic side is the
  printed F(q0) (E11).

Requirements (any correct law): rest-to-rest from A to B in T, on the line, with no
force on it.

- ``lambda_max``: the max |normal force| at P over the run (connect rows of efc_force,
  projected on the line's normal) at most 10 mN.
- ``line_violation_max``: the max distance of P from the line, at most 0.1 mm.
- ``p_T``: B vs P at t = T; ``qdot_T``: 0 vs qdot at T.
- ``Delta``: |p_B - p_A| vs the length of the path P travelled in [0, T] (no overshoot).

Design (the exam's cubic timing law and (26)):

- ``sddot_0``: P's planned acceleration along AB at t = 0 (6 Delta / T^2 for
  path_cubic; qddot2_d(0) / (dq2/ds) for q2_cubic) vs u . J(q0) qacc(0).
- ``vdot_d_0``: vdot_d(0) = (y_A - y_B) (dq2/ds) sddot_d(0) (E13) vs D qacc(0); printed:
  sddot_d(0).
- ``tau_0``: (26), tau(0) = M(q0) qddot_d(0) + g(q0) with qddot_d(0) = (dq/ds) sddot_d(0)
  (E14), vs the command of the first step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import mujoco
import numpy as np

from sim.actuation import Torque
from sim.analytic.pr_segment import TIMING_LAWS, PRSegment
from sim.checks import Check, compare, not_above
from sim.curves import Curve, constant
from sim.diagnosis import Reference, Term, diagnosis_rows, law_command
from sim.errors import ScenarioError, SimulationError
from sim.exercises import ControllerType, Environment, Exercise
from sim.exercises.common import law_under_test, make_setup
from sim.loop import Trajectory
from sim.params import Positive
from sim.schema import ControllerConfig

if TYPE_CHECKING:
    from sim.model import Robot
    from sim.scenario import Scenario

# --- Scenario sections of this exercise ---------------------------------------


class ConstrainedInverseDynamicsConfig(ControllerConfig):
    """Exercise 3: constrained inverse dynamics (25) with zero constraint force."""

    type: Literal["constrained_inverse_dynamics"]
    T: Positive = 2.0  # [s] motion time from A to B
    timing: Literal["path_cubic", "q2_cubic"] = "path_cubic"
    formulas: Literal["corrected", "printed"] = "corrected"  # printed: F(q0), vdot_d as printed


# --- The normal force from MuJoCo's constraint forces (the envs and sim.batched) ---


class LambdaWeights(NamedTuple):
    """lambda = w_q1 qfrc_constraint[q1] + w_s qfrc_constraint[s] (see lambda_weights).

    Attributes:
        q1: dof of the carriage's slider q1.
        s: dof of the guide's slider s.
        w_q1: weight of qfrc_constraint[q1] [1].
        w_s: weight of qfrc_constraint[s] [1].
    """

    q1: int
    s: int
    w_q1: float
    w_s: float


def lambda_weights(model: mujoco.MjModel, site: int, normal: tuple[float, float],
                   q1: int, *, data: mujoco.MjData | None = None) -> LambdaWeights:
    """The normal force lambda as two columns of qfrc_constraint, for the PR on AB.

    qfrc_constraint = J^T f over the constraint rows. Where the connect equality (force
    f on P, world frame, in the plane) is the only constraint on the carriage's slider
    q1 and the guide's slider s, their columns are constant: q1 moves P along a fixed
    axis a and s moves the guide's point along AB (u), so qfrc[q1] = a . f and
    qfrc[s] = -u . f; f follows, and lambda = n . f = w . qfrc[[q1, s]].

    Args:
        model: the pr_segment model (one site-to-site connect equality, 3 dofs).
        site: the end-effector site P (site1 of the equality).
        normal: (2,) unit normal n of AB, (x, y) of the exam (the world's x, z).
        q1: dof of the carriage's slider.
        data: an MjData of the model's sizes to work in (reset here), e.g. one shared by
            the episodes of a batch; None for a new one.

    Raises:
        ValueError: another constraint can act on q1 or s (a joint limit, friction
            loss, a contact, a tendon), or the model is not the PR on AB.
    """
    m = model
    if m.neq != 1 or m.nv != 3 or m.eq_objtype[0] != mujoco.mjtObj.mjOBJ_SITE:
        raise ValueError("expected the model's one site-to-site connect equality and 3 dofs")
    off = int(m.opt.disableflags)
    dsbl = mujoco.mjtDisableBit
    if off & (dsbl.mjDSBL_CONSTRAINT | dsbl.mjDSBL_EQUALITY):
        raise ValueError("expected the equality constraint enabled")
    guide = int(m.eq_obj2id[0])
    # The guide's slider: the dof that moves the guide's site.
    if data is None:
        data = mujoco.MjData(m)
    else:
        mujoco.mj_resetData(m, data)
    mujoco.mj_forward(m, data)
    jac_ee, jac_guide = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, data, jac_ee, None, site)
    mujoco.mj_jacSite(m, data, jac_guide, None, guide)
    moving = [j for j in range(m.nv) if abs(jac_guide[:, j]).max() > 0]
    if len(moving) != 1 or moving[0] == q1 or abs(jac_ee[:, moving[0]]).max() > 0 \
            or abs(jac_guide[:, q1]).max() > 0:
        raise ValueError("expected q1 and the guide's slider s on separate chains")
    s = moving[0]
    for dof in (q1, s):
        jnt = int(m.dof_jntid[dof])
        if m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_SLIDE:
            raise ValueError(f"expected dof {dof} to be a slider")
        if m.jnt_limited[jnt] and not off & dsbl.mjDSBL_LIMIT:
            raise ValueError(f"a limit acts on dof {dof}")
        if m.dof_frictionloss[dof] > 0 and not off & dsbl.mjDSBL_FRICTIONLOSS:
            raise ValueError(f"friction loss acts on dof {dof}")
    contype, conaffinity = m.geom_contype, m.geom_conaffinity
    can_touch = m.npair > 0 or bool((contype[:, None] & conaffinity[None, :]).any())
    if can_touch and not off & dsbl.mjDSBL_CONTACT:
        raise ValueError("a contact may act on the robot")
    if m.ntendon or m.nflex:
        raise ValueError("expected no tendon and no flex")
    a = jac_ee[[0, 2], q1]  # (x, z) of q1's axis
    u = jac_guide[[0, 2], s]  # (x, z) of s's axis
    A = np.array([a, -u])  # qfrc[[q1, s]] = A f
    if abs(np.linalg.det(A)) < 1e-9:
        raise ValueError("expected AB not parallel to q1's axis")
    w = np.linalg.solve(A.T, np.array(normal))  # lambda = n . A^-1 qfrc = w . qfrc[[q1, s]]
    return LambdaWeights(q1, s, float(w[0]), float(w[1]))


# --- The experiment -----------------------------------------------------------

# Tolerances, from the measured error budget in mjcf/pr_segment.xml.
TOL_EXACT = 1e-9  # closed form vs MuJoCo's own M, g, kinematics
TOL_TAU = 1e-6  # [N, N m] a law on the closed forms vs (26) on MuJoCo's M, g, J: rounding, 1e-12
# Relative, on first-step accelerations: the guide's inertia (0.3 g, dragged along AB by
# P) takes m_guide / m_path of P's acceleration along the line, 2e-5 at the exam's data;
# 1e-3 holds while the robot's inertia along the path m_path exceeds 0.3 kg.
TOL_FIRST_STEP = 1e-3
TOL_FORCE = 0.01  # [N] max |normal force| under lambda_d = 0 (issue 5)
TOL_LINE = 1e-4  # [m] max distance of P from the line (issue 5)
TOL_P_T = 1e-3  # [m] P at B at T (issue 5); Euler's O(h) drift of the open-loop law
TOL_QDOT_T = 1e-3  # [m/s, rad/s] at rest at T (same drift)
TOL_DELTA = 1e-3  # [m] path length travelled (same drift)
# When F_q0 reads the direction of motion [s]: the constraint has settled (mjcf budget).
_T_F = 0.01
# Distances below this make the line parametrization (18) degenerate [m].
_MIN_SIDE = 1e-9


def _world_xz(v: np.ndarray) -> tuple[float, float]:
    """Exam (x, y) of a world vector (x, y, z): the model lives in the x-z plane."""
    return float(v[0]), float(v[2])


class NormalForce:
    """Probe: the force the line exerts on P along its unit normal [N].

    The connect equality ``on_segment`` holds site ee (on link 2) at the guide; its 3
    rows of efc_force are the world-frame force on ee's body. Only the normal component
    is the exam's lambda: the tangential one drags the guide along.
    """

    name = "normal_force"
    shape: tuple[int, ...] = (1,)  # the loop hands a probe a row view; () would be a copy

    def __init__(self, model: mujoco.MjModel, robot: PRSegment, *, equality: str = "on_segment"):
        self._eq = model.equality(equality).id
        nx, ny = robot.normal
        self._n = (float(nx), float(ny))

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> None:
        """Write n . f_connect of the step just taken.

        Raises:
            SimulationError: the equality has no constraint row (disabled): there is no
                force to read, and 0 would pass for none.
        """
        i = self._row(data)
        if i < 0:
            step = int(round(data.time / model.opt.timestep)) - 1
            raise SimulationError(
                f"probe {self.name}: the equality {model.equality(self._eq).name!r} has no "
                f"constraint row (disabled?), so the force on P cannot be read",
                step=max(step, 0), time=max(step, 0) * model.opt.timestep)
        force = data.efc_force
        out[0] = self._n[0] * force[i] + self._n[1] * force[i + 2]

    def _row(self, data: mujoco.MjData) -> int:
        """First efc row of the equality, or -1 (equalities come first: usually row 0)."""
        eq = mujoco.mjtConstraint.mjCNSTR_EQUALITY
        types, ids = data.efc_type, data.efc_id
        if data.nefc >= 3 and types[0] == eq and ids[0] == self._eq:
            return 0
        for i in range(data.nefc):
            if types[i] == eq and ids[i] == self._eq:
                return i
        return -1


class EndEffector:
    """Probe: P in exam coordinates (x, y) [m], of the state the step started from."""

    name = "p"
    shape: tuple[int, ...] = (2,)

    def __init__(self, model: mujoco.MjModel, *, site: str = "ee"):
        self._site = model.site(site).id

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> None:
        """Write (x, z) of site ee."""
        p = data.site_xpos[self._site]
        out[0] = p[0]
        out[1] = p[2]


class LineViolation:
    """Probe: signed distance of P from the line AB, along its unit normal [m]."""

    name = "line_violation"
    shape: tuple[int, ...] = (1,)  # the loop hands a probe a row view; () would be a copy

    def __init__(self, model: mujoco.MjModel, robot: PRSegment, *, site: str = "ee"):
        self._site = model.site(site).id
        nx, ny = robot.normal
        self._n = (float(nx), float(ny))
        self._b = (float(robot.B[0]), float(robot.B[1]))

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> None:
        """Write n . (p - p_B)."""
        p = data.site_xpos[self._site]
        out[0] = self._n[0] * (p[0] - self._b[0]) + self._n[1] * (p[2] - self._b[1])


def check_segment(robot: PRSegment, *, source: str) -> None:
    """Refuse a segment that (18) cannot parametrize or that leaves the robot's reach.

    Raises:
        ScenarioError: x_A = x_B or y_A = y_B, or |x| >= L at A or B (x is linear on AB,
            so its extremes are the end points).
    """
    if abs(robot.dx) <= _MIN_SIDE:
        raise ScenarioError(
            f"expected x_A != x_B: the line parametrization (18) divides by x_A - x_B, got a "
            f"vertical segment (x_A = {robot.A[0]:g}, x_B = {robot.B[0]:g})",
            source=source, key="params.B")
    if abs(robot.dy) <= _MIN_SIDE:
        raise ScenarioError(
            f"expected y_A != y_B: the line parametrization (18) and D = (0, y_A - y_B) divide "
            f"by y_A - y_B, got a horizontal segment (y_A = {robot.A[1]:g}, y_B = {robot.B[1]:g})",
            source=source, key="params.B")
    for name, point in (("A", robot.A), ("B", robot.B)):
        if abs(point[0]) >= robot.L:
            raise ScenarioError(
                f"expected |x_{name}| < L = {robot.L:g}: P cannot follow the segment there "
                f"(p = (L cos q2, q1 + L sin q2)), got x_{name} = {point[0]:g}",
                source=source, key=f"params.{name}")


# Every caller passes the dofs, and Newton converges long before 50 iterations: mutated
# defaults are equivalent.
def mujoco_ik(model: mujoco.MjModel, target: np.ndarray, *,
              q1_dof: int = 0,  # pragma: no mutate
              q2_dof: int = 1, site: str = "ee", iterations: int = 50,  # pragma: no mutate
              ) -> np.ndarray:
    """Newton on MuJoCo's kinematics: (q1, q2) with site ee at ``target`` (exam x, y).

    Starts from q2 = pi/2, the middle of the branch q2 in (0, pi), and keeps q2 inside it.
    """
    d = mujoco.MjData(model)
    sid = model.site(site).id
    jacp = np.zeros((3, model.nv))
    # Any start in (0, pi) finds the one root there (cos is one-to-one): pi / 3 is the same.
    q = np.array([target[1], math.pi / 2])  # pragma: no mutate
    for _ in range(iterations):
        d.qpos[q1_dof], d.qpos[q2_dof] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        p = d.site_xpos[sid]
        err = np.array([target[0] - p[0], target[1] - p[2]])
        if np.abs(err).max() < 1e-15:
            break
        mujoco.mj_jacSite(model, d, jacp, None, sid)
        J = jacp[[0, 2]][:, [q1_dof, q2_dof]]  # (2, 2)
        q = q + np.linalg.solve(J, err)
        q[1] = min(max(q[1], 1e-9), math.pi - 1e-9)
    return q


class Experiment:
    """Exercise 3: rest-to-rest from A to B with zero contact force, law (25)."""

    def __init__(self, scenario: Scenario, robot: Robot, *, law: Any = None):
        cfg = scenario.config_as(ConstrainedInverseDynamicsConfig)
        src = scenario.source
        if robot.name != "pr_segment":
            raise ScenarioError(f"expected model pr_segment for {cfg.type}, got {robot.name}",
                                source=src, key="model")
        if scenario.initial.q is not None:
            raise ScenarioError(
                "expected no initial.q: this controller starts at A by the inverse kinematics "
                f"(q2 = +arccos(x_A / L)), got {list(scenario.initial.q)}",
                source=src, key="initial.q")
        if scenario.initial.qdot is not None and any(scenario.initial.qdot):
            raise ScenarioError(
                f"expected the robot at rest at A (a rest-to-rest motion), got "
                f"{list(scenario.initial.qdot)}", source=src, key="initial.qdot")
        if cfg.formulas == "printed" and cfg.timing != "path_cubic":
            raise ScenarioError(
                f"expected timing path_cubic with formulas printed (the printed law has "
                f"vdot_d = sddot_d), got {cfg.timing}", source=src, key="controller.timing")
        self.model = PRSegment.from_params(robot.params)
        check_segment(self.model, source=src)
        self.T = float(cfg.T)  # [s]
        self.duration = float(scenario.duration)  # [s]
        h = float(scenario.timestep)
        self.i_T = int(round(self.T / h))
        if abs(self.i_T * h - self.T) > 1e-9 * max(1.0, self.T):
            raise ScenarioError(f"expected T a whole number of timesteps ({h:g} s), got "
                                f"{self.T:g} s", source=src, key="controller.T")
        if self.i_T > int(round(self.duration / h)):
            raise ScenarioError(f"expected a duration of at least T = {self.T:g} s, to see P "
                                f"at B, got {self.duration:g} s", source=src, key="duration")
        self.scenario = scenario
        self.robot = robot
        self.timing = cfg.timing
        self.printed = cfg.formulas == "printed"
        m = robot.model
        self._q1 = int(m.joint("q1").qposadr[0])
        self._q2 = int(m.joint("q2").qposadr[0])
        self._v1 = int(m.joint("q1").dofadr[0])
        self._v2 = int(m.joint("q2").dofadr[0])
        self.q_start = self.model.ik(np.asarray(self.model.A))  # (2,) [m, rad]
        self.q0 = np.zeros(m.nq)  # guide at s = 0, i.e. at A
        self.q0[self._q1], self.q0[self._q2] = self.q_start
        self.qdot0 = np.zeros(m.nv)
        self.setup = make_setup(scenario, robot, self.q_start, np.zeros(2))
        self.law, self.law_name = law_under_test(scenario, robot, law, self.setup)
        self.controller = Torque(m, self.law)
        self.probes = [NormalForce(m, self.model), EndEffector(m), LineViolation(m, self.model)]
        self._start = self._path_start()

    # --- closed forms, built apart from the law's ------------------------------------

    def _path_start(self) -> dict[str, Any]:
        """MuJoCo at q0, at rest: M, g, the site Jacobian, and dq/ds along AB.

        dq/ds = J^-1 u, with J the (x, y) rows of mj_jacSite on (q1, q2) and u the unit
        vector from A to B: the joint velocity that moves P along the line at unit speed.
        """
        m = self.robot.model
        d = mujoco.MjData(m)
        d.qpos[:] = self.q0
        mujoco.mj_forward(m, d)
        idx = [self._v1, self._v2]
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        gravity = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, gravity)  # qvel = 0: g(q0) (+ 0 on the guide, gravcomp'd)
        A, B = np.asarray(self.model.A, float), np.asarray(self.model.B, float)
        delta = float(np.linalg.norm(B - A))
        J = jacp[[0, 2]][:, idx]  # (2, 2)
        if not (np.isfinite(J).all() and abs(np.linalg.det(J)) > 1e-12 * max(1.0, self.model.L)):
            # L sin q2 = 0 never holds on the branch at A; what is left is a model MuJoCo
            # cannot resolve (a centre of mass at 1e300 m cancels P's own motion).
            raise ScenarioError(f"expected parameters MuJoCo can resolve: its Jacobian of P at "
                                f"A is singular, {J.tolist()}", source=self.scenario.source,
                                key="params")
        dq_ds = np.linalg.solve(J, (B - A) / delta)  # (2,) [m/m, rad/m]
        return {"M": M[np.ix_(idx, idx)], "g": gravity[idx], "J": J, "dq_ds": dq_ds,
                "delta": delta}

    def path_acceleration_0(self) -> float:
        """P's planned acceleration along AB at t = 0 [m/s^2]: the timing law's.

        path_cubic: s_d = Delta (3 r^2 - 2 r^3), r = t / T, so sddot_d(0) = 6 Delta / T^2.
        q2_cubic: qddot2_d(0) = 6 (q2_B - q2_A) / T^2 (q2 at A and B by Newton on MuJoCo's
        kinematics), and sddot = qddot2 / (dq2/ds) at rest.
        """
        st = self._start
        if self.timing == "path_cubic":
            return 6.0 * st["delta"] / self.T**2
        m = self.robot.model
        q2a = mujoco_ik(m, np.asarray(self.model.A), q1_dof=self._q1, q2_dof=self._q2)[1]
        q2b = mujoco_ik(m, np.asarray(self.model.B), q1_dof=self._q1, q2_dof=self._q2)[1]
        return 6.0 * (q2b - q2a) / self.T**2 / st["dq_ds"][1]

    def qddot_d_0(self) -> np.ndarray:
        """The joint acceleration of the planned motion at t = 0 (2,): (dq/ds) sddot_d(0)."""
        return self._start["dq_ds"] * self.path_acceleration_0()

    def vdot_d_0(self) -> float:
        """vdot_d(0) = D qddot_d(0) (E13); the printed law's is sddot_d(0)."""
        if self.printed:
            return self.path_acceleration_0()
        return float(self.model.dy * self.qddot_d_0()[1])

    def F_q0(self) -> np.ndarray:
        """F(q0) of eq. (22): corrected, or with the printed sign (E11)."""
        q0 = self.q_start
        return self.model.F_as_printed(q0) if self.printed else self.model.F(q0)

    def tau_0(self) -> np.ndarray:
        """(26): tau(0) = M(q0) qddot_d(0) + g(q0) on MuJoCo's M and g (E14)."""
        st = self._start
        return st["M"] @ self.qddot_d_0() + st["g"]

    # --- measurements ---------------------------------------------------------------

    def measured(self, traj: Trajectory) -> dict[str, Any]:
        """MuJoCo's side of every check (and of the metrics)."""
        m = self.robot.model
        d = mujoco.MjData(m)
        st = self._start
        idx = [self._v1, self._v2]
        qacc0 = traj.qacc[0]
        u = self.model.direction
        a_p = st["J"] @ qacc0[idx]  # P's acceleration at rest [m/s^2]
        vdot0 = self.model.dy * qacc0[self._v2]
        iT = self.i_T
        d.qpos[:] = traj.q[iT]
        mujoco.mj_kinematics(m, d)
        p_T = np.array(_world_xz(d.site_xpos[m.site("ee").id]))
        path = traj.signals["p"][:iT]
        travelled = np.vstack([path, p_T])
        return {
            "q_0": mujoco_ik(m, np.asarray(self.model.A), q1_dof=self._q1, q2_dof=self._q2),
            "Delta": float(np.linalg.norm(np.diff(travelled, axis=0), axis=1).sum()),
            "sddot_0": float(u @ a_p),
            "M_q0": st["M"],
            "g_q0": st["g"],
            "F_q0": self._motion_direction(traj),
            "vdot_d_0": float(vdot0),
            "tau_0": traj.command[0].copy(),
            "lambda_max": float(np.abs(traj.signals["normal_force"]).max()),
            "p_T": p_T,
            "qdot_T": traj.qdot[iT][idx],
            "line_violation_max": float(np.abs(traj.signals["line_violation"]).max()),
        }

    def _motion_direction(self, traj: Trajectory) -> np.ndarray:
        """The F that MuJoCo's constrained robot moves along, qdot / (D qdot) at _T_F (2,).

        After the constraint's start-up (a step in the force demand is met only after a
        few time constants) the velocity is tangent to the line, qdot = F(q) v; by
        _T_F the configuration has moved by O(qddot _T_F^2) from q0, 6e-5 in F at the
        exam's data.
        """
        i = min(int(round(_T_F / traj.timestep)), traj.n_steps)
        qdot = traj.qdot[i]
        v = self.model.dy * qdot[self._v2]
        return np.array([qdot[self._v1], qdot[self._v2]]) / v if v else np.full(2, np.nan)

    # --- checks ---------------------------------------------------------------------

    def checks(self, traj: Trajectory) -> list[Check]:
        """The exercise's checks of a run."""
        s = self.measured(traj)
        r = self.model
        p = self.printed
        def rel(x: Any) -> float:
            return TOL_FIRST_STEP * max(1.0, float(np.abs(x).max()))

        return [
            compare("q_0", self.q_start, s["q_0"], TOL_EXACT, kind="model",
                    note="IK at A, q2 = +arccos(x_A / L), vs Newton on MuJoCo's kinematics", unit="m, rad"),
            compare("M_q0", r.inertia(self.q_start), s["M_q0"], TOL_EXACT, kind="model",
                    note="mj_fullM", unit="kg, kg m, kg m^2"),
            compare("g_q0", r.gravity(self.q_start), s["g_q0"], TOL_EXACT, kind="model",
                    note="mj_rne at zero velocity (E10)", unit="N, N m"),
            compare("F_q0", self.F_q0(), s["F_q0"], rel(self.F_q0()), kind="model",
                    note=("printed F(q0) sign, E11: " if p else "")
                    + f"vs qdot / (D qdot) of the constrained robot at t = {_T_F * 1e3:g} ms",
                    unit="1, rad/m"),
            not_above("lambda_max", s["lambda_max"], TOL_FORCE,
                      note="max |normal force at P| [N] over the run"
                      + (" (printed F pushes P off the line, E11)" if p else ""), unit="N"),
            not_above("line_violation_max", s["line_violation_max"], TOL_LINE,
                      note="max distance of P from the line [m]", unit="m"),
            compare("p_T", np.asarray(r.B), s["p_T"], TOL_P_T,
                    note="P at t = T" + (" (printed vdot_d overshoots B, E13)" if p else ""), unit="m"),
            compare("qdot_T", np.zeros(2), s["qdot_T"], TOL_QDOT_T, note="at rest at T", unit="m/s, rad/s"),
            compare("Delta", self._start["delta"], s["Delta"], TOL_DELTA,
                    note="|AB| vs the path length travelled by P in [0, T]", unit="m"),
            compare("sddot_0", self.path_acceleration_0(), s["sddot_0"],
                    rel(self.path_acceleration_0()), kind="design",
                    note=f"the {self.timing} timing law: P's acceleration along AB in the "
                    "first step", unit="m/s^2"),
            compare("vdot_d_0", self.vdot_d_0(), s["vdot_d_0"], rel(self.vdot_d_0()),
                    kind="design", note=("printed vdot_d = sddot_d, E13: " if p else
                                         "v = D qdot, E13: ") + "vs D qacc(0)", unit="m/s^2"),
            compare("tau_0", self.tau_0(), s["tau_0"], TOL_TAU, kind="design",
                    note="(26), E14: vs the first command" + (" of the printed law" if p else ""),
                    unit="N, N m"),
        ]

    def terms(self, traj: Trajectory, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The terms of (25) (REFERENCE) at the recorded states ``rows``, (len(rows), 2) each.

        The corrected closed forms of sim.analytic.pr_segment (E10-E13) at (q1, q2) and
        their velocities, the scenario's timing law at the state's time; whatever the
        scenario's ``formulas``, the reference is the corrected law.
        """
        r = self.model
        plan = TIMING_LAWS[self.timing](r, self.T)
        q = traj.q[rows][:, [self._q1, self._q2]]
        qdot = traj.qdot[rows][:, [self._v1, self._v2]]
        t = traj.t[rows] - traj.t[0]
        g_k = r.grad_k
        out = {k: np.empty((len(rows), 2)) for k in
               ("MF_vdot_d", "c", "g", "ME_Adot_qdot", "MF_printed_vdot_d", "M_F_sddot_d",
                "MF_printed_sddot_d", "AT_lambda")}
        for j, (qj, wj, tj) in enumerate(zip(q, qdot, t, strict=True)):
            M = r.inertia(qj)
            vdot = plan.vdot_d(float(tj))
            out["MF_vdot_d"][j] = M @ r.F(qj) * vdot
            out["c"][j] = r.coriolis(qj, wj)
            out["g"][j] = r.gravity(qj)
            out["ME_Adot_qdot"][j] = -(M @ r.E) * float(r.A_dot(qj, wj) @ wj)
            out["MF_printed_vdot_d"][j] = M @ r.F_as_printed(qj) * vdot
            sddot = plan.sddot(float(tj))
            out["M_F_sddot_d"][j] = M @ r.F(qj) * sddot
            out["MF_printed_sddot_d"][j] = M @ r.F_as_printed(qj) * sddot
            # A^T lambda of a 1 N push along the line's normal n = grad_k / |grad_k|:
            # A^T = J^T grad_k, so this is J^T n (sim.analytic's normal_force).
            out["AT_lambda"][j] = r.A_of(qj) / math.hypot(g_k[0], g_k[1])
        return out

    def reference_curves(self, traj: Trajectory) -> list[Curve]:
        """What the report draws beside the recorded series (sim.curves).

        lambda = 0 and the line (distance 0), each with its check's band; the plan p_d(t)
        and q_d(t) (the timing law on AB, then at rest at B); (25) at the recorded states.
        """
        r = self.model
        plan = TIMING_LAWS[self.timing](r, self.T)
        t0, t1 = float(traj.t[0]), float(traj.t[-1])
        t = np.linspace(t0, t1, 400)
        s = np.array([plan.s(float(tk - t0))[0] for tk in t])
        p_d = np.asarray(r.A) + np.outer(s, r.direction)
        q_d = np.full((len(t), self.robot.model.nq), np.nan)
        for k, tk in enumerate(t):
            q_d[k, [self._q1, self._q2]] = r.q_on_line(plan.q2(float(tk - t0))[0])
        rows = diagnosis_rows(traj, self.scenario.steps_per_control)
        law = law_command(REFERENCE, self.terms(traj, rows))
        return [
            constant("normal_force", "lambda = 0 (lambda_d of (25))", t0, t1, 0.0,
                     band=TOL_FORCE, check="lambda_max"),
            constant("line_violation", "on the line AB", t0, t1, 0.0, band=TOL_LINE,
                     check="line_violation_max"),
            Curve("p", f"p_d(t), the {self.timing} plan from A to B", t, p_d),
            Curve("q", f"q_d(t), the {self.timing} plan on AB", t, q_d),
            Curve("command", "(25) at the recorded states", traj.t[rows], law),
        ]

    def answer_values(self, traj: Trajectory) -> dict[str, Any]:
        """What the law did, for the answers of a law of its own design.

        Its first command, and D qacc of the first step.
        """
        return {"tau_0": traj.command[0].copy(),
                "vdot_d_0": float(self.model.dy * traj.qacc[0][self._v2])}

    def metrics(self, traj: Trajectory) -> dict[str, Any]:
        """Named numbers of the run."""
        s = self.measured(traj)
        return {
            "T": self.T,
            "tau_0": s["tau_0"].tolist(),
            "vdot_d_0": s["vdot_d_0"],
            "lambda_max": s["lambda_max"],
            "line_violation_max": s["line_violation_max"],
            "p_T_error": float(np.linalg.norm(s["p_T"] - np.asarray(self.model.B))),
            "max_abs_tau": float(np.abs(traj.ctrl).max()),
        }


# Law (25) with lambda_d = 0, term by term as printed, and the mistakes the errata name.
REFERENCE = Reference("(25)", (
    Term("MF_vdot_d", "M F vdot_d"),
    Term("c", "c(q, qdot)"),
    Term("g", "g(q)"),
    Term("ME_Adot_qdot", "-M E Adot qdot"),
    Term("MF_printed_vdot_d", "M F_printed vdot_d",
         mistake="F with the printed sign, F(q0) = (4.27, 1) (E11), in place of F",
         replaces="MF_vdot_d"),
    Term("M_F_sddot_d", "M F sddot_d",
         mistake="vdot_d = sddot_d, the path acceleration as printed (E13), in place of "
                 "vdot_d = (y_A - y_B) qddot2_d", replaces="MF_vdot_d"),
    Term("MF_printed_sddot_d", "M F_printed sddot_d",
         mistake="the law (25) as printed: F with the printed sign (E11) and vdot_d = sddot_d "
                 "(E13)", replaces="MF_vdot_d"),
    Term("AT_lambda", "A^T lambda_d (1 N along the line's normal n)",
         mistake="a push on the line, lambda_d != 0 (the coefficient is its force along n, "
                 "in N)"),
))


EXERCISE = Exercise(
    name="ex3",
    title="constrained inverse dynamics with zero constraint force on segment AB",
    controllers={"constrained_inverse_dynamics": ControllerType(
        ConstrainedInverseDynamicsConfig,
        "controllers.constrained_inverse_dynamics:ConstrainedInverseDynamics")},
    experiment=Experiment,
    variants="sim.exercises.ex3.variants:draw",
    answers="sim.exercises.ex3.answers:ANSWERS",
    environments={"testbed/PRSegment-v0": Environment(
        "sim.exercises.ex3.env:PRSegmentEnv", "sim.exercises.ex3.vector_env:PRSegmentVectorEnv")},
    batched="sim.exercises.ex3.batched",
    diagnosis={"constrained_inverse_dynamics": REFERENCE},
)
