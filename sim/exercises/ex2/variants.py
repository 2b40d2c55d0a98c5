"""Exercise 2's hidden variants (and a sweep's default draws), on the 3R or the RPR.

The ranges (u(a, b) uniform, "x" a factor on the scenario's value, "+" an offset from it):

- the robot's lengths x u(0.9, 1.1) and masses x u(0.8, 1.2);
- q0 + u(-0.2, 0.2) per joint (x u(0.9, 1.1) for a prismatic one);
- qdot0 x u(0.6, 1.1) per joint; T x u(0.8, 1.25); A_max x u(0.8, 1.2).

The run lasts as much longer than T as the scenario's.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.draws import robot_params, u, with_time

if TYPE_CHECKING:
    from sim.scenario import Scenario


def draw(data: dict[str, Any], scenario: Scenario, rng: np.random.Generator
         ) -> dict[str, Any]:
    """Exercise 2: the robot, q0, qdot0, T, A_max."""
    out = copy.deepcopy(data)
    base = scenario.robot_params
    params = out.setdefault("params", {})
    robot_params(params, scenario, base, rng)
    prismatic = set(scenario.robot.prismatic)
    q0 = list(scenario.initial.q or scenario.robot.home or ())  # no q: the home the run starts from
    out.setdefault("initial", {})["q"] = [
        x * u(rng, 0.9, 1.1) if i in prismatic else x + u(rng, -0.2, 0.2)
        for i, x in enumerate(q0)]
    out["initial"]["qdot"] = [x * u(rng, 0.6, 1.1) for x in (scenario.initial.qdot or ())]
    cfg = out["controller"]
    with_time(out, scenario, float(cfg["T"]) * u(rng, 0.8, 1.25))
    if cfg.get("A_max") is not None:
        cfg["A_max"] = [x * u(rng, 0.8, 1.2) for x in cfg["A_max"]]
    return out
