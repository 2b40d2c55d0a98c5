"""The testbed command: exit statuses, one-line messages, JSON on stdout and nothing else."""

from __future__ import annotations

import json

import pytest

GOOD = """
    model: planar3r
    initial: {q: [0.1, 0.2, 0.3], qdot: [0.5, -0.4, 0.3]}
    controller: {type: stop_to_rest, T: 0.5}
    duration: 0.6
    timestep: 0.001
"""


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (GOOD.replace("controller:", "controler:"), "controler: unknown key (did you mean 'controller'?)"),
        (GOOD.replace("model: planar3r", "model: planar3r\n    params: {m: [4, -3, 2]}"),
         "params.m: item 1: expected a positive number"),
        (GOOD.replace("[0.1, 0.2, 0.3]", "[0.1, 0.2]"), "initial.q: expected 3 numbers, got 2"),
        (GOOD.replace("[0.1, 0.2, 0.3]", "[0.1, 4.0, 0.3]").replace(
            "model: planar3r", "model: planar3r\n    params: {joint_range: {q2: [-3.14, 3.14]}}"),
         "initial.q: item 1 (q2): expected a value in [-3.14, 3.14], got 4"),
        (GOOD.replace("planar3r", "scara"), "model: unknown model 'scara'; expected one of rpr"),
        (GOOD.replace("stop_to_rest", "pid"), "controller: unknown controller type 'pid'"),
        ("model: [rpr\n", "not valid YAML"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_file_and_key(write_scenario, cli, text, key):
    # In-process (sim.cli.main, as the console script calls it): what is checked is the
    # status and the streams; the console script in its own process is test_exit_codes'.
    path = write_scenario(text, name="bad.yaml")
    res = cli("run", path)
    assert res.code == 2
    assert res.out == ""
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.err
    assert lines[0].startswith(f"testbed: {path}: ")
    assert key in lines[0]


def test_missing_file_exits_2(cli):
    res = cli("run", "does/not/exist.yaml")
    assert res.code == 2 and "does/not/exist.yaml: no such file" in res.err


def test_json_output_is_one_object(write_scenario, cli):
    res = cli("run", write_scenario(GOOD), "--json", "--no-log")
    data = json.loads(res.out)
    assert set(data) >= {"scenario", "passed", "checks", "metrics", "expect"}
    assert data["scenario"] == "scenario" and isinstance(data["passed"], bool)
    for c in data["checks"]:
        assert set(c) >= {"name", "analytic", "simulated", "error", "tol", "passed"}
    assert res.code == (0 if data["passed"] else 1)


def test_table_lists_every_check(write_scenario, cli):
    path = write_scenario(GOOD)
    res = cli("run", path, "--no-log")
    data = json.loads(cli("run", path, "--json", "--no-log").out)
    for c in data["checks"]:
        assert c["name"] in res.out
    assert "analytic" in res.out and "simulated" in res.out and "tol" in res.out


def test_check_counts_expected_failures_as_good(tmp_path, cli):
    (tmp_path / "a.yaml").write_text(GOOD)
    (tmp_path / ".hidden.yaml").write_text("not: [valid")
    res = cli("check", tmp_path, "--no-log")
    assert "1 scenarios: 1 as expected, 0 not" in res.out
    assert res.code == 0


def test_check_reports_bad_files_and_exits_2(tmp_path, cli):
    (tmp_path / "a.yaml").write_text(GOOD)
    (tmp_path / "b.yaml").write_text(GOOD.replace("duration", "duraton"))
    res = cli("check", tmp_path, "--no-log")
    assert res.code == 2
    assert "ERROR  b.yaml" in res.out and "duraton: unknown key" in res.out


def test_check_of_a_missing_folder_exits_2(cli):
    assert cli("check", "no_such_folder").code == 2


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_error_before_or_after_the_subcommand(write_scenario, cli, where):
    from sim.errors import ScenarioError

    path = write_scenario(GOOD.replace("duration", "duraton"))
    args = ["--debug", "run", path] if where == "before" else ["run", path, "--debug"]
    with pytest.raises(ScenarioError, match="duraton: unknown key"):
        cli(*args)
