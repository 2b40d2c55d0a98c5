"""The files a user starts from: ``testbed examples``, ``testbed new law``, ``testbed new plugin``."""

from __future__ import annotations

import ast
import re
import sys

import pytest

from sim import exercises, resources, robots, runner, scaffold
from sim.scenario import load

BUILTIN = ("ex1", "ex2", "ex3")


def _tree(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_examples_copies_the_packaged_scenarios_sweeps_and_submissions(cli, tmp_path):
    r = cli("examples", "demo")
    assert r.code == 0, r.err
    demo = tmp_path / "demo"
    packaged = {("scenarios" / rel): data for rel, data in _tree(resources.scenarios()).items()
                if rel.suffix == ".yaml"}
    packaged |= {("submissions" / rel): data for rel, data in _tree(resources.submissions()).items()
                 if rel.suffix == ".py"}
    assert _tree(demo) == packaged
    assert any(p.parts[:2] == ("scenarios", "sweeps") for p in packaged)
    assert f"{len(packaged)} files in demo" in r.out
    # The copy runs: its scenarios load from their new folder.
    assert load(demo / "scenarios" / "ex3.yaml").name == "ex3"


def test_examples_writes_nothing_when_a_file_exists(cli, tmp_path):
    (tmp_path / "demo" / "submissions").mkdir(parents=True)
    mine = tmp_path / "demo" / "submissions" / "correct.py"
    mine.write_text("# my own edits\n")
    r = cli("examples", "demo")
    assert r.code == 2
    assert r.err.strip().splitlines() == [
        f"testbed: {mine.relative_to(tmp_path)}: exists already; expected a new file "
        "(nothing was written)"]
    assert mine.read_text() == "# my own edits\n"
    assert not (tmp_path / "demo" / "scenarios").exists()


@pytest.mark.parametrize("exercise", BUILTIN)
def test_new_law_lists_every_setup_key_and_runs_to_a_failing_verdict(cli, tmp_path, exercise):
    r = cli("new", "law", exercise, "my_law.py")
    assert r.code == 0, r.err
    text = (tmp_path / "my_law.py").read_text()
    ast.parse(text)
    scenario = scaffold.scenario_of(exercise)
    assert scenario is not None and f"testbed run {scenario} --law my_law.py:Law" in r.out
    # Every key of the setup the exercise hands a law, and every field of each section.
    exp = runner.prepare(load(scenario)).experiment
    for key, value in exp.setup.items():
        assert f'setup["{key}"]' in text, key
        for field in value if isinstance(value, dict) else ():
            assert re.search(rf"^\s+{re.escape(field)}: ", text, re.M), (key, field)
    # Units from the schema's comments, and the MuJoCo 4 calls a law needs.
    assert "[s] MuJoCo's timestep" in text
    assert "mujoco.mj_fullM(model, data, self.M)" in text and "data.qfrc_bias" in text
    assert "mujoco.mj_jacSite(model, data, self.J, None, self.site)" in text
    assert "data.qM" not in text.replace("no data.qM", "")
    assert max(map(len, text.splitlines())) <= 88
    # Run as written: a clear failing verdict (exit 1), never a crash (2 or 3).
    r = cli("run", scenario, "--law", "my_law.py:Law", "--no-log")
    assert r.code == 1, r.err
    assert "FAILED" in r.out and r.err == ""


def test_new_law_shows_the_units_of_the_exercise_sections():
    text = scaffold.law_text("ex1")
    assert re.search(r"^\s+pdot_d: \[.*\]  \[m/s\]", text, re.M)
    assert re.search(r"^\s+kv: 200.0  \[1/s\] bandwidth", text, re.M)


def test_field_comments_read_trailing_and_preceding_comments():
    from sim.params import RPRParams

    notes = scaffold.field_comments(RPRParams)
    assert notes["l1"] == "[m] link 1 length"
    assert notes["tau_max"].startswith("Actuator limits of the low-level loop")
    assert notes["joint_range"].startswith("Joint limits by joint name")


@pytest.mark.parametrize(("args", "message"), [
    (("new", "law", "ex9", "x.py"), "EXERCISE: unknown exercise 'ex9'; expected one of ex1, ex2, ex3"),
    (("new", "law", "ex3", "x.txt"), "FILE: expected a .py file name, got 'x.txt'"),
    (("new", "plugin", "My-Arm", "plug"), "NAME: expected a package name"),
    (("new", "plugin", "class", "plug"), "NAME: expected a package name"),
])
def test_new_refuses_bad_names_in_one_line_and_writes_nothing(cli, tmp_path, args, message):
    r = cli(*args)
    assert r.code == 2
    assert len(r.err.strip().splitlines()) == 1 and message in r.err
    assert list(tmp_path.iterdir()) == []


def test_new_law_never_overwrites(cli, tmp_path):
    (tmp_path / "my_law.py").write_text("mine\n")
    r = cli("new", "law", "ex2", "my_law.py")
    assert r.code == 2 and "my_law.py: exists already" in r.err
    assert (tmp_path / "my_law.py").read_text() == "mine\n"


def test_new_law_of_another_exercises_scenario_is_refused(cli):
    r = cli("new", "law", "ex2", "x.py", "--scenario", resources.scenarios() / "ex3.yaml")
    assert r.code == 2 and "expected a scenario of exercise 'ex2', got one of 'ex3'" in r.err


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """``testbed new plugin demo_arm`` written into tmp_path/plug and registered in-process."""
    files = scaffold.new_plugin("demo_arm", tmp_path / "plug")
    monkeypatch.syspath_prepend(str(tmp_path / "plug"))
    from demo_arm.exercise import EXERCISE
    from demo_arm.robot import ROBOT

    robots.register(ROBOT)
    exercises.register(EXERCISE)
    yield tmp_path / "plug", files
    exercises.unregister(EXERCISE.name)
    robots.unregister(ROBOT.name)
    for name in [m for m in sys.modules if m == "demo_arm" or m.startswith("demo_arm.")]:
        del sys.modules[name]


def test_new_plugin_writes_a_package_whose_scenario_passes_and_a_wrong_law_fails(plugin):
    folder, files = plugin
    assert {p.relative_to(folder).as_posix() for p in files} == {
        "pyproject.toml", "README.md", "demo_arm/__init__.py", "demo_arm/arm.xml",
        "demo_arm/robot.py", "demo_arm/exercise.py", "demo_arm/law.py",
        "demo_arm/scenarios/demo_arm.yaml", "tests/test_demo_arm.py"}
    toml = (folder / "pyproject.toml").read_text()
    assert 'demo_arm_arm = "demo_arm.robot:ROBOT"' in toml
    assert 'demo_arm = "demo_arm.exercise:EXERCISE"' in toml
    scenario = folder / "demo_arm" / "scenarios" / "demo_arm.yaml"
    result = runner.run(scenario)
    assert result.passed, result.table()
    assert [c.name for c in result.checks] == ["error_dynamics", "qddot_0"]
    wrong = runner.run(scenario, law="demo_arm.law:NoBias")
    assert "error_dynamics" in wrong.failed_checks


def test_new_plugin_names_are_its_own(plugin):
    folder, _ = plugin
    # The scaffold's own files: not the bytecode Python writes beside them when imported.
    text = "".join(p.read_text() for p in folder.rglob("*")
                   if p.is_file() and "__pycache__" not in p.parts)
    assert "two_r" not in text and "testbed_2r" not in text
    assert "demo_arm_computed_torque" in text


def test_the_template_of_new_plugin_is_the_plugin_examples_exercise():
    """The template's exercise is examples/plugin_2r's with its names replaced (no drift)."""
    from tests.conftest import ROOT

    example = (ROOT / "examples" / "plugin_2r" / "testbed_2r" / "exercise.py").read_text()
    template = (resources.path("plugin_template", "NAME", "exercise.py.tmpl")).read_text()
    strip = re.compile(r".*(testbed_2r|\$\{name\}|two_r|computed_torque|Environment|tracking"
                       r"|^from sim.exercises import ).*\n", re.M)
    assert strip.sub("", example) == strip.sub("", template)


def test_check_with_no_folder_runs_the_packaged_scenarios(cli, tmp_path, monkeypatch):
    """``testbed check`` (make run) reads the package's folder, not ./scenarios."""
    from tests.conftest import SCENARIOS

    assert resources.scenarios() == SCENARIOS
    (tmp_path / "scenarios").mkdir()  # a folder of the working directory is not read
    (tmp_path / "scenarios" / "broken.yaml").write_text("not: [a scenario\n")
    packaged = tmp_path / "packaged"
    packaged.mkdir()
    (packaged / "ex2_rpr.yaml").write_bytes((SCENARIOS / "ex2_rpr.yaml").read_bytes())
    monkeypatch.setattr(resources, "scenarios", lambda: packaged)
    r = cli("check", "--no-log")
    assert r.code == 0, r.out + r.err
    assert r.out.splitlines() == ["ok   ex2_rpr: 7/7 checks pass", "1 scenarios: 1 as expected, 0 not"]
