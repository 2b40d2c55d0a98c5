"""Exercise 2's episodes of a sweep, as its Experiments on one compiled robot.

A sweep of exercise 2 that draws only the initial state and T runs in sim.batched's
summaries-only mode (batched.py: ``summarizes``, ``Summaries``): every episode at once
on ``mujoco.batch``, the law vectorized, each episode summarized step by step for the
exercise's checks (Experiment.checks_from), so no trajectory is stored. The
one-at-a-time loop (sim.runner / sim.loop) stays the reference: the tests hold the two
to 1e-9, with the episodes drawn here as every backend draws them.
"""

from __future__ import annotations

import numpy as np

from sim.errors import ScenarioError
from sim.exercises.ex2.exercise import Experiment
from sim.model import Robot
from sim.scenario import Initial, Scenario
from sim.sweep import episodes
from sim.sweep.run import episodes_of


def episode_scenario(scenario: Scenario, q0: np.ndarray, qdot0: np.ndarray) -> Scenario:
    """The scenario with its initial state replaced (same everything else)."""
    initial = Initial(q=tuple(float(v) for v in q0), qdot=tuple(float(v) for v in qdot0))
    return scenario.model_copy(update={"initial": initial})


def draw_episodes(
    scenario: Scenario, robot: Robot, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray, list[Experiment], int]:
    """N random initial states of the sweep section, and their validated experiments.

    Episode i is drawn as every backend draws it (sim.sweep.episodes, seed (seed, i)).

    Returns:
        (q0 (N, n), qdot0 (N, n), experiments, number of rejected draws).

    Raises:
        ScenarioError: a bad section, or an episode with no feasible draw.
    """
    spec = episodes.make_spec(scenario, episodes_of(scenario, robot), seed=seed, law=None)
    exps: list[Experiment] = []
    rejected = 0
    for i in range(n):
        got = episodes.draw_feasible(spec, i, lambda sc: Experiment(sc, robot))
        if isinstance(got, episodes.Row):
            raise ScenarioError(got.reason or "no feasible draw", source=scenario.source,
                                key="sweep")
        exps.append(got[1])
        rejected += got[2]
    return (np.array([e.q0 for e in exps]), np.array([e.qdot0 for e in exps]), exps, rejected)
