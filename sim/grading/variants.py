"""Hidden variants of a scenario: other data, drawn with a seed from ranges per exercise.

A variant is the scenario's own mapping with other numbers, validated like any scenario
file (sim.scenario.parse) and set up by the exercise (sim.runner.prepare, with a law
that does nothing, so that no law code runs in the judge): a draw that the exercise
refuses (out of reach, the obstacle at the start, a degenerate segment, a motion that
leaves a joint range) raises ScenarioError and is drawn again, and counted.

Each exercise draws its own (its record's ``variants``: sim/exercises/ex1/variants.py,
ex2/, ex3/, with their ranges); a sweep without a ``sweep:`` section draws the same
(sim.draws.defaults).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sim import plugins, runner
from sim.errors import ScenarioError
from sim.scenario import Scenario, parse

if TYPE_CHECKING:
    import mujoco


class _Idle:
    """A law that is never stepped: prepare() builds one to set a variant up."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Nothing to capture."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[float]:
        """Never called."""
        return []


def _idle(model: mujoco.MjModel, setup: dict[str, Any]) -> _Idle:
    return _Idle()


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
