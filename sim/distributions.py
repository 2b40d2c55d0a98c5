"""The ``sweep:`` section of a scenario: one distribution per dotted scenario key.

A key is a dotted path into the scenario file, as ``testbed run``'s overrides are
(``params.m2``, ``controller.T``, ``task.pdot_d``), and a trailing whole number picks
one item of a vector (``params.B.1`` is y_B, ``initial.q.0`` is q1,
``obstacle.center.0`` is the obstacle's x)::

    sweep:
      params.B.0: {uniform: [0.4, 0.6]}              # [m] x_B uniform in [lo, hi]
      params.B.1: {grid: {from: 0.8, to: 1.2, n: 5}}  # [m] 5 values, ends included
      params.m2: {normal: {mean: 8.0, sd: 0.5}}       # [kg]
      controller.timing: {choice: [path_cubic, q2_cubic]}
      defaults: true      # first draw the exercise's defaults (testbed grade's variants)
      qdot_max: [2, 2, 2] # exercise 2: q0 uniform in the joint ranges, qdot0_i in +-qdot_max_i

Grids make a product: with grids of n1 and n2 values, episode i takes point
i mod (n1 n2) of it (the first grid's value changing fastest); the random keys are
drawn for each episode. The forms are checked when the scenario is loaded (``Sweep``
in sim.scenario calls ``check_form``); whether each key exists in the scenario is
checked when a sweep starts (``plan``), naming ``sweep.<key>``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.errors import ScenarioError

if TYPE_CHECKING:
    from sim.scenario import Scenario

# Names of the section that are not scenario keys.
RESERVED = ("qdot_max", "defaults")
FORMS = "{uniform: [lo, hi]}, {choice: [...]}, {grid: {from, to, n}} or {normal: {mean, sd}}"


@dataclass(frozen=True)
class Uniform:
    """Uniform in [lo, hi]."""

    lo: float
    hi: float

    def sample(self, rng: np.random.Generator) -> float:
        """One draw."""
        return float(rng.uniform(self.lo, self.hi))


@dataclass(frozen=True)
class Normal:
    """Normal with mean and standard deviation sd."""

    mean: float
    sd: float

    def sample(self, rng: np.random.Generator) -> float:
        """One draw."""
        return float(rng.normal(self.mean, self.sd))


@dataclass(frozen=True)
class Choice:
    """One of the values, each as likely."""

    values: tuple[Any, ...]

    def sample(self, rng: np.random.Generator) -> Any:
        """One draw."""
        return self.values[int(rng.integers(len(self.values)))]


@dataclass(frozen=True)
class Grid:
    """n values evenly spaced from ``start`` to ``stop``, both included."""

    start: float
    stop: float
    n: int

    def values(self) -> list[float]:
        """The grid's values."""
        return [float(v) for v in np.linspace(self.start, self.stop, self.n)]


Distribution = Uniform | Normal | Choice | Grid


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def check_form(key: str, spec: Any) -> Distribution:
    """The distribution a section entry names.

    Raises:
        ValueError: not one of the forms, with the key and what was expected.
    """
    if not isinstance(key, str) or "." not in key:
        raise ValueError(f"{key}: expected a dotted scenario key (params.m2, params.B.1, "
                         f"initial.q.0) or one of {', '.join(RESERVED)}, got {key!r}")
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ValueError(f"{key}: expected one of {FORMS}, got {spec!r}")
    (form, arg), = spec.items()
    if form == "uniform":
        nums = [_number(v) for v in arg] if isinstance(arg, list) and len(arg) == 2 else None
        if nums is None or None in nums or not nums[0] < nums[1]:  # type: ignore[operator]
            raise ValueError(f"{key}: expected uniform: [lo, hi] with finite lo < hi, got {arg!r}")
        return Uniform(float(nums[0]), float(nums[1]))  # type: ignore[arg-type]
    if form == "normal":
        mean = _number(arg.get("mean")) if isinstance(arg, Mapping) else None
        sd = _number(arg.get("sd")) if isinstance(arg, Mapping) else None
        if (mean is None or sd is None or sd <= 0 or not isinstance(arg, Mapping)
                or set(arg) != {"mean", "sd"}):
            raise ValueError(f"{key}: expected normal: {{mean, sd}} with finite numbers, sd > 0, "
                             f"got {arg!r}")
        return Normal(mean, sd)
    if form == "choice":
        if not isinstance(arg, list) or not arg:
            raise ValueError(f"{key}: expected choice: [values...], at least one, got {arg!r}")
        return Choice(tuple(arg))
    if form == "grid":
        ok = isinstance(arg, Mapping) and set(arg) == {"from", "to", "n"}
        lo = _number(arg.get("from")) if ok else None
        hi = _number(arg.get("to")) if ok else None
        n = arg.get("n") if ok else None
        if lo is None or hi is None or not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ValueError(f"{key}: expected grid: {{from, to, n}} with finite numbers and a "
                             f"whole n >= 1, got {arg!r}")
        return Grid(lo, hi, n)
    raise ValueError(f"{key}: unknown distribution {form!r}; expected one of {FORMS}")


