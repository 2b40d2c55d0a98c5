"""Hidden variants of a scenario: other data, drawn with a seed from ranges per exercise.

A variant is the scenario's own mapping with other numbers, validated like any scenario
file (sim.scenario.parse) and set up by the exercise (sim.runner.prepare, with a law
that does nothing, so that no law code runs in the judge): a draw that the exercise
refuses (out of reach, the obstacle at the start, a degenerate segment, a motion that
leaves a joint range) raises ScenarioError and is drawn again, and counted.

The ranges (``RANGES``; u(a, b) is uniform, "x" a factor on the scenario's value, "+"
an offset from it):

- exercise 1 (rpr): l1, l2, l3 x u(0.9, 1.1); m1, m2, m3 x u(0.8, 1.2); mp, Ip x u(0.5,
  1.5); q-bar: q1, q3 + u(-0.1, 0.1) rad, q2 x u(0.9, 1.1); pdot_d turned by u(-10, 10)
  deg and x u(0.8, 1.2); obstacle centre + u(-0.01, 0.01) m per axis, radius x u(0.8,
  1.2). A scenario that declares what the run must show about its obstacle
  (``obstacle.outcome``) was designed for its geometry: only its masses and payload
  vary (with the full ranges, the exam's law [ii] at alpha = 0.2 loses the
  clearance of ex1_avoid_ii in 4 draws of 10).
- exercise 2 (planar3r or rpr): the robot's lengths x u(0.9, 1.1) and masses x u(0.8,
  1.2); q0 + u(-0.2, 0.2) per joint (x u(0.9, 1.1) for a prismatic one); qdot0 x u(0.6,
  1.1) per joint; T x u(0.8, 1.25); A_max x u(0.8, 1.2). The run lasts as much longer
  than T as the scenario's.
- exercise 3 (pr_segment): L x u(0.9, 1.1); d2 / L u(0.4, 0.8); m1, m2, I2 x u(0.8,
  1.2); A and B + u(-0.08, 0.08) m per coordinate; T x u(0.75, 1.5), a whole number of
  timesteps; the run lasts as much longer than T as the scenario's.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim import plugins, runner
from sim.errors import ScenarioError
from sim.scenario import Scenario, parse

Draw = Callable[[dict[str, Any], Scenario, np.random.Generator], dict[str, Any]]


class _Idle:
    """A law that is never stepped: prepare() builds one to set a variant up."""

    def reset(self, model: Any, data: Any) -> None:
        """Nothing to capture."""

    def __call__(self, model: Any, data: Any) -> list[float]:
        """Never called."""
        return []


def _idle(model: Any, setup: dict[str, Any]) -> _Idle:
    return _Idle()


def _u(rng: np.random.Generator, a: float, b: float) -> float:
    return float(rng.uniform(a, b))


def _whole_steps(value: float, timestep: float) -> float:
    """``value`` [s] rounded to a whole number (at least 1) of timesteps."""
    return max(1, round(value / timestep)) * timestep


def _robot_params(p: dict[str, Any], scenario: Scenario, base: Any,
                  rng: np.random.Generator) -> None:
    """The robot's own variation of its parameters (sim.robots.RobotDefinition.vary)."""
    vary = scenario.robot.vary
    if vary is not None:
        p.update(vary(base, rng))


