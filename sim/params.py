"""The exam's symbols for each robot, as validated, immutable parameter sets.

Each robot of the registry (sim.robots) names its class here. Defaults are the exam's
data; a scenario overrides any of them under ``params``.
Units: lengths [m], masses [kg], inertias [kg m^2], gravity [m/s^2], forces [N],
torques [N m].
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator

# A strictly positive, finite number.
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


def _numbers(n: int | None, *, positive: bool = False):
    """A validator for a list of ``n`` finite numbers (any length when ``n`` is None)."""

    def check(value: Any) -> tuple[float, ...]:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
            raise ValueError(f"expected a list of {'' if n is None else f'{n} '}numbers, got {value!r}")
        if n is not None and len(value) != n:
            raise ValueError(f"expected {n} numbers, got {len(value)}")
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"item {i}: expected a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"item {i}: expected a finite number, got {v}")
            if positive and v <= 0:
                raise ValueError(f"item {i}: expected a positive number, got {v}")
            out.append(v)
        return tuple(out)

    return BeforeValidator(check)


# Tuples of finite numbers with plain messages ("expected 2 numbers, got 3").
Vec2 = Annotated[tuple[float, ...], _numbers(2)]
Vec3 = Annotated[tuple[float, ...], _numbers(3)]
VecN = Annotated[tuple[float, ...], _numbers(None)]
PosVec2 = Annotated[tuple[float, ...], _numbers(2, positive=True)]
PosVec3 = Annotated[tuple[float, ...], _numbers(3, positive=True)]
PosVecN = Annotated[tuple[float, ...], _numbers(None, positive=True)]


class RobotParams(BaseModel):
    """Keys every robot's parameter set has (a plug-in robot's schema subclasses it)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Joint limits by joint name, (lower, upper) [rad | m]. A hinge without one is
    # unlimited: it wraps through +/- pi, as in the exam's closed forms. A joint the model
    # limits itself (the RPR's prismatic q2, [0, l2]) only takes a range inside its own.
    joint_range: dict[str, Vec2] = Field(default_factory=dict)

    @field_validator("joint_range")
    @classmethod
    def _lower_below_upper(cls, ranges: dict[str, tuple[float, ...]]) -> dict[str, tuple[float, ...]]:
        for name, (lo, hi) in ranges.items():
            if not lo < hi:
                raise ValueError(f"{name}: expected lower < upper, got [{lo:g}, {hi:g}]")
        return ranges


class RPRParams(RobotParams):
    """Planar RPR of exercise 1, on a horizontal plane; links are uniform thin rods."""

    l1: Positive = 0.45  # [m] link 1 length
    l2: Positive = 0.7  # [m] link 2 length (it spans q2 - l2 ... q2)
    l3: Positive = 0.35  # [m] link 3 length
    m1: Positive = 10.0  # [kg]
    m2: Positive = 10.0  # [kg]
    m3: Positive = 4.0  # [kg]
    mp: NonNegative = 2.0  # [kg] payload mass at P
    Ip: NonNegative = 0.01  # [kg m^2] payload inertia about the plane normal
    # Actuator limits of the low-level loop, per joint [N, N, N m]; None: unlimited.
    tau_max: PosVec3 | None = None


class PRSegmentParams(RobotParams):
    """Vertical PR of exercise 3 whose end effector is held on the line through A and B."""

    L: Positive = 1.0  # [m] link 2 length, joint 2 to P
    d2: Positive = 0.6  # [m] joint 2 to the link 2 centre of mass
    m1: Positive = 15.0  # [kg] prismatic carriage
    m2: Positive = 8.0  # [kg] link 2
    I2: Positive = 1.2  # [kg m^2] link 2 barycentric inertia
    g0: NonNegative = 9.81  # [m/s^2]
    A: Vec2 = (0.7, 2.0)  # [m] segment start, exam (x, y) with y vertical
    B: Vec2 = (0.5, 1.0)  # [m] segment end
    tau_max: PosVec2 | None = None  # [N, N m]


class Planar3RParams(RobotParams):
    """Arm of n revolute joints in the vertical plane, uniform rods (exercise 2)."""

    l: PosVec3 = (0.5, 0.4, 0.3)  # [m] link lengths  # noqa: E741
    m: PosVec3 = (4.0, 3.0, 2.0)  # [kg] link masses
    g0: NonNegative = 9.81  # [m/s^2]
    tau_max: PosVec3 | None = None  # [N m]


class MjcfParams(RobotParams):
    """A robot from a plain MJCF file (``model: {mjcf: FILE, plane: ...}``).

    Its numbers are the file's; only joint ranges are set from the scenario.
    """
