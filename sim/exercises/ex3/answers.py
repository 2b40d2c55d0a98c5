"""Exercise 3's problem for a scenario's ``answers:`` (sim.symbolic.answers), on the PR.

Symbols q1 q2 qdot1 qdot2 L d2 m1 m2 I2 g0 xA yA xB yB T; quantities p J M c g h A F q0
(derived) and vdot_d_0 tau_0 (of the scenario's ``timing``, path_cubic or q2_cubic);
data: params, T, timing, q (default q0 of the inverse kinematics at A), qdot (default
rest).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.exercises.ex3.exercise import ConstrainedInverseDynamicsConfig
from sim.symbolic.answers import Answers, Known, Problem, motion_time, robot_problem

if TYPE_CHECKING:
    from sim.scenario import Scenario


def problem() -> Problem:
    """The derived forms, with T a symbol; q defaults to q0 at A."""
    def extra(state: Any, fns: Any) -> dict[str, Known]:
        def timed(base: str, at_zero: bool) -> Known:
            def value(data: Mapping[str, Any]) -> np.ndarray:
                f = fns[f"{base}_{data.get('timing', 'path_cubic')}"]
                T = motion_time(data)
                return np.asarray(f(0.0, T, data.get("params")) if at_zero else f(T, data.get("params")))

            return Known(None, value)

        return {"tau_0": timed("tau_0", at_zero=False), "vdot_d_0": timed("vdot_d", at_zero=True)}

    return robot_problem("pr_segment", ("p", "J", "M", "c", "g", "h", "A", "F", "q0"),
                         timed=True, default_q=lambda fns, params: fns.q0(params), extra=extra)


def data(scenario: Scenario) -> dict[str, Any]:
    """The scenario's values the answers are evaluated at."""
    ctrl = scenario.config_as(ConstrainedInverseDynamicsConfig)
    return {"params": scenario.params, "T": ctrl.T, "timing": ctrl.timing,
            "q": scenario.initial.q, "qdot": scenario.initial.qdot}


ANSWERS = Answers(quantities=("p", "J", "M", "c", "g", "h", "A", "F", "q0", "vdot_d_0", "tau_0"),
                  problem=problem, data=data)
