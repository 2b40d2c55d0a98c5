"""Robot descriptions: the chain of a planar robot as data, in the exam's symbols.

A description says what the MJCF file of a robot says, in symbols instead of numbers:
for each body, its origin in the parent's frame (MJCF ``body pos``), its joint (type and
axis in the body frame, at the body's origin), its mass, centre of mass (``inertial
pos``) and inertia about the plane's normal through the centre of mass; the named points
(the end effector P first); the plane the robot moves in and the direction of gravity;
and, for a constrained robot, the constraint. Every expression is a string in the
exam's symbols, so that a description is plain data: it hashes (the cache key of its
derivation), prints and can later be the record of a robot registry.

Restrictions, which the exam's robots meet: a serial chain, bodies without rotation
(no ``quat``), joints at their body's origin, revolute axes along the plane's normal,
prismatic axes and all positions in the plane.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sim import robots
from sim.errors import ScenarioError
from sim.plugins import attribute


@dataclass(frozen=True)
class Param:
    """One exam symbol and where its value is in the robot's parameter set (sim.params).

    Attributes:
        name: the symbol as written in formulas (``l1``, ``xA``...).
        field: the field of the sim.params class that holds the value.
        index: the entry of a tuple field (``A[0]`` is ``xA``), None for a scalar.
        assumption: sympy assumption of the symbol: "positive", "nonnegative" or "real".
    """

    name: str
    field: str
    index: int | None = None
    assumption: str = "positive"


@dataclass(frozen=True)
class Joint:
    """A joint at its body's origin.

    Attributes:
        name: the MJCF joint's name (also the coordinate's name: q1, q2, ...).
        type: "revolute" or "prismatic".
        axis: (3,) axis in the body frame, as in MJCF.
    """

    name: str
    type: str
    axis: tuple[float, float, float]


@dataclass(frozen=True)
class Body:
    """A rigid body of the chain, child of the body before it (the first: of the world).

    Attributes:
        name: the MJCF body's name.
        pos: (3,) origin in the parent's frame [m], expressions.
        joint: its joint, or None for a body welded to its parent (a payload).
        mass: mass [kg], expression.
        com: (3,) centre of mass in the body frame [m], expressions.
        inertia: inertia about the plane's normal through the centre of mass [kg m^2].
    """

    name: str
    pos: tuple[str, str, str]
    joint: Joint | None
    mass: str
    com: tuple[str, str, str]
    inertia: str


@dataclass(frozen=True)
class Point:
    """A point fixed on a body (an MJCF site, or a point a formula names).

    Attributes:
        name: "P" for the end effector, or the exam's letter (A: link 2's lower end).
        body: the body it is fixed on.
        pos: (3,) position in the body frame [m], expressions.
    """

    name: str
    body: str
    pos: tuple[str, str, str]


@dataclass(frozen=True)
class LineConstraint:
    """Point ``point`` held on the line through A and B, as eq. (18) writes it.

    k(p) = (p_y - y_B)/(y_A - y_B) - (p_x - x_B)/(x_A - x_B) and h(q) = k(f(q)) (19).

    Attributes:
        point: the constrained point.
        a: (x_A, y_A), expressions.
        b: (x_B, y_B), expressions.
        D: the row completing A(q) to an invertible matrix (21), expressions.
    """

    point: str
    a: tuple[str, str]
    b: tuple[str, str]
    D: tuple[str, ...]


@dataclass(frozen=True)
class RobotDescription:
    """A planar serial robot, in the exam's symbols.

    Attributes:
        name: the robot's name (its MJCF file is mjcf/<name>.xml).
        plane: the world axes of the exam's planar (x, y): ("x", "y") or ("x", "z").
        gravity: the symbol of gravity's magnitude, acting along minus the plane's second
            axis; None on a horizontal plane.
        params: the exam's symbols of the robot and where their values are.
        bodies: the chain, from the base.
        points: named points; the first is the end effector P.
        constraint: a line constraint on a point, or None.
    """

    name: str
    plane: tuple[str, str]
    gravity: str | None
    params: tuple[Param, ...]
    bodies: tuple[Body, ...]
    points: tuple[Point, ...]
    constraint: LineConstraint | None = None

    @property
    def joints(self) -> tuple[Joint, ...]:
        """The joints in chain order."""
        return tuple(b.joint for b in self.bodies if b.joint is not None)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the description (the cache key's core)."""
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def values(self, params: Any) -> dict[str, float]:
        """The value of each symbol, from a sim.params instance or a mapping.

        A mapping may give symbol names (``{"xA": 0.7}``) or the parameter set's fields
        (``{"A": [0.7, 2.0]}``); missing values keep the exam's data. A robot that has no
        parameter set in sim.params takes a mapping with every symbol.

        Raises:
            ScenarioError: a key that is neither a symbol nor a field (key ``params.<k>``).
        """
        if self.name not in robots.names():  # a robot without a parameter set: symbols only
            given = dict(params or {})
            missing = [p.name for p in self.params if p.name not in given]
            unknown = sorted(set(given) - {p.name for p in self.params})
            if missing or unknown:
                key = unknown[0] if unknown else missing[0]
                raise ScenarioError(f"expected a value for each of {', '.join(p.name for p in self.params)}"
                                    f" and nothing else", key=f"params.{key}")
            return {p.name: float(given[p.name]) for p in self.params}
        cls = robots.get(self.name).params
        if isinstance(params, cls):
            obj = params
        else:
            given = dict(params or {})
            fields: dict[str, Any] = {}
            by_symbol = {p.name: p for p in self.params}
            for key, value in given.items():
                if key in by_symbol and by_symbol[key].index is not None:
                    p = by_symbol[key]
                    current = list(fields.get(p.field, getattr(cls(), p.field)))
                    current[p.index] = value  # type: ignore[index]
                    fields[p.field] = current
                elif key in by_symbol or key in cls.model_fields:
                    fields[by_symbol[key].field if key in by_symbol else key] = value
                else:
                    raise ScenarioError(f"unknown symbol {key!r} of {self.name}; expected one of "
                                        f"{', '.join(by_symbol)}", key=f"params.{key}")
            obj = cls.model_validate(fields)
        out = {}
        for p in self.params:
            v = getattr(obj, p.field)
            out[p.name] = float(v if p.index is None else v[p.index])
        return out


