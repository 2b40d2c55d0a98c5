"""The planar 2R arm: its MJCF file and its parameters, as one record of the testbed's registry."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sim.params import NonNegative, Positive, PosVec2, RobotParams
from sim.robots import RobotDefinition, motor_limits

MJCF = Path(__file__).resolve().parent / "two_r.xml"


class TwoRParams(RobotParams):
    """The 2R's symbols; defaults are two_r.xml's numbers."""

    l1: Positive = 0.6  # [m] link 1 length
    l2: Positive = 0.5  # [m] link 2 length
    m1: Positive = 2.0  # [kg]
    m2: Positive = 1.5  # [kg]
    g0: NonNegative = 9.81  # [m/s^2]
    tau_max: PosVec2 | None = None  # [N m] motor limits; None: unlimited


def spec(p: TwoRParams) -> Any:
    """two_r.xml with the parameters written into it."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(MJCF))
    spec.option.gravity = [0, 0, -p.g0]
    for i, (length, mass) in enumerate(((p.l1, p.m1), (p.l2, p.m2)), start=1):
        body = spec.body(f"link{i}")
        body.mass = mass
        body.ipos = [length / 2, 0, 0]
        inertia = mass * length**2 / 12
        body.inertia = [1e-6 * inertia, inertia, inertia]
        spec.geom(f"link{i}_geom").fromto = [0, 0, 0, length, 0, 0]
    spec.body("link2").pos = [p.l1, 0, 0]
    spec.site("ee").pos = [p.l2, 0, 0]
    motor_limits(spec, ("tau1", "tau2"), p.tau_max)
    return spec


ROBOT = RobotDefinition(
    name="two_r",
    params=TwoRParams,
    spec=spec,
    joints=("q1", "q2"),
    actuators=("tau1", "tau2"),
    plane="xz",
    home=(0.0, 0.0),
    description="testbed_2r.description:TWO_R",
    source=str(MJCF),
    doc="planar 2R arm in the vertical plane (plug-in example)",
)
