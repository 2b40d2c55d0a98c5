"""Clearance H_obs of the robot body from a circular obstacle, eq. (7), and its gradient.

The body is the union of the links taken as thin rods (segments, as in the exam). The
distance from a segment to the disc of centre c and radius r is the distance from the
segment to c minus r; here it is kept *signed*: equal to eq. (7) while the robot is
clear of the obstacle, negative by the depth of overlap when a rod crosses the disc
(eq. (7) would then be 0 and say nothing about how deep).

Gradient, eq. (8) with erratum E3 (no factor 1/2)::

    grad H_obs(q) = (da/dq)^T (a - P_obs) / ||a - P_obs||,

where a is the closest point of the body, held fixed on its link. Within one link this
is exact even when the closest point slides along the rod or reaches its end (the
distance to a segment is C^1 off the segment). It is *not* differentiable where the
closest link changes (two links equally close): there, as in footnote 2, the gradient
is taken by central differences of H_obs, which are bounded by construction (H_obs is
Lipschitz, |dH/dq_i| <= max ||da/dq_i||), so the command stays bounded across a switch.

No MuJoCo here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.analytic import rpr
from sim.params import RPRParams

FEATURES = ("start", "interior", "end")
"""Where on its link the closest point lies."""

# Below this distance [m] from the centre the direction (a - c)/||a - c|| is undefined.
_EPS = 1e-12


@dataclass(frozen=True)
class Clearance:
    """The closest pair of the body and the obstacle, eq. (7).

    Attributes:
        value: H_obs [m], signed (negative: a rod overlaps the obstacle).
        link: index of the closest link (0, 1, 2).
        u: fraction along that link of the closest point a, in [0, 1].
        feature: "start", "interior" or "end" of the link.
        a: (2,) closest point of the body [m].
        b: (2,) closest point of the obstacle's boundary, P_obs + r (a - P_obs)/||a - P_obs|| [m].
        distances: (k,) signed clearance of each link [m].
        gap: second-smallest minus smallest of ``distances`` [m] (inf with one link).
        separation: distance between a and the closest point of the second-closest link [m]
            (0 when two links meet at the closest point; inf with one link).
        radius: r of the obstacle [m] (value + radius is ||a - P_obs||).
    """

    value: float
    link: int
    u: float
    feature: str
    a: np.ndarray
    b: np.ndarray
    distances: np.ndarray
    gap: float
    separation: float
    radius: float


def closest_on_segments(segments: np.ndarray, center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of each segment to a point.

    Args:
        segments: (..., 2, 2) segments [start/end, x/y] [m].
        center: (2,) the point [m].

    Returns:
        u (...,) fraction of the closest point along each segment, in [0, 1], and
        dist (...,) its distance to ``center`` [m].
    """
    s0, s1 = segments[..., 0, :], segments[..., 1, :]
    d = s1 - s0
    w = np.asarray(center, dtype=float) - s0
    dd = np.einsum("...i,...i->...", d, d)
    u = np.clip(np.einsum("...i,...i->...", w, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    a = s0 + u[..., None] * d
    return u, np.linalg.norm(a - center, axis=-1)


def clearance(segments: np.ndarray, center: np.ndarray, radius: float) -> Clearance:
    """H_obs, eq. (7), of a body made of segments (k, 2, 2) and a disc (center, radius)."""
    segments = np.asarray(segments, dtype=float)
    center = np.asarray(center, dtype=float)
    u, dist = closest_on_segments(segments, center)
    distances = dist - radius
    order = np.argsort(distances, kind="stable")
    link = int(order[0])
    points = segments[:, 0] + u[:, None] * (segments[:, 1] - segments[:, 0])  # (k, 2)
    a = points[link]
    gap = separation = math.inf
    if len(order) > 1:
        gap = float(distances[order[1]] - distances[link])
        separation = float(np.linalg.norm(points[order[1]] - a))
    ul = float(u[link])
    n = a - center
    norm = float(np.linalg.norm(n))
    b = center + radius * (n / norm if norm > _EPS else np.zeros(2))
    feature = "start" if ul <= 0.0 else "end" if ul >= 1.0 else "interior"
    return Clearance(value=float(distances[link]), link=link, u=ul, feature=feature, a=a, b=b,
                     distances=distances, gap=gap, separation=separation, radius=float(radius))


def min_clearance(segments: np.ndarray, center: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """H_obs over a batch of bodies: segments (N, k, 2, 2) -> values (N,), closest links (N,)."""
    _, dist = closest_on_segments(np.asarray(segments, dtype=float), np.asarray(center, float))
    distances = dist - radius  # (N, k): axis +1 is axis -1, an equivalent mutant
    return distances.min(axis=-1), distances.argmin(axis=-1)  # pragma: no mutate


def gradient(point_jac: np.ndarray, a: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Eq. (8) with erratum E3: (da/dq)^T (a - P_obs) / ||a - P_obs||.

    Args:
        point_jac: (2, n) Jacobian of the closest point a, held fixed on its link.
        a: (2,) the closest point [m].
        center: (2,) P_obs [m].

    Returns:
        (n,) gradient of H_obs.
    """
    n = np.asarray(a, dtype=float) - np.asarray(center, dtype=float)
    return np.asarray(point_jac).T @ (n / np.linalg.norm(n))


def gradient_fd(h: Callable[[np.ndarray], float], q: np.ndarray, step: float) -> np.ndarray:
    """Central differences of H_obs (footnote 2): (H(q + step e_i) - H(q - step e_i)) / 2 step."""
    q = np.asarray(q, dtype=float)
    out = np.empty(len(q))
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = step
        out[i] = (h(q + e) - h(q - e)) / (2.0 * step)
    return out


def is_switch(c: Clearance, previous_a: np.ndarray | None, switch_tol: float) -> bool:
    """Whether the closest feature is switching, so that eq. (8) does not apply.

    True when the closest point jumped by more than ``switch_tol`` [m] since the previous
    evaluation (``previous_a``, None: no history), when two links are within
    ``switch_tol`` of each other at points more than ``switch_tol`` apart, or when the
    closest point is the obstacle's centre (no direction).
    """
    if previous_a is not None and float(np.linalg.norm(c.a - previous_a)) > switch_tol:
        return True
    if c.gap < switch_tol and c.separation > switch_tol:
        return True
    return c.value + c.radius <= _EPS


def rpr_clearance(p: RPRParams, q: np.ndarray, center: np.ndarray, radius: float) -> Clearance:
    """H_obs(q) of the RPR's three links, eq. (7)."""
    return clearance(rpr.link_segments(p, q), center, radius)


def rpr_gradient(
    p: RPRParams,
    q: np.ndarray,
    center: np.ndarray,
    radius: float,
    *,
    previous_a: np.ndarray | None = None,
    switch_tol: float = 1e-3,
    fd_step: float = 1e-3,
) -> tuple[np.ndarray, Clearance, bool]:
    """grad_q H_obs(q) of the RPR: eq. (8) (E3), or central differences at a switch.

    Args:
        p: robot parameters.
        q: (3,) joint positions [rad, m, rad].
        center: (2,) P_obs [m].
        radius: r [m].
        previous_a: (2,) closest point at the previous evaluation [m] (None: no history).
        switch_tol: closest-point jump, or tie between links, that counts as a switch [m].
        fd_step: step of the central differences [rad | m].

    Returns:
        (3,) gradient, the Clearance at q, and whether the finite differences were used.
    """
    c = rpr_clearance(p, q, center, radius)
    if is_switch(c, previous_a, switch_tol):
        def h(x: np.ndarray) -> float:
            return rpr_clearance(p, x, center, radius).value
        return gradient_fd(h, q, fd_step), c, True
    jac = rpr.point_jacobian(p, q, c.link, c.u)
    return gradient(jac, c.a, center), c, False