def draw_ex1(data: dict[str, Any], scenario: Scenario, rng: np.random.Generator
             ) -> dict[str, Any]:
    """Exercise 1: link lengths, masses, payload, q-bar, pdot_d, obstacle."""
    out = copy.deepcopy(data)
    base = scenario.robot_params
    params = out.setdefault("params", {})
    lengths = {k: getattr(base, k) for k in ("l1", "l2", "l3")}
    _robot_params(params, scenario, base, rng)
    obstacle, task = scenario.section("obstacle"), scenario.section("task")
    if obstacle is not None and obstacle.outcome is not None:
        params.update(lengths)  # the scenario's geometry, designed for its outcome
        return out
    q = list(scenario.initial.q or scenario.robot.home or ())  # no q: the home the run starts from
    if len(q) == 3:
        q[0] += _u(rng, -0.1, 0.1)
        q[1] *= _u(rng, 0.9, 1.1)
        q[2] += _u(rng, -0.1, 0.1)
        out.setdefault("initial", {})["q"] = q
    if task is not None:
        vx, vy = task.pdot_d
        turn, scale = math.radians(_u(rng, -10.0, 10.0)), _u(rng, 0.8, 1.2)
        c, s = math.cos(turn), math.sin(turn)
        out["task"]["pdot_d"] = [scale * (c * vx - s * vy), scale * (s * vx + c * vy)]
    if obstacle is not None:
        cx, cy = obstacle.center
        out["obstacle"]["center"] = [cx + _u(rng, -0.01, 0.01), cy + _u(rng, -0.01, 0.01)]
        out["obstacle"]["radius"] = obstacle.radius * _u(rng, 0.8, 1.2)
    return out


def _with_time(out: dict[str, Any], scenario: Scenario, T: float) -> None:
    """Set controller.T and a duration as much longer than T as the scenario's."""
    h = scenario.timestep
    T_base = float(out["controller"].get("T", 2.0))
    out["controller"]["T"] = T
    out["duration"] = _whole_steps(T + max(0.0, scenario.duration - T_base), h)


def draw_ex2(data: dict[str, Any], scenario: Scenario, rng: np.random.Generator
             ) -> dict[str, Any]:
    """Exercise 2: the robot, q0, qdot0, T, A_max."""
    out = copy.deepcopy(data)
    base = scenario.robot_params
    params = out.setdefault("params", {})
    _robot_params(params, scenario, base, rng)
    prismatic = set(scenario.robot.prismatic)
    q0 = list(scenario.initial.q or scenario.robot.home or ())  # no q: the home the run starts from
    out.setdefault("initial", {})["q"] = [
        x * _u(rng, 0.9, 1.1) if i in prismatic else x + _u(rng, -0.2, 0.2)
        for i, x in enumerate(q0)]
    out["initial"]["qdot"] = [x * _u(rng, 0.6, 1.1) for x in (scenario.initial.qdot or ())]
    cfg = out["controller"]
    _with_time(out, scenario, float(cfg["T"]) * _u(rng, 0.8, 1.25))
    if cfg.get("A_max") is not None:
        cfg["A_max"] = [x * _u(rng, 0.8, 1.2) for x in cfg["A_max"]]
    return out


def draw_ex3(data: dict[str, Any], scenario: Scenario, rng: np.random.Generator
             ) -> dict[str, Any]:
    """Exercise 3: L, d2, masses, I2, A, B, T."""
    out = copy.deepcopy(data)
    base = scenario.robot_params
    params = out.setdefault("params", {})
    params["L"] = L = base.L * _u(rng, 0.9, 1.1)
    params["d2"] = L * _u(rng, 0.4, 0.8)
    for k in ("m1", "m2", "I2"):
        params[k] = getattr(base, k) * _u(rng, 0.8, 1.2)
    for k in ("A", "B"):
        params[k] = [x + _u(rng, -0.08, 0.08) for x in getattr(base, k)]
    T = float(out["controller"].get("T", 2.0))
    _with_time(out, scenario, _whole_steps(T * _u(rng, 0.75, 1.5), scenario.timestep))
    return out


def sweep_defaults(scenario: Scenario) -> Draw:
    """The default distributions of the scenario's exercise: its hidden variants' draw.

    ``testbed sweep`` uses it for a scenario without a ``sweep:`` section (or with
    ``defaults: true``), so that a sweep and a grade vary the same data by the same
    ranges (the module's docstring lists them): the exercise record's ``variants``. The
    draw maps (scenario mapping, the validated scenario, a generator) to a new mapping.

    Raises:
        ScenarioError: the exercise has no draw.
    """
    draw_one = scenario.exercise.variants_function()
    if draw_one is None:
        raise ScenarioError(f"no default distributions for controller type "
                            f"{scenario.controller.type!r}", source=scenario.source,
                            key="controller.type")
    return draw_one


