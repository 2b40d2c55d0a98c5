"""Exercise 3's hidden variants (and a sweep's default draws), on the PR and segment AB.

The ranges (u(a, b) uniform, "x" a factor on the scenario's value, "+" an offset from it):

- L x u(0.9, 1.1); d2 / L u(0.4, 0.8); m1, m2, I2 x u(0.8, 1.2);
- A and B + u(-0.08, 0.08) m per coordinate;
- T x u(0.75, 1.5), a whole number of timesteps.

The run lasts as much longer than T as the scenario's.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.draws import u, whole_steps, with_time
from sim.params import PRSegmentParams

if TYPE_CHECKING:
    from sim.scenario import Scenario


def draw(data: dict[str, Any], scenario: Scenario, rng: np.random.Generator
         ) -> dict[str, Any]:
    """Exercise 3: L, d2, masses, I2, A, B, T."""
    out = copy.deepcopy(data)
    base = scenario.params_as(PRSegmentParams)
    params = out.setdefault("params", {})
    params["L"] = L = base.L * u(rng, 0.9, 1.1)
    params["d2"] = L * u(rng, 0.4, 0.8)
    params["m1"] = base.m1 * u(rng, 0.8, 1.2)
    params["m2"] = base.m2 * u(rng, 0.8, 1.2)
    params["I2"] = base.I2 * u(rng, 0.8, 1.2)
    params["A"] = [x + u(rng, -0.08, 0.08) for x in base.A]
    params["B"] = [x + u(rng, -0.08, 0.08) for x in base.B]
    T = float(out["controller"].get("T", 2.0))
    with_time(out, scenario, whole_steps(T * u(rng, 0.75, 1.5), scenario.timestep))
    return out
