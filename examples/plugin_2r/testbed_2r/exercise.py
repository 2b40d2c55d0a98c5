"""Computed-torque tracking, as an exercise of the testbed (one record: EXERCISE).

The law (testbed_2r/law.py is the reference one) tracks q_d(t) = offset + amplitude
sin(2 pi frequency t) with

    tau = M(q) (qddot_d + Kd edot + Kp e) + c(q, qdot) + g(q),   e = q_d - q,

so that the error obeys ë + Kd ė + Kp e = 0 joint by joint. The checks read MuJoCo's
record and closed forms the law does not compute:

- ``error_dynamics``: max_t |e(t) - e*(t)|, with e*(t) the closed-form solution of
  ë + Kd ė + Kp e = 0 from the run's own e(0), ė(0) (under-, critically or overdamped);
- ``qddot_0``: qddot_d(0) + Kd ė(0) + Kp e(0) vs the acceleration MuJoCo computed in
  the first step.

A law that drops the bias c + g or swaps the gains fails both; one that drops the
feedforward qddot_d fails ``error_dynamics`` (qddot_d(0) = 0 on a sine).

The record declares the law's terms (LAW_TERMS), which ``Experiment.terms`` evaluates at
recorded states from MuJoCo's M, c, g and the closed-form reference: a failing law is
told which term its torques differ by (sim.diagnosis).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from sim.actuation import Torque
from sim.checks import Check, compare, not_above
from sim.curves import Curve
from sim.diagnosis import Reference as LawTerms
from sim.diagnosis import Term, diagnosis_rows, law_command, rigid_body_terms
from sim.errors import ScenarioError
from sim.exercises import ControllerType, Environment, Exercise
from sim.exercises.common import initial_state, law_under_test, make_setup
from sim.params import Positive, VecN
from sim.scenario import ControllerConfig, Section

# Semi-implicit Euler against the continuous error dynamics: O(h) over the run. At
# h = 0.5 ms, Kp = 100, Kd = 20 and |e(0)| = 0.2 rad it is 6.6e-4 rad (scenarios/
# tracking.yaml); a law without the bias c + g is off by 0.34 rad, one without qddot_d
# by 0.06 rad, one with Kp and Kd swapped by more.
TOL_ERROR = 2e-3  # [rad]
# The first step's acceleration is qddot of the law exactly: MuJoCo's qacc = M^-1 (tau - bias).
TOL_EXACT = 1e-9  # [rad/s^2]


class Reference(Section):
    """The desired motion q_d(t) = offset + amplitude sin(2 pi frequency t), per joint."""

    offset: VecN  # [rad]
    amplitude: VecN  # [rad]
    frequency: VecN  # [Hz]


class ComputedTorqueConfig(ControllerConfig):
    """Computed torque with PD gains on the tracking error."""

    type: Literal["computed_torque"]
    kp: Positive = 100.0  # [1/s^2]
    kd: Positive = 20.0  # [1/s]


def desired(ref: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, qdot_d, qddot_d (len(t), n) of the reference at times t."""
    w = 2 * math.pi * np.asarray(ref.frequency, float)
    a, q0 = np.asarray(ref.amplitude, float), np.asarray(ref.offset, float)
    wt = np.outer(np.atleast_1d(t), w)
    return q0 + a * np.sin(wt), a * w * np.cos(wt), -a * w**2 * np.sin(wt)


def error_solution(kp: float, kd: float, e0: np.ndarray, de0: np.ndarray,
                   t: np.ndarray) -> np.ndarray:
    """e(t) (len(t), n) solving ë + kd ė + kp e = 0 from e(0) = e0, ė(0) = de0."""
    t = np.asarray(t, float)[:, None]
    disc = kd * kd - 4.0 * kp
    sigma = -kd / 2.0
    if disc < -1e-12:
        w = math.sqrt(-disc) / 2.0
        return np.exp(sigma * t) * (e0 * np.cos(w * t) + (de0 - sigma * e0) / w * np.sin(w * t))
    if disc <= 1e-12:
        return np.exp(sigma * t) * (e0 + (de0 - sigma * e0) * t)
    r1, r2 = sigma + math.sqrt(disc) / 2.0, sigma - math.sqrt(disc) / 2.0
    c1 = (de0 - r2 * e0) / (r1 - r2)
    return c1 * np.exp(r1 * t) + (e0 - c1) * np.exp(r2 * t)


