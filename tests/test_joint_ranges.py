"""Hinges wrap: unlimited unless a scenario gives them a range (params.joint_range)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from sim import runner
from sim.errors import ScenarioError
from sim.exercises.ex2.sweep import draw_episodes
from sim.model import build
from sim.scenario import parse
from tests.conftest import SCENARIOS

# Robot joints and whether the model limits them itself.
LIMITED = {"rpr": [False, True, False], "planar3r": [False, False, False],
           "pr_segment": [False, False]}


def _planar3r(**update):
    data = yaml.safe_load((SCENARIOS / "ex2_planar3r.yaml").read_text())
    data.update(update)
    return data


@pytest.mark.parametrize("name", sorted(LIMITED))
def test_only_the_rpr_prismatic_joint_is_limited(name):
    robot = build(name)
    assert [robot.joint_range(i) is not None for i in range(robot.n)] == LIMITED[name]
    if name == "rpr":
        assert robot.joint_range(1) == (0.0, robot.params.l2)


def test_planar3r_started_near_pi_runs_through_it_and_passes():
    """q1 = 3.0 rad, qdot1 = 1.6 rad/s: q_f,1 = 3 + 1.5 * 1.6 / 3 = 3.8 rad, past pi."""
    sc = parse(_planar3r(initial={"q": [3.0, -0.5, 0.8], "qdot": [1.6, -1.2, 2.0]}),
               source="wrap.yaml")
    result = runner.run(sc)
    assert result.passed, [(c.name, c.error) for c in result.checks if not c.passed]
    q1 = result.trajectory.q[:, 0]
    assert q1[0] == 3.0 and q1.max() > math.pi + 0.6
    checks = {c.name: c for c in result.checks}
    np.testing.assert_allclose(checks["q_f"].analytic[0], 3.8, atol=1e-12)
    # No joint-limit constraint ever acted: MuJoCo's constraint count stays 0.
    assert result.robot.model.njnt == 3 and not result.robot.model.jnt_limited.any()


def test_a_scenario_range_limits_the_hinge_and_refuses_the_motion():
    sc = _planar3r(initial={"q": [3.0, -0.5, 0.8], "qdot": [1.6, -1.2, 2.0]},
                   params={"joint_range": {"q1": [-math.pi, math.pi]}})
    with pytest.raises(ScenarioError, match=r"wrap\.yaml: initial\.qdot: the planned motion "
                                            r"leaves a joint range: item 0 \(q1\): expected a value in "
                                            r"\[-3\.14159, 3\.14159\], got 3\.8$"):
        runner.prepare(parse(sc, source="wrap.yaml"))
    robot = build("planar3r", {"joint_range": {"q2": [-1.0, 2.0]}})
    assert [robot.joint_range(i) for i in range(3)] == [None, (-1.0, 2.0), None]
    assert robot.model.jnt_limited.tolist() == [0, 1, 0]


def test_a_range_outside_the_initial_q_is_refused():
    sc = parse(_planar3r(params={"joint_range": {"q3": [-0.5, 0.5]}}), source="r.yaml")
    with pytest.raises(ScenarioError, match=r"r\.yaml: initial\.q: item 2 \(q3\): expected a "
                                            r"value in \[-0\.5, 0\.5\], got 0\.8"):
        runner.prepare(sc)


@pytest.mark.parametrize(("ranges", "message"), [
    ({"q9": [0, 1]}, r"params\.joint_range\.q9: unknown joint; expected one of q1, q2, q3"),
    ({"q2": [0.0, 0.9]}, r"params\.joint_range\.q2: expected a range inside the joint's own "
                         r"\[0, 0\.7\], got \[0, 0\.9\]"),
    ({"q1": [1.0, -1.0]}, r"params\.joint_range: q1: expected lower < upper, got \[1, -1\]"),
    ({"q1": [0.0]}, r"params\.joint_range\.q1: expected 2 numbers, got 1"),
])
def test_bad_ranges_are_one_line_naming_the_key(ranges, message):
    data = yaml.safe_load((SCENARIOS / "ex2_rpr.yaml").read_text())
    data["params"] = {**data.get("params", {}), "joint_range": ranges}
    with pytest.raises(ScenarioError, match=r"^x\.yaml: " + message) as info:
        runner.prepare(parse(data, source="x.yaml"))
    assert "\n" not in str(info.value)


def test_sweep_draws_unlimited_hinges_over_a_turn_and_keeps_the_prismatic_range():
    data = yaml.safe_load((SCENARIOS / "ex2_rpr.yaml").read_text())
    sc = parse(data, source="ex2_rpr.yaml")
    robot = runner.build_robot(sc)
    q0, _, exps, _ = draw_episodes(sc, robot, 300, seed=5)
    assert (np.abs(q0[:, [0, 2]]) <= math.pi).all()
    assert np.abs(q0[:, [0, 2]]).max() > 3.0  # the whole turn is drawn
    # Unlimited hinges never reject a draw; every path keeps q2 in [0, l2].
    for exp in exps:
        path = exp.predicted_path(np.linspace(0, exp.duration, 50))
        assert path[:, 1].min() >= 0.0 and path[:, 1].max() <= robot.params.l2
