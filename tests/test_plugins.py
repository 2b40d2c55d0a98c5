"""Robots and exercises from outside the package: the registries, plug-in files, entry points.

The plug-in package examples/plugin_2r (a 2R arm and a computed-torque tracking exercise)
is installed by path into a temporary folder and run through the CLI and gymnasium, in
processes of their own; no file of sim/ or controllers/ names it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import sim
from sim import exercises, robots
from sim.errors import ScenarioError
from sim.scenario import load, parse
from tests.conftest import SCENARIOS

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = ROOT / "examples" / "plugin_2r"
DATA = Path(__file__).resolve().parent / "data"
EX2 = SCENARIOS / "ex2_planar3r.yaml"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The plug-in package installed (pip, by path) into a folder of its own."""
    target = tmp_path_factory.mktemp("site")
    source = tmp_path_factory.mktemp("src") / "plugin_2r"  # pip builds in the source tree
    shutil.copytree(PLUGIN, source, ignore=shutil.ignore_patterns("build", "logs", "*.egg-info"))
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--target", str(target), str(source)],
                   check=True, capture_output=True, timeout=300)
    env = {**os.environ, "PYTHONPATH": str(target)}
    return env


def _run(args, env, cwd=PLUGIN):
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


# ``testbed ARGS`` (sim.cli.main) for each ARGS of argv[1] (JSON), in one fresh interpreter:
# each command's status, stdout and stderr, as JSON. The plug-in's entry points are found
# as in a process of their own (they load when a registry is first read, in this
# interpreter), and the interpreter's start and the testbed's imports are paid once, not
# once a command.
_COMMANDS = """
import contextlib, io, json, sys

from sim.cli import main

ends = []
for args in json.loads(sys.argv[1]):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    ends.append((code, out.getvalue(), err.getvalue()))
print(json.dumps(ends))
"""


def _commands(*commands: list[str], env) -> list[subprocess.CompletedProcess]:
    """Each ``testbed`` command of ``commands``, run one after another in one interpreter."""
    proc = _run([sys.executable, "-c", _COMMANDS, json.dumps(commands)], env)
    assert proc.returncode == 0, proc.stderr
    return [subprocess.CompletedProcess(args, code, out, err)
            for args, (code, out, err) in zip(commands, json.loads(proc.stdout), strict=True)]


def test_plugin_package_runs_through_testbed_run_and_check(installed, tmp_path):
    # The console command itself, in a process of its own.
    res = _run([sys.executable, "-m", "sim", "run", "testbed_2r/scenarios/tracking.yaml",
                "--no-log"], installed)
    assert res.returncode == 0, res.stderr
    assert "tracking: passed" in res.stdout
    assert "error_dynamics" in res.stdout and "qddot_0" in res.stdout
    derive, check, wrong = _commands(
        ["derive", "two_r", "--check"],
        ["check", "testbed_2r/scenarios", "--no-log"],
        # The wrong law named on the command line fails the check that names what is wrong.
        ["run", "testbed_2r/scenarios/tracking.yaml", "--no-log",
         "--law", "testbed_2r/wrong_laws.py:SwappedGains"], env=installed)
    assert derive.returncode == 0 and "M_derived" in derive.stdout, derive.stdout + derive.stderr
    assert check.returncode == 0, check.stdout + check.stderr
    assert "2 scenarios: 2 as expected, 0 not" in check.stdout
    res = wrong
    assert res.returncode == 1
    row = next(line for line in res.stdout.splitlines() if line.startswith("error_dynamics "))
    assert row.split()[1:3] == ["NO", "requirement"], res.stdout
    # The plug-in declares the terms of its law: the swapped gains are read as two factors.
    assert "- M_Kd_edot: the term M Kd edot of (CT) has an extra factor 5" in res.stdout, \
        res.stdout
    assert "- M_Kp_e: the term M Kp e of (CT) has an extra factor 0.2" in res.stdout


