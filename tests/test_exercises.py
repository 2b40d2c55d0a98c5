"""Every registered exercise, the plug-in's included, through the same steps (dm_control style).

Each exercise: its scenarios load and one of them runs to the verdict it expects; its
batched form (where it has one) gives the loop's trajectory; its variants are drawn,
seeded and valid; its environments pass gymnasium's checker. The exercise is found by
its record alone, so a new one is tested by being registered.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env

from sim import batched, exercises, resources, runner
from sim.grading import variants
from sim.scenario import Scenario, load
from tests.conftest import plugin_registered

PLUGIN_PARAM = "plugin_2r"  # the example plug-in, registered in this process


@pytest.fixture(params=[*exercises.exam_exercises(), PLUGIN_PARAM])
def exercise(request, monkeypatch):
    """A registered exercise (the plug-in's registered here, as its entry points would)."""
    if request.param != PLUGIN_PARAM:
        yield exercises.get(request.param)
        return
    with plugin_registered(monkeypatch) as exercise:
        import testbed_2r  # noqa: F401 (registers its gymnasium environment)

        yield exercise


def _scenario_files(exercise: exercises.Exercise) -> list[Path]:
    folders = [resources.scenarios()]
    if exercise.source:  # a plug-in's scenarios sit beside its exercise module
        folders.append(Path(exercise.source).parent / "scenarios")
    return sorted(p for folder in folders for p in folder.glob("*.yaml"))


def scenarios_of(exercise: exercises.Exercise) -> list[Scenario]:
    """The scenario files of ``exercise``, validated (those of other exercises left out)."""
    out = []
    for path in _scenario_files(exercise):
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        if exercises.find(data["controller"]["type"]) == exercise:
            out.append(load(path))
    return out


def _shortest(exercise: exercises.Exercise) -> Scenario:
    return min(scenarios_of(exercise), key=lambda s: (s.n_steps, s.name))


def test_its_scenarios_load_and_one_runs_to_its_expected_verdict(exercise):
    found = scenarios_of(exercise)
    assert found, f"no scenario of exercise {exercise.name}"
    assert all(s.exercise == exercise for s in found)
    sc = _shortest(exercise)
    result = runner.run(sc)
    assert sorted(result.failed_checks) == sorted(sc.expected_failures), sc.name
    assert result.checks, sc.name


def test_its_batched_form_gives_the_loops_trajectory(exercise):
    if exercise.batched is None:
        pytest.skip(f"exercise {exercise.name} has no batched form")
    sc = next(s for s in sorted(scenarios_of(exercise), key=lambda s: s.n_steps)
              if batched.supports(s))
    ref = runner.run(sc).trajectory
    got = batched.trajectories([sc], nthread=1)[0]
    for field in ("q", "qdot", "ctrl", "qacc", "command"):
        np.testing.assert_allclose(getattr(got, field), getattr(ref, field), rtol=0, atol=1e-9,
                                   err_msg=f"{sc.name}: {field}")
    assert got.signals.keys() == ref.signals.keys()


def test_its_variants_are_seeded_valid_and_vary_the_scenario(exercise):
    if exercise.variants is None:
        pytest.skip(f"exercise {exercise.name} has no variants")
    sc = _shortest(exercise)
    data = yaml.safe_load(Path(sc.source).read_text(encoding="utf-8"))
    a = variants.draw(data, sc, n=2, seed=3)
    b = variants.draw(data, sc, n=2, seed=3)
    assert len(a.scenarios) == 3 and all(s.exercise == exercise for s in a.scenarios)
    assert a.data == b.data  # same seed, same variants
    assert a.data[1] != a.data[0] and a.data[1] != a.data[2]


def test_its_environments_pass_gymnasiums_checker(exercise):
    if not exercise.environments:
        pytest.skip(f"exercise {exercise.name} has no environment")
    for env_id, env in exercise.environments.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=env.entry_point,
                         vector_entry_point=env.vector_entry_point)
        made = gym.make(env_id)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(made.unwrapped)
        made.close()
