"""Exercise 2's problem for a scenario's ``answers:`` (sim.symbolic.answers), per joint.

Symbols q0 qdot0 T t A_max; quantities q_f qddot_0 q_d u k (sim.symbolic.rest_plan_derivation);
data: q0, qdot0, T, A_max (for k), t (for q_d, u). k is evaluated at the worst joint
i* = argmax |qdot0_i| / A_max_i.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp

from sim.errors import ScenarioError
from sim.exercises.ex2.exercise import StopToRestConfig
from sim.symbolic import rest_plan_derivation as plan
from sim.symbolic.answers import Answers, Known, Problem

if TYPE_CHECKING:
    from sim.scenario import Scenario


def problem() -> Problem:
    """The state-to-rest plan's quantities, per joint."""
    d = plan.derive()

    def values(data: Mapping[str, Any], name: str) -> dict[sp.Symbol, Any]:
        """Per joint (vectors); for k, the worst joint's qdot0 and A_max (scalars)."""
        out: dict[sp.Symbol, Any] = {plan.q0: np.asarray(data["q0"], float),
                                     plan.qdot0: np.asarray(data["qdot0"], float),
                                     plan.T: float(data["T"]), plan.t: float(data.get("t", 0.0)),
                                     plan.A_max: np.nan}
        if name == "k":
            if data.get("A_max") is None:
                raise ScenarioError("k needs the controller's A_max", key="answers.k")
            A = np.asarray(data["A_max"], float)
            i = int(np.argmax(np.abs(out[plan.qdot0]) / A))  # i*
            out[plan.A_max], out[plan.qdot0], out[plan.q0] = float(A[i]), float(out[plan.qdot0][i]), 0.0
        return out

    def at(name: str) -> Known:
        expr = d[name]

        def value(data: Mapping[str, Any]) -> np.ndarray:
            v = values(data, name)
            f = sp.lambdify(list(v), expr, modules=["numpy"])
            shape = np.shape(v[plan.q0])
            return np.asarray(f(*v.values()), float) * np.ones(shape)

        return Known(expr, value)

    return Problem(dict(plan.SYMBOLS), {n: at(n) for n in QUANTITIES}, values)


def data(scenario: Scenario) -> dict[str, Any]:
    """The scenario's values the answers are evaluated at."""
    q, qdot, ctrl = scenario.initial.q, scenario.initial.qdot, scenario.config_as(StopToRestConfig)
    n = len(q) if q is not None else 0
    return {"q0": q, "qdot0": qdot if qdot is not None else [0.0] * n, "T": ctrl.T,
            "A_max": getattr(ctrl, "A_max", None)}


QUANTITIES = ("q_f", "qddot_0", "q_d", "u", "k")
ANSWERS = Answers(quantities=QUANTITIES, problem=problem, data=data)