@dataclass
class Variants:
    """The scenario and its hidden variants.

    Attributes:
        scenarios: index 0 the scenario itself, then the hidden variants (validated).
        data: the mapping of each (as a scenario file would hold it).
        rejected: draws the exercise refused (infeasible), drawn again.
    """

    scenarios: list[Scenario]
    data: list[dict[str, Any]]
    rejected: int


def _plain(value: Any) -> Any:
    """Plain floats, lists and dicts (for YAML and JSON)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


def _leaves(value: Any, key: str = "") -> dict[str, Any]:
    """Dotted key -> value of every number, string and list of numbers in ``value``."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_leaves(v, f"{key}.{k}" if key else str(k)))
        return out
    return {key: value}


def _number(value: Any) -> str:
    if isinstance(value, list):
        return "(" + ", ".join(_number(x) for x in value) + ")"
    return f"{value:.5g}" if isinstance(value, float) else str(value)


def describe(base: dict[str, Any], data: dict[str, Any], *, name: str, index: int,
             seed: int) -> str:
    """The description of hidden variant ``index``, from its own data.

    It names what differs from the scenario ``name`` (``base``), each with both values,
    so that a variant file never carries the scenario's description and its numbers
    (the exam's tau(0) and the like), which are not the variant's.
    """
    old, new = _leaves({k: v for k, v in base.items() if k != "description"}), _leaves(data)
    changed = [f"{k} = {_number(v)} (the scenario's {_number(old[k])})"
               for k, v in new.items() if k in old and old[k] != v and k != "description"]
    changed += [f"{k} = {_number(v)}" for k, v in new.items()
                if k not in old and k != "description"]
    what = "; ".join(changed) if changed else "the scenario's own data"
    return (f"Hidden variant {index} of {name} (seed {seed}), drawn by testbed grade: "
            f"{what}.")


def draw(data: dict[str, Any], scenario: Scenario, *, n: int, seed: int,
         max_rejected: int | None = None) -> Variants:
    """The scenario (index 0) and ``n`` feasible hidden variants drawn with ``seed``.

    Args:
        data: the scenario file's mapping (its ``controller.law`` and ``expect`` are
            left out: the grader names the law and judges every check).
        scenario: that mapping, validated.
        n: number of hidden variants.
        seed: seed of the draws.
        max_rejected: give up after this many infeasible draws (default 20 n + 20).

    Raises:
        ScenarioError: no draw of this exercise, or too many infeasible draws.
    """
    src = scenario.source
    kind = scenario.controller.type
    draw_one = scenario.exercise.variants_function()
    if draw_one is None:
        raise ScenarioError(f"no hidden variants for controller type {kind!r}", source=src,
                            key="controller.type")
    base = copy.deepcopy(data)
    base.pop("expect", None)
    base.get("controller", {}).pop("law", None)
    base.pop("name", None)
    stem = scenario.name
    out = Variants(scenarios=[_check(base, f"{src}", stem)], data=[_plain(base)], rejected=0)
    rng = np.random.default_rng(seed)
    limit = 20 * n + 20 if max_rejected is None else max_rejected
    while len(out.scenarios) <= n:
        k = len(out.scenarios)
        with plugins.guard(scenario.exercise, "variants", source=src):
            candidate = _plain(draw_one(base, out.scenarios[0], rng))
        candidate.pop("errata", None)  # the errata's numbers are the scenario's, not its
        candidate["description"] = describe(base, candidate, name=stem, index=k, seed=seed)
        try:
            out.scenarios.append(_check(candidate, f"{src}#variant{k}", f"{stem}_variant{k}"))
        except ScenarioError:
            out.rejected += 1
            if out.rejected > limit:
                raise ScenarioError(f"expected feasible variants, got {out.rejected} infeasible "
                                    f"draws for {k - 1} feasible", source=src) from None
            continue
        out.data.append(candidate)
    return out


def _check(data: dict[str, Any], source: str, name: str) -> Scenario:
    """The validated, set-up scenario of ``data`` (ScenarioError if the exercise refuses it)."""
    scenario = parse({**data, "name": name}, source=source)
    runner.prepare(scenario, law=_idle)
    return scenario
