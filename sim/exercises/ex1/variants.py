"""Exercise 1's hidden variants (and a sweep's default draws), on the RPR.

The ranges (u(a, b) uniform, "x" a factor on the scenario's value, "+" an offset from it):

- l1, l2, l3 x u(0.9, 1.1); m1, m2, m3 x u(0.8, 1.2); mp, Ip x u(0.5, 1.5);
- q-bar: q1, q3 + u(-0.1, 0.1) rad, q2 x u(0.9, 1.1);
- pdot_d turned by u(-10, 10) deg and x u(0.8, 1.2);
- obstacle centre + u(-0.01, 0.01) m per axis, radius x u(0.8, 1.2).

A scenario that declares what the run must show about its obstacle (``obstacle.outcome``)
was designed for its geometry: only its masses and payload vary (with the full ranges,
the exam's law [ii] at alpha = 0.2 loses the clearance of ex1_avoid_ii in 4 draws of 10).
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.draws import robot_params, u

if TYPE_CHECKING:
    from sim.scenario import Scenario


def draw(data: dict[str, Any], scenario: Scenario, rng: np.random.Generator
         ) -> dict[str, Any]:
    """Exercise 1: link lengths, masses, payload, q-bar, pdot_d, obstacle."""
    out = copy.deepcopy(data)
    base = scenario.robot_params
    params = out.setdefault("params", {})
    lengths = {k: getattr(base, k) for k in ("l1", "l2", "l3")}
    robot_params(params, scenario, base, rng)
    obstacle, task = scenario.section("obstacle"), scenario.section("task")
    if obstacle is not None and obstacle.outcome is not None:
        params.update(lengths)  # the scenario's geometry, designed for its outcome
        return out
    q = list(scenario.initial.q or scenario.robot.home or ())  # no q: the home the run starts from
    if len(q) == 3:
        q[0] += u(rng, -0.1, 0.1)
        q[1] *= u(rng, 0.9, 1.1)
        q[2] += u(rng, -0.1, 0.1)
        out.setdefault("initial", {})["q"] = q
    if task is not None:
        vx, vy = task.pdot_d
        turn, scale = math.radians(u(rng, -10.0, 10.0)), u(rng, 0.8, 1.2)
        c, s = math.cos(turn), math.sin(turn)
        out["task"]["pdot_d"] = [scale * (c * vx - s * vy), scale * (s * vx + c * vy)]
    if obstacle is not None:
        cx, cy = obstacle.center
        out["obstacle"]["center"] = [cx + u(rng, -0.01, 0.01), cy + u(rng, -0.01, 0.01)]
        out["obstacle"]["radius"] = obstacle.radius * u(rng, 0.8, 1.2)
    return out