def test_plugin_environment_through_gymnasium_make(installed):
    code = (
        "import warnings, gymnasium as gym\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "env = gym.make('testbed_2r:testbed/TwoRTracking-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "obs, r, term, trunc, info = env.step(env.action_space.sample())\n"
        "assert obs.shape == (5,) and r < 0, (obs, r)\n"
        "import sim.envs\n"  # the entry points register it too, with the built-in ones
        "assert 'testbed/StopToRest-v0' in gym.registry\n"
        "with warnings.catch_warnings():\n"
        "    warnings.simplefilter('error')\n"
        "    check_env(gym.make('testbed/TwoRTracking-v0').unwrapped)\n"
        "print('ok')\n")
    res = _run([sys.executable, "-c", code], installed, cwd=ROOT)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_no_file_of_the_package_names_the_plugin():
    for folder in ("sim", "controllers"):
        for path in (ROOT / folder).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            assert "two_r" not in text and "computed_torque" not in text, path


@pytest.fixture
def plugin_in_process(monkeypatch):
    """The plug-in's records registered in this process (as its entry points would)."""
    monkeypatch.syspath_prepend(str(PLUGIN))
    from testbed_2r.exercise import EXERCISE
    from testbed_2r.robot import ROBOT

    robots.register(ROBOT)
    exercises.register(EXERCISE)
    yield
    exercises.unregister(EXERCISE.name)
    robots.unregister(ROBOT.name)


@pytest.mark.parametrize(("law", "failing"), [
    (None, []),
    ("testbed_2r/wrong_laws.py:NoBias", ["error_dynamics", "qddot_0"]),
    ("testbed_2r/wrong_laws.py:NoFeedforward", ["error_dynamics"]),
    ("testbed_2r/wrong_laws.py:SwappedGains", ["error_dynamics", "qddot_0"]),
])
def test_plugin_checks_fail_exactly_for_the_wrong_laws(plugin_in_process, law, failing):
    result = sim.run(PLUGIN / "testbed_2r" / "scenarios" / "tracking.yaml",
                     law=None if law is None else str(PLUGIN / law))
    assert sorted(result.failed_checks) == failing


def test_plugin_error_dynamics_check_is_tight(plugin_in_process):
    # The reference law stays within a third of the bound; the closed form is the
    # continuous solution, so a finer step brings the run closer (O(h)).
    coarse = sim.run(PLUGIN / "testbed_2r" / "scenarios" / "tracking.yaml")
    fine = sim.run(PLUGIN / "testbed_2r" / "scenarios" / "tracking.yaml", overrides={"timestep": 2.5e-4})
    e_coarse = coarse.check("error_dynamics").simulated
    e_fine = fine.check("error_dynamics").simulated
    assert e_coarse < 0.5 * coarse.check("error_dynamics").analytic
    assert 0.4 < e_fine / e_coarse < 0.6


def test_an_exercise_section_belongs_to_its_exercise(plugin_in_process, tmp_path):
    data = yaml.safe_load(EX2.read_text())
    data["reference"] = {"offset": [0, 0, 0], "amplitude": [0, 0, 0], "frequency": [1, 1, 1]}
    with pytest.raises(ScenarioError, match="reference: a section of exercise tracking"):
        parse(data, source=str(tmp_path / "s.yaml"))


def test_the_builtin_3r_again_from_data_in_a_plugin_file(tmp_path):
    data = yaml.safe_load(EX2.read_text())
    data.update(model="planar3r_again", plugins=[str(DATA / "plugin_3r_again.py")])
    path = tmp_path / "again.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        again = sim.run(path)
        same = sim.run(EX2)
    finally:
        robots.unregister("planar3r_again")
    assert again.as_expected and not again.failed_checks
    np.testing.assert_array_equal(again.trajectory.q, same.trajectory.q)
    np.testing.assert_array_equal(again.trajectory.ctrl, same.trajectory.ctrl)


def test_a_plugin_file_that_fails_names_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("x = 1\nraise RuntimeError('no robot here')\n")
    data = {**yaml.safe_load(EX2.read_text()), "plugins": ["bad.py"]}
    with pytest.raises(ScenarioError) as info:
        parse(data, source=str(tmp_path / "s.yaml"))
    assert "plugins.0: cannot import" in str(info.value) and "(line 2)" in str(info.value)
    data["plugins"] = ["missing.py"]
    with pytest.raises(ScenarioError, match="plugins.0: no such file"):
        parse(data, source=str(tmp_path / "s.yaml"))


def test_a_plain_mjcf_robot_runs_exercise_2(tmp_path):
    data = yaml.safe_load(EX2.read_text())
    data["model"] = {"mjcf": str(PLUGIN / "testbed_2r" / "two_r.xml"), "plane": "xz"}
    data["initial"] = {"q": [0.1, -0.2], "qdot": [0.5, -0.4]}
    data["controller"].pop("A_max", None)
    data.pop("sweep", None)
    path = tmp_path / "mjcf.yaml"
    path.write_text(yaml.safe_dump(data))
    scenario = load(path)
    assert scenario.robot.name == "two_r" and scenario.robot.plane_axes == (0, 2)
    assert scenario.robot.joints == ("q1", "q2")
    result = sim.run(scenario)
    assert not result.failed_checks, result.table()
    with pytest.raises(ScenarioError, match="params.l1: unknown key"):
        parse({**data, "params": {"l1": 0.5}}, source=str(path))


def test_registering_a_taken_name_or_type_is_refused(plugin_in_process):
    from testbed_2r.exercise import EXERCISE
    from testbed_2r.robot import ROBOT

    with pytest.raises(ValueError, match="registered already"):
        robots.register(robots.RobotDefinition(**{**ROBOT.__dict__, "joints": ("a",)}))
    stolen = exercises.Exercise(name="other", title="", controllers=EXERCISE.controllers,
                                experiment=EXERCISE.experiment)
    with pytest.raises(ValueError, match="belongs to exercise 'tracking' already"):
        exercises.register(stolen)


def test_schema_is_assembled_from_the_registry(plugin_in_process):
    assert "computed_torque" in exercises.controller_types()
    ex1 = exercises.find("min_energy_velocity")
    assert ex1 is not None and set(ex1.sections) == {"task", "obstacle"}
    s = load(PLUGIN / "testbed_2r" / "scenarios" / "tracking.yaml")
    assert s.exercise.name == "tracking" and s.section("reference").frequency == (0.5, 0.8)
    assert s.section("task") is None


def test_a_registered_robot_gets_model_checks_from_its_description(plugin_in_process,
                                                                   symbolic_cache, monkeypatch):
    import dataclasses

    from testbed_2r.description import TWO_R

    from sim.symbolic.model_check import model_checks

    checks = model_checks("two_r", {"l1": 0.7, "m2": 2.5}, n=10)
    assert [c.name for c in checks] == ["p_derived", "J_derived", "M_derived", "c_derived",
                                        "g_derived"]
    assert all(c.passed and c.kind == "model" for c in checks)
    # A description that gets link 2's inertia wrong (about the joint, not the centre):
    # M fails; p, J, g have no inertia in them and c none of a constant one.
    body = dataclasses.replace(TWO_R.bodies[1], inertia="m2*l2**2/3")
    wrong = dataclasses.replace(TWO_R, bodies=(TWO_R.bodies[0], body))
    monkeypatch.setattr("testbed_2r.description.TWO_R", wrong)
    failed = [c.name for c in model_checks("two_r", n=5) if not c.passed]
    assert failed == ["M_derived"]
