"""Exercise 1's problem for a scenario's ``answers:`` (sim.symbolic.answers), on the RPR.

Symbols q1 q2 q3 l1 l2 l3 m1 m2 m3 mp Ip; quantities p J M (derived) and qdot_r (the
velocity of least kinetic energy (2), numbers only); data: params, q, pdot_d.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.symbolic.answers import Answers, Known, Problem, robot_problem

if TYPE_CHECKING:
    from sim.scenario import Scenario


def problem() -> Problem:
    """p, J, M of the derivation, and qdot_r = M^-1 J^T (J M^-1 J^T)^-1 pdot_d."""
    def extra(state: Any, fns: Any) -> dict[str, Known]:
        def qdot_r(data: Mapping[str, Any]) -> np.ndarray:
            q, _, params = state(data)
            Jv, Mv = fns.J(q, params), fns.M(q, params)
            Minv = np.linalg.inv(Mv)
            return Minv @ Jv.T @ np.linalg.solve(Jv @ Minv @ Jv.T, np.asarray(data["pdot_d"], float))

        return {"qdot_r": Known(None, qdot_r)}  # numbers only

    return robot_problem("rpr", ("p", "J", "M"), extra=extra)


def data(scenario: Scenario) -> dict[str, Any]:
    """The scenario's values the answers are evaluated at."""
    task = scenario.section("task")
    return {"params": scenario.params, "q": scenario.initial.q,
            "pdot_d": task.pdot_d if task else (0.0, 0.0)}


ANSWERS = Answers(quantities=("p", "J", "M", "qdot_r"), problem=problem, data=data)