class Experiment:
    """Computed-torque tracking on any robot whose dofs are its actuated joints."""

    def __init__(self, scenario: Any, robot: Any, *, law: Any = None):
        src = scenario.source
        q0, qdot0 = initial_state(scenario, robot)
        n = robot.n
        if robot.model.nv != n or robot.model.nu != n:
            raise ScenarioError(f"expected a robot with one motor per dof ({n}), got nv = "
                                f"{robot.model.nv}, nu = {robot.model.nu}", source=src, key="model")
        ref = scenario.section("reference")
        if ref is None:
            raise ScenarioError("expected a reference section (offset, amplitude, frequency)",
                                source=src, key="reference")
        for key in ("offset", "amplitude", "frequency"):
            if len(getattr(ref, key)) != n:
                raise ScenarioError(f"expected {n} numbers, got {len(getattr(ref, key))}",
                                    source=src, key=f"reference.{key}")
        self.scenario, self.robot, self.reference = scenario, robot, ref
        cfg = scenario.config_as(ComputedTorqueConfig)
        self.kp, self.kd = float(cfg.kp), float(cfg.kd)
        self.q0, self.qdot0 = q0, qdot0
        self.duration = float(scenario.duration)
        self.setup = make_setup(scenario, robot, q0, qdot0)
        self.law, self.law_name = law_under_test(scenario, robot, law, self.setup)
        self.controller = Torque(robot.model, self.law)
        self.probes: list[Any] = []

    def errors(self, traj: Any) -> tuple[np.ndarray, np.ndarray]:
        """(e, e*) (N+1, n): the run's error q_d - q, and the closed-form one."""
        q_d, qd_dot, _ = desired(self.reference, traj.t)
        e = q_d - traj.q
        e0, de0 = e[0], qd_dot[0] - traj.qdot[0]
        return e, error_solution(self.kp, self.kd, e0, de0, traj.t)

    def checks(self, traj: Any) -> list[Check]:
        """The exercise's checks of a run."""
        e, e_star = self.errors(traj)
        _, qd_dot, qd_ddot = desired(self.reference, traj.t[:1])
        de0 = qd_dot[0] - traj.qdot[0]
        qddot_0 = qd_ddot[0] + self.kd * de0 + self.kp * e[0]
        return [
            not_above("error_dynamics", float(np.abs(e - e_star).max()), TOL_ERROR,
                      note="max |e(t) - e*(t)| [rad], e* solving ë + Kd ė + Kp e = 0", unit="rad"),
            compare("qddot_0", qddot_0, traj.qacc[0], TOL_EXACT,
                    note="qddot_d(0) + Kd ė(0) + Kp e(0) vs MuJoCo's first qacc", unit="rad/s^2"),
        ]

    def terms(self, traj: Any, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The terms of the law (LAW_TERMS) at the recorded states ``rows``, (len(rows), n)."""
        M, c, g = rigid_body_terms(self.robot.model, traj.q[rows], traj.qdot[rows])
        q_d, qd_dot, qd_ddot = desired(self.reference, traj.t[rows])
        e, e_dot = q_d - traj.q[rows], qd_dot - traj.qdot[rows]

        def times_m(x: np.ndarray) -> np.ndarray:
            return np.einsum("kij,kj->ki", M, x)

        return {"M_qddot_d": times_m(qd_ddot), "M_Kd_edot": times_m(self.kd * e_dot),
                "M_Kp_e": times_m(self.kp * e), "c": c, "g": g}

    def reference_curves(self, traj: Any) -> list[Curve]:
        """The report's references: q_d(t), and q_d - e*(t) with error_dynamics' band."""
        e, e_star = self.errors(traj)
        q_d = desired(self.reference, traj.t)[0]
        rows = diagnosis_rows(traj, self.scenario.steps_per_control)
        law = law_command(LAW_TERMS, self.terms(traj, rows))
        return [Curve("q", "q_d(t), the reference", traj.t, q_d),
                Curve("q", "q_d - e*(t), e* solving ë + Kd ė + Kp e = 0", traj.t, q_d - e_star,
                      band=TOL_ERROR, check="error_dynamics"),
                Curve("command", "the law at the recorded states", traj.t[rows], law)]

    def metrics(self, traj: Any) -> dict[str, float]:
        """Tracking error over the run and at its end."""
        e, _ = self.errors(traj)
        return {"max_tracking_error": float(np.abs(e).max()),
                "final_tracking_error": float(np.abs(e[-1]).max())}


# The computed-torque law of this module's docstring, term by term ("CT" names it).
LAW_TERMS = LawTerms("(CT)", (
    Term("M_qddot_d", "M qddot_d"),
    Term("M_Kd_edot", "M Kd edot"),
    Term("M_Kp_e", "M Kp e"),
    Term("c", "c(q, qdot)"),
    Term("g", "g(q)"),
))


EXERCISE = Exercise(
    name="tracking",
    title="computed-torque tracking of a sinusoidal reference (plug-in example)",
    controllers={"computed_torque": ControllerType(ComputedTorqueConfig,
                                                   "testbed_2r.law:ComputedTorque")},
    experiment=Experiment,
    sections={"reference": Reference | None},
    environments={"testbed/TwoRTracking-v0": Environment("testbed_2r.env:TrackingEnv")},
    diagnosis={"computed_torque": LAW_TERMS},
    source=__file__,
)
