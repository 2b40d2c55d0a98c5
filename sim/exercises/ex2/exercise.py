"""Exercise 2 around the loop: the state-to-rest law, its time scaling and its checks.

The law under test (the exam's controllers.stop_to_rest, or a user's through sim.law)
returns one torque per motor. The checks read MuJoCo's recorded run and the closed forms
of sim.analytic.cubic_rest_plan (errata E5-E9 applied; ``formulas: printed`` compares with
the printed (13)-(16) instead), which the exam's law does not call.

Requirements (any correct law; T is the motion time the scenario asks for, T' = k T
with ``scale_time``):

- ``qdot_T``: 0 vs the simulated qdot(T): at rest in exactly T.
- ``rest_drift``: max |q(t) - q(T)| for t in [T, duration]: it stays there.
- ``coordinated``: max over the run of the distance of q(t) - q0 from the line along
  qdot0: one time profile for every joint (the exam's "coordinated joint motion").
- ``tau_jump``: the largest change of the command between two control steps, at most 1 %
  of the largest |tau| of the run: tau continuous in time.
- with ``scale_time``, ``peak_accel_ratio``: 1 vs the measured peak of max_i
  |qddot_i(t)| / A_max_i: the bounds hold, and k is the least that makes them hold.

Design (the exam's cubic plan (12)-(16)):

- ``q_f``: q0 + T qdot0 / 3 vs the simulated q(T).
- ``qddot_0``: -2 qdot0 / T vs the acceleration MuJoCo computed in the first step.
- with ``A_max`` and no scaling, ``k``: 2 |qdot0_i*| / (A_max_i* T) vs the measured peak
  ratio (the replanned peak falls as 1/k, so the two agree); with ``scale_time``,
  ``peak_joint``: i* vs the joint where the peak is reached.
- printed only, ``plan_qdot_0``: the printed plan's qdot_d(0) = qdot0 / T vs the robot's
  qdot(0) (E5).

The per-run quantities the checks need are a small ``Summary``, which the batched sweep
computes without storing trajectories, so both paths share these checks.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import mujoco
import numpy as np

from sim.actuation import Torque
from sim.analytic import cubic_rest_plan as ex2
from sim.checks import Check, compare, not_above
from sim.curves import Curve
from sim.diagnosis import Reference, Term, diagnosis_rows, law_command, rigid_body_terms
from sim.errors import ScenarioError
from sim.exercises import ControllerType, Environment, Exercise
from sim.exercises.common import check_in_range, initial_state, law_under_test, make_setup
from sim.loop import Trajectory
from sim.params import Positive, PosVecN
from sim.schema import ControllerConfig

if TYPE_CHECKING:
    from sim.model import Robot
    from sim.scenario import Scenario

# --- Scenario sections of this exercise ---------------------------------------


class StopToRestConfig(ControllerConfig):
    """Exercise 2: tau = M u + c + g with the cubic state-to-rest plan, eq. (10)-(15)."""

    type: Literal["stop_to_rest"]
    T: Positive  # [s] motion time
    A_max: PosVecN | None = None  # [rad/s^2] per-joint acceleration bounds
    scale_time: bool = False  # apply the minimum uniform time scaling k before running
    formulas: Literal["corrected", "printed"] = "corrected"  # printed: eq. (13)-(16) as printed
    # The k of scale_time: None follows ``formulas``; "printed" applies the printed k of
    # (16) to the corrected law, which shows E9 on its own.
    time_scaling: Literal["corrected", "printed"] | None = None


# --- The experiment -----------------------------------------------------------

# Tolerances. The integrator's: semi-implicit Euler with the command held over a step
# misses q(T) and qdot(T) by O(h |qdot0|) (about 2e-4 at h = 1e-4 s, |qdot0| = 2 rad/s).
TOL_STATE = 1e-3  # [rad], [rad/s]
# Exact ones: MuJoCo's qacc = M^-1 (M u + c + g - qfrc_bias) = u up to rounding; a law
# with M from mj_fullM and another factorization agrees to ~1e-13.
TOL_EXACT = 1e-9  # [rad/s^2], [-]
# Coordination: q - q0 along qdot0 holds to rounding for a law that gives every joint one
# time profile (the cubic, a quintic...), ~1e-13 rad; a joint stopped on a time of its
# own leaves the line by the order of |qdot0| T.
TOL_COORDINATED = 1e-6  # [rad]
# tau continuous: a continuous law changes by |dtau/dt| h per step, ~1e-4 of its largest
# value at h = 1e-4 s on the exam's 3R; a jump of M u(0) is of the order of that value.
TAU_JUMP_FRACTION = 0.01
# Samples of the predicted motion checked against the joint ranges before stepping.
_RANGE_SAMPLES = 401


class Summary(NamedTuple):
    """What the checks need from one run.

    Attributes:
        q_T: (n,) q at the first step at or after T [rad].
        qdot_T: (n,) qdot there [rad/s].
        qdot_start: (n,) qdot at t = 0 [rad/s].
        qacc_0: (n,) acceleration of the first step [rad/s^2].
        drift: max_i max_{t >= T} |q_i(t) - q_i(T)| [rad].
        peak_ratio: max over steps and joints of |qacc_i| / A_max_i (nan without A_max).
        peak_joint: joint where it is reached (-1 without A_max).
        coordination: max_t of the distance of q(t) - q0 from the line along qdot0 [rad].
        tau_jump: max over control steps of max_i |tau_i(k + 1) - tau_i(k)| [N m].
        tau_peak: max over the run of max_i |tau_i| [N m].
    """

    q_T: np.ndarray
    qdot_T: np.ndarray
    qdot_start: np.ndarray
    qacc_0: np.ndarray
    drift: float
    peak_ratio: float
    peak_joint: int
    coordination: float
    tau_jump: float
    tau_peak: float


def coordination(q: np.ndarray, q0: np.ndarray, qdot0: np.ndarray) -> float:
    """max_t of the distance of q(t) - q0 (rows of q) from the line along qdot0 [rad]."""
    u = qdot0 / np.linalg.norm(qdot0)
    dq = q - q0
    off = dq - np.outer(dq @ u, u)
    return float(np.linalg.norm(off, axis=1).max())


def rest_index(T: float, timestep: float) -> int:
    """Row of the first recorded state at or after time T [s]."""
    return int(math.ceil(T / timestep - 1e-6))


class Units(NamedTuple):
    """The units of the checks' values on one robot: per joint, or one for all."""

    q: str  # positions, per joint ("rad, m, rad")
    qdot: str
    qddot: str
    q_max: str  # a max over the joints ("rad | m" on a mix)
    tau_max: str

    @classmethod
    def of(cls, model: mujoco.MjModel, n: int) -> Units:
        """Radians and newton metres for a hinge, metres and newtons for a slider."""
        slide = [model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE for j in range(n)]

        def each(hinge: str, slider: str) -> str:
            u = [slider if s else hinge for s in slide]
            return u[0] if len(set(u)) == 1 else ", ".join(u)

        def any_of(hinge: str, slider: str) -> str:
            kinds = sorted({slider if s else hinge for s in slide}, key=[hinge, slider].index)
            return " | ".join(kinds)

        return cls(each("rad", "m"), each("rad/s", "m/s"), each("rad/s^2", "m/s^2"),
                   any_of("rad", "m"), any_of("N m", "N"))