# --- dotted keys in a scenario mapping ------------------------------------------------


def _parts(key: str) -> list[str | int]:
    return [int(p) if p.isdigit() else p for p in key.split(".")]


def get_key(data: Any, key: str) -> Any:
    """The value at dotted ``key`` (an integer part indexes a list).

    Raises:
        KeyError: no such key (the message says which part is missing).
    """
    node = data
    for part in _parts(key):
        if isinstance(part, int):
            if not isinstance(node, list | tuple) or not 0 <= part < len(node):
                size = len(node) if isinstance(node, list | tuple) else "not a vector"
                raise KeyError(f"item {part} of a vector of {size}")
            node = node[part]
        else:
            if not isinstance(node, Mapping) or part not in node or node[part] is None:
                raise KeyError(f"no key {part!r} there")
            node = node[part]
    return node


def set_key(data: dict[str, Any], key: str, value: Any, full: Mapping[str, Any]) -> None:
    """Set dotted ``key`` of ``data`` in place; sections missing from ``data`` come from ``full``.

    ``full`` is the scenario with every default filled (``plan``): a key the file leaves
    at its default (``params.m2`` of a file without ``params.m2``) is set all the same.
    """
    parts = _parts(key)
    node: Any = data
    full_node: Any = full
    for part in parts[:-1]:
        full_node = full_node[part]
        child = node[part] if isinstance(node, list) else node.get(part)  # type: ignore[index]
        if child is None:
            child = copy.deepcopy(full_node)
            node[part] = child
        elif isinstance(child, tuple):
            child = node[part] = list(child)
        node = child
    node[parts[-1]] = value


# --- the plan of a sweep ---------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    """How episode i is drawn: the section's distributions and the grids' product.

    Attributes:
        keys: the drawn dotted keys, in the section's order (the results' columns).
        random: key -> distribution of the random keys.
        grids: key -> grid, in the section's order.
        defaults: draw the exercise's defaults first (sim.draws.defaults), then the keys.
        nominal: key -> the scenario's own value (the exam's point of a map).
    """

    keys: tuple[str, ...]
    random: tuple[tuple[str, Uniform | Normal | Choice], ...]
    grids: tuple[tuple[str, Grid], ...]
    defaults: bool
    nominal: tuple[tuple[str, Any], ...]

    @property
    def grid_size(self) -> int:
        """Points of the grids' product (1 without grids)."""
        return math.prod(g.n for _, g in self.grids)

    @property
    def deterministic(self) -> bool:
        """Episode i's values depend on i alone (nothing to draw again)."""
        return not self.random and not self.defaults

    def grid_point(self, index: int) -> dict[str, float]:
        """The grid values of episode ``index`` (the first grid changes fastest)."""
        out = {}
        rest = index % self.grid_size
        for key, g in self.grids:
            out[key] = g.values()[rest % g.n]
            rest //= g.n
        return out


def full_mapping(scenario: Scenario) -> dict[str, Any]:
    """The scenario as a mapping with every default filled, params included."""
    data = scenario.model_dump(mode="json", exclude={"source", "sweep"})
    data["params"] = scenario.robot_params.model_dump(mode="json")
    return data


def plan(scenario: Scenario, extra: Mapping[str, Any] | None = None) -> Plan:
    """The Plan of ``scenario``'s sweep section (plus ``extra`` entries, e.g. from qdot_max).

    Without a section, or with ``defaults: true``, the exercise's default draws are used.

    Raises:
        ScenarioError: a key that is not in the scenario (``sweep.<key>``), or a form the
            schema let through (a section built in Python).
    """
    section = scenario.sweep
    entries: dict[str, Any] = {}
    defaults = section is None
    if section is not None:
        entries.update({k: v for k, v in (section.model_extra or {}).items()})
        defaults = bool(section.defaults) or (not entries and section.qdot_max is None)
    entries.update(extra or {})
    full = full_mapping(scenario)
    random: list[tuple[str, Uniform | Normal | Choice]] = []
    grids: list[tuple[str, Grid]] = []
    nominal = []
    for key, spec in entries.items():
        try:
            dist = spec if isinstance(spec, Uniform | Normal | Choice | Grid) else check_form(key, spec)
        except ValueError as exc:
            raise ScenarioError(str(exc).split(": ", 1)[-1], source=scenario.source,
                                key=f"sweep.{key}") from None
        try:
            value = get_key(full, key)
        except KeyError as exc:
            raise ScenarioError(f"expected a key of this scenario ({exc.args[0]})",
                                source=scenario.source, key=f"sweep.{key}") from None
        if isinstance(value, Mapping | list):
            raise ScenarioError("expected a key of one value (a number, or an item of a vector: "
                                f"{key}.0), got a {'section' if isinstance(value, Mapping) else 'vector'}",
                                source=scenario.source, key=f"sweep.{key}")
        nominal.append((key, value))
        if isinstance(dist, Grid):
            grids.append((key, dist))
        else:
            random.append((key, dist))
    return Plan(keys=tuple(entries), random=tuple(random), grids=tuple(grids),
                defaults=defaults, nominal=tuple(nominal))
