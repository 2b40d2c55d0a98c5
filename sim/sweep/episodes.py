"""One episode of a sweep: its draw from (seed, index), its run, and its row.

Episode i draws with ``np.random.default_rng([seed, i])`` alone, so its values, and its
row, do not depend on which process runs it, nor on the episodes before it. A draw the
scenario's validation or the exercise's set-up refuses (sim.scenario.parse, then
sim.runner.prepare: out of reach, a degenerate segment, the obstacle at the start, a
motion leaving a joint range) is drawn again, up to ``MAX_DRAWS`` times, and counted; an
episode whose values are fixed (grids only) is not drawn again, and its row says
``infeasible``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from sim import draws, plugins, runner
from sim.distributions import Plan, full_mapping, set_key
from sim.errors import ScenarioError, SimulationError
from sim.scenario import parse

if TYPE_CHECKING:
    from sim.scenario import Scenario

# Draws of one episode before its row says infeasible.
MAX_DRAWS = 100

# The status of a row: every check passed, some failed, no feasible draw, or the run
# failed (the simulation or the law: the reason says which).
PASSED, FAILED, INFEASIBLE, ERROR = "passed", "failed", "infeasible", "error"


class CheckCell(NamedTuple):
    """One check of one episode, as a sweep keeps it.

    Attributes:
        name: the check's name.
        error: its error (for a bound: how far past it; 0 inside).
        tol: its tolerance (0 for a bound).
        passed: whether it passed.
        value: for a bound, the measured value (the check's simulated side); None for a
            comparison.
        margin: for a bound, how far inside it the value stayed (negative: outside);
            None for a comparison.
        bound: for a bound, its relation and value (``"<= 0.01"``), else "".
        unit: the check's unit, "" if unstated.
    """

    name: str
    error: float
    tol: float
    passed: bool
    value: float | None = None
    margin: float | None = None
    bound: str = ""
    unit: str = ""

    @classmethod
    def of(cls, c: Any) -> CheckCell:
        """The cell of a sim.checks.Check."""
        if c.relation == "=":
            return cls(c.name, float(c.error), float(c.tol), bool(c.passed), unit=c.unit)
        margin = None if c.margin is None else float(c.margin)
        return cls(c.name, float(c.error), float(c.tol), bool(c.passed), float(c.simulated),
                   margin, f"{c.relation} {float(c.analytic):g}", c.unit)


@dataclass
class Row:
    """What one episode produced.

    Attributes:
        index: the episode's number (its seed is (seed, index)).
        status: PASSED, FAILED, INFEASIBLE or ERROR.
        redraws: draws refused before this one.
        values: drawn key -> value (every key of the plan, and what the defaults drew).
        checks: a CheckCell (name, error, tol, passed, and a bound's measured value and
            margin) of each check, in the exercise's order.
        metrics: name -> number (vectors flattened as name.0, name.1, ...).
        reason: why there are no checks (infeasible, or the failure), else None.
    """

    index: int
    status: str
    redraws: int = 0
    values: dict[str, Any] = field(default_factory=dict)
    checks: list[CheckCell] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)
    reason: str | None = None

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return self.status == PASSED


@dataclass(frozen=True)
class Spec:
    """Everything a worker needs to draw and run episodes (plain, picklable data).

    Attributes:
        data: the scenario's mapping (as its file holds it, defaults not filled).
        full: the same with every default filled (sim.distributions.full_mapping).
        source: the scenario file (for messages).
        plan: the draws.
        seed: the sweep's seed.
        law: the law under test (a sim.law spec string), or None for the scenario's.
    """

    data: dict[str, Any]
    full: dict[str, Any]
    source: str
    plan: Plan
    seed: int
    law: str | None = None


def make_spec(scenario: Scenario, plan: Plan, *, seed: int, law: str | None) -> Spec:
    """The Spec of a sweep of ``scenario``."""
    data = scenario.model_dump(mode="json", exclude={"source", "sweep"}, exclude_defaults=True)
    data["name"] = scenario.name
    target, sep, cls = (law or "").rpartition(":")
    if sep and target.endswith(".py"):  # relative to this folder: so in any worker's too
        law = f"{Path(target).resolve()}:{cls}"
    return Spec(data=data, full=full_mapping(scenario), source=scenario.source, plan=plan,
                seed=seed, law=law)


def _flat(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            _flat(f"{prefix}.{i}", v, out)
    else:
        out[prefix] = value


def _changed(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """Leaves of ``after`` that differ from ``before`` (what a default draw changed)."""
    a: dict[str, Any] = {}
    b: dict[str, Any] = {}
    _flat("", before, a)
    _flat("", after, b)
    return {k: v for k, v in b.items() if k != "name" and a.get(k) != v}


def draw(spec: Spec, index: int, rng: np.random.Generator, base: Any) -> tuple[dict[str, Any],
                                                                              dict[str, Any]]:
    """One draw of episode ``index``: (its scenario mapping, the drawn values).

    ``base`` is the scenario (validated), for the exercise's default draws.
    """
    data = copy.deepcopy(spec.data)
    values: dict[str, Any] = {}
    if spec.plan.defaults:
        # A plug-in's variants raising is bad input naming its file and line (exit 2).
        with plugins.guard(base.exercise, "variants", source=base.source):
            drawn = draws.defaults(base)(data, base, rng)
        values.update(_changed(data, drawn))
        data = drawn
    fixed = spec.plan.grid_point(index)
    for key, dist in spec.plan.random:
        values[key] = dist.sample(rng)
    for key in spec.plan.keys:
        value = fixed[key] if key in fixed else values[key]
        values[key] = value
        set_key(data, key, value, spec.full)
    data["name"] = f"{spec.data['name']}_episode{index}"
    return data, values


def draw_feasible(spec: Spec, index: int, accept: Callable[[Any], Any]
                  ) -> tuple[Any, Any, int, dict[str, Any]] | Row:
    """Draw episode ``index`` until ``accept(scenario)`` takes it (raises no ScenarioError).

    Returns:
        (scenario, what accept returned, draws refused, drawn values), or the
        INFEASIBLE row when no draw was taken.
    """
    base = parse({**spec.data}, source=spec.source)
    rng = np.random.default_rng([spec.seed, index])
    tries = 1 if spec.plan.deterministic else MAX_DRAWS
    reason = ""
    values: dict[str, Any] = {}
    for attempt in range(tries):
        data, values = draw(spec, index, rng, base)
        try:
            scenario = parse(data, source=f"{spec.source}#episode{index}")
            return scenario, accept(scenario), attempt, values
        except ScenarioError as exc:
            reason = str(exc)
    return Row(index=index, status=INFEASIBLE, redraws=tries, values=values,
               reason=f"no feasible draw in {tries}: {reason}")


def run_episode(spec: Spec, index: int) -> Row:
    """Draw episode ``index`` (again while refused) and run it one step at a time.

    The run is sim.runner.run on the episode's scenario, no recording; a draw whose
    set-up the exercise refuses (ScenarioError before any step) is drawn again. A law or
    a simulation that fails makes a row with status ERROR and the reason.
    """
    failure: list[SimulationError] = []

    def accept(scenario: Scenario) -> Any:
        try:
            # No diagnosis: a sweep keeps the checks of many episodes, not advice on one.
            return runner.run(scenario, law=spec.law, diagnosis=False)
        except SimulationError as exc:
            failure.append(exc)
            return None

    got = draw_feasible(spec, index, accept)
    if isinstance(got, Row):
        return got
    _, result, redraws, values = got
    if result is None:
        return Row(index=index, status=ERROR, redraws=redraws, values=values,
                   reason=str(failure[-1]))
    return row_of(index, redraws, values, result.checks, result.metrics)


def row_of(index: int, redraws: int, values: dict[str, Any], checks: list[Any],
           metrics: dict[str, Any]) -> Row:
    """The row of a finished run from its checks (sim.checks.Check) and metrics."""
    flat: dict[str, float] = {}
    for name, value in metrics.items():
        a = np.asarray(value, dtype=float).ravel()
        if a.size == 1:
            flat[name] = float(a[0])
        else:
            flat.update({f"{name}.{i}": float(x) for i, x in enumerate(a)})
    cells = [CheckCell.of(c) for c in checks]
    status = PASSED if all(c.passed for c in cells) else FAILED
    return Row(index=index, status=status, redraws=redraws, values=values, checks=cells,
               metrics=flat)


def run_chunk(spec: Spec, indices: list[int]) -> list[Row]:
    """The rows of a chunk of episodes, in order (what a pool or Ray task runs)."""
    return [run_episode(spec, i) for i in indices]
