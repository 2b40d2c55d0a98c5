"""One builder for planar chains of revolute (R) and prismatic (P) joints.

A chain is data: a list of links, each a joint and a uniform thin rod whose length and
mass are named parameters of the robot. The RPR of exercise 1, the 3R of exercise 2 and a
user's 2R are three PlanarChain values; :meth:`PlanarChain.spec` makes the MuJoCo model.

Geometry, in the plane's own (x, y) (the exam's axes; see sim.robots.PLANE_AXES):

- R: a hinge about the plane's normal at the link's start; the rod runs from there
  along the link's x for its length, and the next link starts at its end. q > 0 turns
  x towards y.
- P: a slide at the end of the previous link, along that link's x ("along") or its y
  ("normal"), limited to [0, length]; the rod spans q - length ... q along the slide
  (it passes through the previous link's end), and the next link starts at its tip.

Each rod carries its mass at mid-length with barycentric inertia m l^2 / 12 about the
plane normal; geoms are visual only. An optional payload (mass, inertia) sits at the
last link's end, where the site ``ee`` is. Actuators are motors ``tau1..taun`` on the
joints ``q1..qn``, limited by the parameter ``tau_max`` when it is set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from sim.robots import motor_limits

# Inertia about a thin rod's own axis, relative to the transverse one: it never enters
# planar motion, and MuJoCo needs every principal inertia positive (and A + B >= C).
AXIAL = 1e-6

# World axes of the plane's (x, y), and the hinge axis that turns x towards y.
_FRAMES = {
    "xy": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "xz": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)),
}


@dataclass(frozen=True)
class Link:
    """One joint and the rod it moves.

    Attributes:
        joint: "R" (hinge) or "P" (slide).
        length: the parameter holding the rod's length [m]: a field name ("l1") or a
            field and an item ("l.0").
        mass: the parameter holding its mass [kg].
        slide: for "P", the slide's direction in the previous link's frame.
    """

    joint: Literal["R", "P"]
    length: str
    mass: str
    slide: Literal["along", "normal"] = "along"


@dataclass(frozen=True)
class PlanarChain:
    """A planar serial chain as data.

    Attributes:
        name: the model's name.
        links: the links from the base out.
        plane: "xy" (horizontal, joint axes vertical) or "xz" (vertical).
        gravity: the parameter holding g0 [m/s^2] (gravity -g0 along world z), or None
            for MuJoCo's default (which does no work on an "xy" chain).
        payload: the parameters of a payload's (mass, inertia) at the end, or None.
        radius: capsule radius of the pictured rods [m].
    """

    name: str
    links: tuple[Link, ...]
    plane: Literal["xy", "xz"] = "xz"
    gravity: str | None = None
    payload: tuple[str, str] | None = None
    radius: float = 0.02

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names, base first."""
        return tuple(f"q{i}" for i in range(1, len(self.links) + 1))

    @property
    def prismatic(self) -> tuple[int, ...]:
        """Indices of the prismatic joints."""
        return tuple(i for i, link in enumerate(self.links) if link.joint == "P")

    @property
    def link_geoms(self) -> tuple[str, ...]:
        """Names of the links' capsule geoms, base first: each capsule's axis is its rod."""
        return tuple(f"link{i}_geom" for i in range(1, len(self.links) + 1))

    @property
    def actuators(self) -> tuple[str, ...]:
        """Actuator names, one motor per joint."""
        return tuple(f"tau{i}" for i in range(1, len(self.links) + 1))

    def spec(self, params: Any) -> Any:
        """The chain's mujoco.MjSpec with ``params`` applied."""
        import mujoco

        ex, ey, normal = _FRAMES[self.plane]
        spec = mujoco.MjSpec()
        spec.modelname = self.name
        spec.compiler.degree = False
        if self.gravity is not None:
            spec.option.gravity = [0.0, 0.0, -value(params, self.gravity)]
        link_rgba = [0.25, 0.45, 0.75, 1.0]
        world = spec.worldbody
        if self.plane == "xy":
            world.add_light(name="top", pos=[0, 0, 3], dir=[0, 0, -1])
            world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.01],
                           pos=[0, 0, -0.05], rgba=[0.92, 0.92, 0.92, 1], contype=0,
                           conaffinity=0)
        else:
            world.add_light(name="front", pos=[0, -3, 2], dir=[0, 1, -0.5])
            world.add_geom(name="base", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.04, 0.03, 0],
                           zaxis=list(normal), rgba=[0.4, 0.4, 0.45, 1], contype=0,
                           conaffinity=0, group=2)
        world.add_site(name="origin", pos=[0, 0, 0], size=[0.01, 0, 0])
        parent = world
        offset = (0.0, 0.0, 0.0)  # start of this link in the parent's frame
        for i, link in enumerate(self.links, start=1):
            length, mass = value(params, link.length), value(params, link.mass)
            body = parent.add_body(name=f"link{i}", pos=list(offset))
            rod_inertia = mass * length**2 / 12.0
            if link.joint == "R":
                body.add_joint(name=f"q{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(normal))
                direction = ex
                start, end = (0.0, 0.0, 0.0), _scale(ex, length)
                offset = end
            else:
                direction = ex if link.slide == "along" else ey
                body.add_joint(name=f"q{i}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(direction),
                               range=[0.0, length], limited=mujoco.mjtLimited.mjLIMITED_TRUE)
                start, end = _scale(direction, -length), (0.0, 0.0, 0.0)
                offset = (0.0, 0.0, 0.0)
            inertia = [rod_inertia] * 3
            inertia[direction.index(1.0)] = AXIAL * rod_inertia
            body.explicitinertial = True
            body.mass = mass
            body.inertia = inertia
            body.ipos = [(a + b) / 2.0 for a, b in zip(start, end, strict=True)]
            body.add_geom(name=self.link_geoms[i - 1], type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[*start, *end], size=[self.radius, 0, 0], rgba=link_rgba,
                          contype=0, conaffinity=0, group=2, density=0)
            parent = body
        tip = parent.add_body(name="payload", pos=list(offset)) if self.payload else parent
        if self.payload is not None:
            mp, ip = (value(params, k) for k in self.payload)
            # A massless payload is simply absent: MuJoCo accepts a zero-mass fixed body.
            tip.explicitinertial = True
            tip.mass = mp
            tip.inertia = [ip, ip, ip]
            tip.ipos = [0.0, 0.0, 0.0]
            tip.add_geom(name="payload_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.03, 0, 0],
                         rgba=[0.9, 0.6, 0.1, 1], contype=0, conaffinity=0, group=2, density=0)
            tip.add_site(name="ee", pos=[0, 0, 0], size=[0.01, 0, 0])
        else:
            tip.add_site(name="ee", pos=list(offset), size=[0.01, 0, 0])
        for joint, actuator in zip(self.joints, self.actuators, strict=True):
            spec.add_actuator(name=actuator, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor_limits(spec, self.actuators, getattr(params, "tau_max", None))
        return spec


def value(params: Any, key: str) -> float:
    """The number a chain's parameter key names: ``"l1"`` or ``"l.0"`` (item 0 of ``l``)."""
    name, _, item = key.partition(".")
    v = getattr(params, name)
    return float(v[int(item)] if item else v)


def _scale(v: tuple[float, float, float], s: float) -> tuple[float, float, float]:
    return (v[0] * s, v[1] * s, v[2] * s)


def check_chain(chain: PlanarChain) -> None:
    """Raise ValueError on a chain that cannot be built (no links, bad keys)."""
    if not chain.links:
        raise ValueError("expected at least one link")
    for link in chain.links:
        if link.joint not in ("R", "P"):
            raise ValueError(f"expected joint 'R' or 'P', got {link.joint!r}")
    if chain.plane not in _FRAMES:
        raise ValueError(f"expected plane 'xy' or 'xz', got {chain.plane!r}")
    if not math.isfinite(chain.radius) or chain.radius <= 0:
        raise ValueError("expected a positive radius")