class Experiment:
    """Exercise 2 on any robot of the testbed (planar3r with gravity, rpr with g = 0)."""

    def __init__(self, scenario: Scenario, robot: Robot, *, law: Any = None):
        cfg = scenario.config_as(StopToRestConfig)
        src = scenario.source
        q0, qdot0 = initial_state(scenario, robot)
        n = robot.n
        if robot.model.nv != n:
            raise ScenarioError(f"expected a robot whose dofs are its {n} joints, got "
                                f"{robot.model.nv} dofs", source=src, key="model")
        if not np.any(qdot0):
            raise ScenarioError("expected a non-zero initial velocity (the exam's qdot0 != 0),"
                                " got all zeros", source=src, key="initial.qdot")
        A_max = None
        if cfg.A_max is not None:
            A_max = np.array(cfg.A_max, dtype=float)
            if A_max.shape != (n,):
                raise ScenarioError(f"expected {n} numbers, got {len(A_max)}", source=src,
                                    key="controller.A_max")
        if cfg.scale_time and A_max is None:
            raise ScenarioError("expected controller.A_max with scale_time: true, got none",
                                source=src, key="controller.scale_time")
        if cfg.scale_time and scenario.design == "own":
            raise ScenarioError(
                "expected the exam's design with scale_time: the judge's T' = k T comes from "
                "the exam's cubic (16), another design has its own k; got design: own",
                source=src, key="design")
        self.scenario = scenario
        self.robot = robot
        self.printed = cfg.formulas == "printed"
        self.q0, self.qdot0 = q0, qdot0
        self.A_max = A_max
        self.T_plan = float(cfg.T)  # [s] the scenario's T
        self.k = float("nan")  # the time-scaling factor of (16), with A_max
        self.i_star = -1
        if A_max is not None:
            scaling = cfg.time_scaling or cfg.formulas
            scale = ex2.printed_time_scale if scaling == "printed" else ex2.time_scale
            self.k = scale(qdot0, self.T_plan, A_max)
            self.i_star = ex2.worst_joint(qdot0, A_max)
        self.scaled = bool(cfg.scale_time)
        self.T = self.T_plan * self.k if self.scaled else self.T_plan  # [s] T run
        self.duration = float(scenario.duration)
        h = float(scenario.timestep)
        self.i_T = rest_index(self.T, h)
        if self.i_T >= int(round(self.duration / h)):
            raise ScenarioError(
                f"expected a duration longer than the motion time T = {self.T:.6g} s, to see "
                f"the robot at rest, got {self.duration:g} s", source=src, key="duration")
        self._check_motion_in_range()
        self.setup = make_setup(scenario, robot, q0, qdot0)
        self.law, self.law_name = law_under_test(scenario, robot, law, self.setup)
        self.controller = Torque(robot.model, self.law)
        self.probes: list[Any] = []
        self.units = Units.of(robot.model, n)

    # --- set-up ---------------------------------------------------------------------

    def predicted_path(self, t: np.ndarray) -> np.ndarray:
        """q(t) [rad] of qddot = u under the law that runs, (len(t), n), from closed forms."""
        if not self.printed:
            return ex2.plan(self.q0, self.qdot0, self.T, t).q
        # Printed (15): qdot(t) = qdot0 + a (t^2 / (2T) - t), a = 2 qdot0 / T^2, until T,
        # then constant.
        T, v, q0 = self.T, self.qdot0, self.q0
        a = 2.0 * v / T**2
        tc = np.minimum(t, T)[:, None]
        q = q0 + v * tc + a * (tc**3 / (6 * T) - tc**2 / 2)
        v_T = v + a * (T / 2 - T)
        return q + v_T * np.maximum(t - T, 0.0)[:, None]

    def _check_motion_in_range(self) -> None:
        """Joint limits would add constraint forces: the run must stay inside them."""
        t = np.linspace(0.0, self.duration, _RANGE_SAMPLES)
        path = self.predicted_path(t)
        for q in (path.min(axis=0), path.max(axis=0)):
            try:
                check_in_range(q, self.robot, source=None, key=None)
            except ScenarioError as exc:
                raise ScenarioError(
                    f"the planned motion leaves a joint range: {exc}",
                    source=self.scenario.source, key="initial.qdot") from None

    # --- closed forms ---------------------------------------------------------------

    def final_configuration(self) -> np.ndarray:
        """q_f [rad] of (14): corrected or as printed."""
        if self.printed:
            return ex2.printed_final_configuration(self.q0, self.qdot0)
        return ex2.final_configuration(self.q0, self.qdot0, self.T)

    def initial_acceleration(self) -> np.ndarray:
        """qddot_0 [rad/s^2] of (14): corrected or as printed."""
        if self.printed:
            return ex2.printed_initial_acceleration(self.qdot0, self.T)
        return ex2.initial_acceleration(self.qdot0, self.T)

    # --- checks ---------------------------------------------------------------------

    def summarize(self, traj: Trajectory) -> Summary:
        """The quantities the checks need, from a recorded run."""
        i = self.i_T
        q_T = traj.q[i]
        drift = float(np.abs(traj.q[i:] - q_T).max())
        peak, joint = float("nan"), -1
        if self.A_max is not None:
            ratio = np.abs(traj.qacc) / self.A_max  # (N, n)
            flat = int(np.argmax(ratio))
            peak, joint = float(ratio.flat[flat]), flat % ratio.shape[1]
        rows = traj.command[::self.scenario.steps_per_control]
        jump = float(np.abs(np.diff(rows, axis=0)).max()) if len(rows) > 1 else 0.0
        return Summary(q_T=q_T.copy(), qdot_T=traj.qdot[i].copy(), qdot_start=traj.qdot[0].copy(),
                       qacc_0=traj.qacc[0].copy(), drift=drift, peak_ratio=peak, peak_joint=joint,
                       coordination=coordination(traj.q, self.q0, self.qdot0),
                       tau_jump=jump, tau_peak=float(np.abs(traj.command).max()))

    def checks(self, traj: Trajectory) -> list[Check]:
        """The exercise's checks of a run."""
        return self.checks_from(self.summarize(traj))

    def checks_from(self, s: Summary) -> list[Check]:
        """The checks from a Summary (shared with the batched sweep)."""
        p = self.printed
        eq14 = "printed (14), E7" if p else "(14) corrected, E7"
        out = [
            compare("q_f", self.final_configuration(), s.q_T, TOL_STATE, kind="design",
                    note=f"{eq14}: q(T) at T = {self.T:.6g} s", unit=self.units.q),
            compare("qddot_0", self.initial_acceleration(), s.qacc_0, TOL_EXACT, kind="design",
                    note=f"{eq14}: qacc of the first step", unit=self.units.qddot),
            compare("qdot_T", np.zeros_like(s.qdot_T), s.qdot_T, TOL_STATE,
                    note="printed (15) does not stop the robot, E8" if p
                    else f"at rest at T = {self.T:.6g} s", unit=self.units.qdot),
            not_above("rest_drift", s.drift, TOL_STATE,
                      note="max |q(t) - q(T)| [rad], t in [T, end]", unit=self.units.q_max),
            not_above("coordinated", s.coordination, TOL_COORDINATED,
                      note="max distance of q(t) - q0 from the line along qdot0 [rad]",
                      unit=self.units.q_max),
            not_above("tau_jump", s.tau_jump, TAU_JUMP_FRACTION * s.tau_peak,
                      note=f"max |tau(k+1) - tau(k)| [N m], bound {TAU_JUMP_FRACTION:.0%} of "
                      f"max |tau| = {s.tau_peak:.4g}", unit=self.units.tau_max),
        ]
        if p:
            out.append(compare("plan_qdot_0", ex2.printed_plan_velocity(self.qdot0, self.T, 0.0),
                               s.qdot_start, TOL_STATE, kind="design",
                               note="printed (13) starts at qdot0 / T, not the robot's qdot0, E5",
                               unit=self.units.qdot))
        if self.A_max is not None and not self.scaled:
            out.append(compare("k", self.k, s.peak_ratio, TOL_EXACT, kind="design",
                               note=("printed (16), E9" if p else "(16) corrected, E9")
                               + ": vs peak max_i |qddot_i| / A_max_i", unit="1"))
        if self.scaled:
            out.append(compare("peak_accel_ratio", 1.0, s.peak_ratio, TOL_EXACT,
                               note=f"on the run over T' = k T, k = {self.k:.6g}"
                               + (" from printed (16)" if p else ""), unit="1"))
            out.append(compare("peak_joint", self.i_star, s.peak_joint, 0.0, kind="design",
                               note="i* = argmax |qdot0_i| / A_max_i (0-based)", unit="joint index"))
        return out

    def answer_values(self, traj: Trajectory) -> dict[str, Any]:
        """What the law did, for the answers of a law of its own design.

        q(T), and the acceleration of the first step.
        """
        return {"q_f": traj.q[self.i_T].copy(), "qddot_0": traj.qacc[0].copy()}

    def terms(self, traj: Trajectory, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The terms of (10) with (15) (REFERENCE) at ``rows``, (len(rows), n) each.

        M, c and g from MuJoCo at the recorded states (mj_fullM, mj_rne); u(t) of (15)
        (E8) from sim.analytic.cubic_rest_plan with the corrected T' = k T of (16) (E9) when
        the scenario scales time, whatever its ``formulas``.
        """
        T = self._reference_T()
        M, c, g = rigid_body_terms(self.robot.model, traj.q[rows], traj.qdot[rows])
        t = traj.t[rows] - traj.t[0]
        u = np.array([ex2.command(self.qdot0, T, float(tk)) for tk in t])  # (len(rows), n)
        return {"M_u": np.einsum("kij,kj->ki", M, u), "c": c, "g": g}

    def known_factors(self) -> dict[str, list[tuple[float, str]]]:
        """Extra factors of a term the diagnosis names by their meaning (sim.diagnosis)."""
        T = self._reference_T()
        return {"M_u": [(1.0 / T, f"1/T (T = {T:.4g} s): u as printed in (15), "
                                 "2 qdot0 / T^2 (t/T - 1), E8")]}

    def _reference_T(self) -> float:
        """The motion time of the exam's law: T, or T' = k T with the corrected k (E9)."""
        T = self.T_plan
        if self.scaled:
            assert self.A_max is not None  # scale_time needs A_max (checked at set-up)
            T *= ex2.time_scale(self.qdot0, self.T_plan, self.A_max)
        return T

    def reference_curves(self, traj: Trajectory) -> list[Curve]:
        """What the report draws beside the recorded series (sim.curves).

        The cubic plan q_d(t) of (13) (E6), at rest at q_f after T, with the band of
        ``rest_drift`` after T; (10) at the recorded states.
        """
        T = self._reference_T()
        t0 = float(traj.t[0])
        t = np.linspace(t0, float(traj.t[-1]), 400)
        q_d = ex2.plan(self.q0, self.qdot0, T, t - t0).q
        after = t >= t0 + T
        rows = diagnosis_rows(traj, self.scenario.steps_per_control)
        law = law_command(REFERENCE, self.terms(traj, rows))
        return [Curve("q", "q_d(t), the cubic plan (13)", t, q_d),
                Curve("q", "at rest at q_f = q0 + T qdot0 / 3", t[after], q_d[after],
                      band=TOL_STATE, check="rest_drift"),
                Curve("command", "(10) at the recorded states", traj.t[rows], law)]

    def metrics(self, traj: Trajectory) -> dict[str, Any]:
        """Named numbers of the run."""
        m: dict[str, Any] = {"T": self.T, "T_plan": self.T_plan,
                             "max_abs_tau": float(np.abs(traj.command).max()),
                             "tau_end": traj.ctrl[-1].tolist()}
        if self.A_max is not None:
            m["k"] = self.k
            m["i_star"] = self.i_star
        return m


# Law (10) with the plan (15), term by term as printed (E8: u = (2 qdot0 / T)(t/T - 1)).
REFERENCE = Reference("(10)", (
    Term("M_u", "M(q) u(t)"),
    Term("c", "c(q, qdot)"),
    Term("g", "g(q)"),
))


EXERCISE = Exercise(
    name="ex2",
    title="finite-time state-to-rest law with acceleration time scaling",
    controllers={"stop_to_rest": ControllerType(StopToRestConfig,
                                                "controllers.stop_to_rest:StopToRest")},
    experiment=Experiment,
    variants="sim.exercises.ex2.variants:draw",
    answers="sim.exercises.ex2.answers:ANSWERS",
    environments={"testbed/StopToRest-v0": Environment(
        "sim.exercises.ex2.env:StopToRestEnv", "sim.exercises.ex2.vector_env:StopToRestVectorEnv")},
    batched="sim.exercises.ex2.batched",
    diagnosis={"stop_to_rest": REFERENCE},
)