# --- the exam's robots ------------------------------------------------------------------

_Z = (0.0, 0.0, 1.0)
_MINUS_Y = (0.0, -1.0, 0.0)

RPR = RobotDescription(
    name="rpr",
    plane=("x", "y"),
    gravity=None,  # a horizontal plane (exercise 1)
    params=tuple(Param(s, s, assumption="nonnegative" if s in ("mp", "Ip") else "positive")
                 for s in ("l1", "l2", "l3", "m1", "m2", "m3", "mp", "Ip")),
    bodies=(
        Body("link1", ("0", "0", "0"), Joint("q1", "revolute", _Z),
             "m1", ("l1/2", "0", "0"), "m1*l1**2/12"),
        # Link 2 slides through the end of link 1, along link 1's normal; it spans q2 - l2 .. q2.
        Body("link2", ("l1", "0", "0"), Joint("q2", "prismatic", (0.0, 1.0, 0.0)),
             "m2", ("0", "-l2/2", "0"), "m2*l2**2/12"),
        Body("link3", ("0", "0", "0"), Joint("q3", "revolute", _Z),
             "m3", ("l3/2", "0", "0"), "m3*l3**2/12"),
        Body("payload", ("l3", "0", "0"), None, "mp", ("0", "0", "0"), "Ip"),
    ),
    points=(Point("P", "payload", ("0", "0", "0")),
            Point("A", "link2", ("0", "-l2", "0"))),  # link 2's lower end (Fig. 3)
)

PLANAR3R = RobotDescription(
    name="planar3r",
    plane=("x", "z"),
    gravity="g0",
    params=(*(Param(f"l{i + 1}", "l", i) for i in range(3)),
            *(Param(f"m{i + 1}", "m", i) for i in range(3)),
            Param("g0", "g0", assumption="nonnegative")),
    bodies=(
        Body("link1", ("0", "0", "0"), Joint("q1", "revolute", _MINUS_Y),
             "m1", ("l1/2", "0", "0"), "m1*l1**2/12"),
        Body("link2", ("l1", "0", "0"), Joint("q2", "revolute", _MINUS_Y),
             "m2", ("l2/2", "0", "0"), "m2*l2**2/12"),
        Body("link3", ("l2", "0", "0"), Joint("q3", "revolute", _MINUS_Y),
             "m3", ("l3/2", "0", "0"), "m3*l3**2/12"),
    ),
    points=(Point("P", "link3", ("l3", "0", "0")),),
)

PR_SEGMENT = RobotDescription(
    name="pr_segment",
    plane=("x", "z"),
    gravity="g0",
    params=(Param("L", "L"), Param("d2", "d2"), Param("m1", "m1"), Param("m2", "m2"),
            Param("I2", "I2"), Param("g0", "g0", assumption="nonnegative"),
            Param("xA", "A", 0, "real"), Param("yA", "A", 1, "real"),
            Param("xB", "B", 0, "real"), Param("yB", "B", 1, "real")),
    bodies=(
        Body("carriage", ("0", "0", "0"), Joint("q1", "prismatic", _Z),
             "m1", ("0", "0", "0"), "0"),
        Body("link2", ("0", "0", "0"), Joint("q2", "revolute", _MINUS_Y),
             "m2", ("d2", "0", "0"), "I2"),
    ),
    points=(Point("P", "link2", ("L", "0", "0")),),
    constraint=LineConstraint("P", ("xA", "yA"), ("xB", "yB"), D=("0", "yA - yB")),
)

DESCRIPTIONS: Mapping[str, RobotDescription] = {
    d.name: d for d in (RPR, PLANAR3R, PR_SEGMENT)}
"""The exam's robots by name."""


def description(name: str) -> RobotDescription:
    """The description of robot ``name``: its registry record's (sim.robots), else the exam's.

    Raises:
        ScenarioError: unknown robot, or a robot with no description (key ``model``).
    """
    if name in robots.names():
        desc = robots.get(name).description

        desc = attribute(desc)  # "module:NAME" is imported on first use
        if isinstance(desc, RobotDescription):
            return desc
    try:
        return DESCRIPTIONS[name]
    except KeyError:
        known = list(dict.fromkeys([*DESCRIPTIONS,
                                    *(r for r in robots.names() if robots.get(r).description)]))
        what = "no description of robot" if name in robots.names() else "unknown model"
        raise ScenarioError(f"{what} {name!r}; expected one of {', '.join(known)}",
                            key="model") from None
