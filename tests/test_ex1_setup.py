"""Exercise 1's set-up refusals, at the experiment (no CLI, no step): fast twins.

tests/test_robustness.py runs the same cases through ``testbed run`` (exit 2, nothing
written); here each is ``runner.prepare`` of the scenario, with the key and the words of
the message, and the edge beside it that must be accepted: a body just outside the
obstacle, a line just inside the reach, a line whose nearest point to the base lies
inside its time interval.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from sim import runner
from sim.analytic import rpr
from sim.errors import ScenarioError
from sim.params import RPRParams
from sim.scenario import parse

QBAR = [math.pi / 4, 0.25, -math.pi / 4]
EX1 = {"model": "rpr", "initial": {"q": QBAR},
       "obstacle": {"center": [0.1 + 0.45 * math.sqrt(2), -0.1], "radius": 0.05},
       "task": {"pdot_d": [1.0, -1.0]},
       "controller": {"type": "min_energy_velocity_avoid", "alpha": 1.0},
       "duration": 0.001, "timestep": 0.001}
P0 = rpr.fk(RPRParams(), np.array(QBAR))
R_MIN, R_MAX = rpr.reach(RPRParams(), (0.0, RPRParams().l2))


def prepare(**changes):
    doc = copy.deepcopy(EX1)
    for key, value in changes.items():
        *parents, last = key.split("__")
        node = doc
        for p in parents:
            node = node[p]
        node[last] = value
    return runner.prepare(parse(doc, source="ex1.yaml")).experiment


def refused(key: str, words: str, **changes) -> str:
    with pytest.raises(ScenarioError) as info:
        prepare(**changes)
    assert info.value.key == key and words in str(info.value), str(info.value)
    return str(info.value)


def _link2_point(u: float) -> list[float]:
    pts = rpr.link_points(RPRParams(), np.array(QBAR))
    return (pts[2] + u * (pts[3] - pts[2])).tolist()


def test_a_body_that_starts_in_the_obstacle_is_refused():
    refused("initial.q", "got H_obs = -0.01 m: link 2 starts inside it",
            obstacle__center=_link2_point(0.0), obstacle__radius=0.01)
    refused("initial.q", "expected the robot's body outside the obstacle at t = 0",
            obstacle__center=_link2_point(0.3))
    # 0.1 mm into the disc is inside; 0.1 mm away is outside.
    along = np.subtract(_link2_point(1.0), _link2_point(0.0))
    normal = np.array([-along[1], along[0]]) / np.linalg.norm(along)  # normal to link 2
    on = np.array(_link2_point(0.5))
    refused("initial.q", "got H_obs = -0.0001 m", obstacle__radius=0.02,
            obstacle__center=(on + 0.0199 * normal).tolist())
    prepare(obstacle__center=(on + 0.0201 * normal).tolist(), obstacle__radius=0.02)


@pytest.mark.parametrize(("margin", "accepted"), [(-1e-3, True), (1e-3, False)])
def test_the_far_end_of_the_line_is_checked_against_the_outer_radius(margin, accepted):
    v = (R_MAX + margin - np.linalg.norm(P0)) / 0.5 * P0 / np.linalg.norm(P0)
    if accepted:
        prepare(task__pdot_d=v.tolist(), duration=0.5)
    else:
        msg = refused("task.pdot_d", "got |p_d(0.5 s)| = ", task__pdot_d=v.tolist(), duration=0.5)
        assert f"|p| <= {R_MAX:.4g} m" in msg


def test_the_nearest_point_to_the_base_is_checked_against_the_inner_radius():
    # Through the base and out the other side: |p_d| is least (0) halfway, at t = 0.5 s.
    msg = refused("task.pdot_d", "got |p_d(0.5 s)| = 0 m", task__pdot_d=(-2 * P0).tolist(),
                  duration=1.0, obstacle__center=[5.0, 5.0])
    assert f"{R_MIN:.4g} m <= |p|" in msg
    # Ending at the base at t = 1 s: the nearest point is the end.
    refused("task.pdot_d", "got |p_d(1 s)| = 0 m", task__pdot_d=(-P0).tolist(), duration=1.0,
            obstacle__center=[5.0, 5.0])
    # Passing the base 5 cm off, nearest at the foot of the perpendicular from the base:
    # 0.05 m < R_MIN = 0.1 m.
    side = np.array([-P0[1], P0[0]]) / np.linalg.norm(P0)
    v = -2 * P0 + 0.1 * side
    t = -float(P0 @ v) / float(v @ v)
    r = float(np.linalg.norm(P0 + t * v))
    assert 0.45 < t < 0.5 and 0.04 < r < 0.05
    refused("task.pdot_d", f"got |p_d({t:.4g} s)| = {r:.4g} m", task__pdot_d=v.tolist(),
            duration=1.0, obstacle__center=[5.0, 5.0])
    # Stopping short of the base, 0.2 m from it: inside the reach all along.
    v = -(1 - 0.2 / np.linalg.norm(P0)) * P0
    prepare(task__pdot_d=v.tolist(), duration=1.0, obstacle__center=[5.0, 5.0])


def test_a_line_that_stands_still_is_accepted():
    assert prepare(task__pdot_d=[0.0, 0.0], duration=0.5).pdot_d.tolist() == [0.0, 0.0]


@pytest.mark.parametrize(("changes", "key", "words"), [
    ({"controller__kv": 1001.0}, "controller.kv",
     "expected kv * control period <= 1 (first-order, no overshoot), got 1001 * 0.001 s = 1"),
    ({"model": "planar3r", "initial": {"q": [0.1, 0.2, 0.3]}}, "model",
     "expected model rpr for controller min_energy_velocity_avoid, got planar3r"),
])
def test_set_up_refusals_name_the_key(changes, key, words):
    refused(key, words, **changes)
    if key == "controller.kv":
        prepare(controller__kv=1000.0)
