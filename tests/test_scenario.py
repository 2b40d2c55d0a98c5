"""The scenario schema: valid files load, and every kind of bad input is named precisely."""

from __future__ import annotations

import pytest

from sim.errors import EXIT_BAD_INPUT, ScenarioError
from sim.scenario import load, parse

BASE = {
    "model": "planar3r",
    "initial": {"q": [0.1, 0.2, 0.3], "qdot": [0.5, -0.2, 0.1]},
    "controller": {"type": "stop_to_rest", "T": 1.5},
    "duration": 2.0,
}


def with_(**changes):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for path, value in changes.items():
        node = data
        *parents, last = path.split("__")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return data


def error_of(data, source="s.yaml") -> str:
    with pytest.raises(ScenarioError) as info:
        parse(data, source=source)
    assert info.value.exit_code == EXIT_BAD_INPUT
    return str(info.value)


def test_valid_scenario_loads_with_defaults():
    s = parse(BASE, source="dir/my_file.yaml")
    assert s.name == "my_file"
    assert s.timestep == 1e-3 and s.expect == "pass"
    assert s.robot_params.l == (0.5, 0.4, 0.3)
    assert s.n_steps == 2000


def test_params_override_only_the_given_symbols():
    s = parse(with_(model="pr_segment", params={"L": 1.2, "B": [0.4, 1.1]}), source="s.yaml")
    p = s.robot_params
    assert (p.L, p.B, p.d2, p.A) == (1.2, (0.4, 1.1), 0.6, (0.7, 2.0))


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (with_(contoller={"type": "stop_to_rest"}),
         "s.yaml: contoller: unknown key (did you mean 'controller'?)"),
        (with_(controller__TT=1), "controller.TT: unknown key (did you mean 'T'?)"),
        (with_(params={"m": [1, -2, 3]}), "params.m: item 1: expected a positive number, got -2.0"),
        (with_(model="pr_segment", params={"m1": -15}), "params.m1: Input should be greater than 0, got -15"),
        (with_(model="pr_segment", params={"B": [1, 2, 3]}), "params.B: expected 2 numbers, got 3"),
        (with_(model="pr_segment", params={"Ls": 1}), "params.Ls: unknown key (did you mean 'L'?)"),
        (with_(model="scara"), "model: unknown model 'scara'; expected one of rpr, planar3r, "
                               "pr_segment, or {mjcf: FILE.xml, plane: xy | xz}"),
        (with_(controller={"type": "pid"}), "controller: unknown controller type 'pid'"),
        (with_(controller={"T": 1}), "controller: missing 'type'"),
        (with_(controller__T=0), "controller.T: Input should be greater than 0, got 0"),
        (with_(duration=float("nan")), "duration: Input should be a finite number"),
        (with_(timestep=-1e-3), "timestep: Input should be greater than 0"),
        (with_(initial={"q": [0, "a", 0]}), "initial.q: item 1: expected a number, got 'a'"),
        (with_(initial={"q": [0, float("inf"), 0]}), "initial.q: item 1: expected a finite number"),
        (with_(obstacle={"center": [0, 0], "radius": 0}), "obstacle: a section of exercise ex1 "
             "(controller types min_energy_velocity, min_energy_velocity_avoid), not of exercise ex2"),
        (with_(duration=None), "duration: Input should be a valid number"),
    ],
)
def test_bad_input_names_file_key_and_expectation(data, expected):
    message = error_of(data)
    assert message.startswith("s.yaml: ")
    assert expected in message
    assert "\n" not in message


def test_all_errors_are_reported_at_once():
    message = error_of(with_(duration=-1, controller__T=-2, params={"g0": -9.81}))
    assert "duration:" in message and "controller.T:" in message and "params.g0:" in message


def test_duration_must_be_whole_number_of_timesteps():
    assert "duration: expected a whole number of timesteps" in error_of(with_(duration=0.0015))


def test_control_period_must_be_multiple_of_timestep():
    message = error_of(with_(control_period=0.0025))
    assert "control_period: expected a whole multiple of timestep 0.001 s, got 0.0025 s" in message
    assert parse(with_(control_period=0.004), source="s.yaml").steps_per_control == 4


def test_top_level_must_be_a_mapping():
    assert "expected a mapping of keys at the top level, got list" in error_of([1, 2])


def test_not_yaml(write_scenario):
    path = write_scenario("model: [rpr\n  duration: 1\n")
    with pytest.raises(ScenarioError, match=r"scenario.yaml: line \d+, column \d+: not valid YAML"):
        load(path)


def test_yaml_tags_that_construct_objects_are_refused(write_scenario):
    path = write_scenario("model: !!python/object/apply:os.system ['echo hacked']\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load(path)


def test_missing_file():
    with pytest.raises(ScenarioError, match="nope.yaml: no such file"):
        load("nope.yaml")


def test_yaml_nan_and_inf_are_rejected(write_scenario):
    path = write_scenario("""
        model: planar3r
        params: {g0: .inf}
        controller: {type: stop_to_rest, T: .nan}
        duration: 1
    """)
    with pytest.raises(ScenarioError) as info:
        load(path)
    assert "params.g0: Input should be a finite number" in str(info.value)
    assert "controller.T: Input should be a finite number" in str(info.value)


def test_an_exercise_reads_its_own_config_and_params_typed():
    from sim.exercises.ex2.exercise import StopToRestConfig
    from sim.exercises.ex3.exercise import ConstrainedInverseDynamicsConfig
    from sim.params import Planar3RParams, PRSegmentParams

    s = parse(BASE, source="s.yaml")
    assert s.config_as(StopToRestConfig).T == 1.5
    assert s.params_as(Planar3RParams).l == (0.5, 0.4, 0.3)
    with pytest.raises(ScenarioError, match=r"s\.yaml: controller: expected a "
                                            r"ConstrainedInverseDynamicsConfig, got type 'stop_to_rest'"):
        s.config_as(ConstrainedInverseDynamicsConfig)
    with pytest.raises(ScenarioError, match=r"s\.yaml: model: expected a robot whose parameters "
                                            r"are PRSegmentParams, got planar3r \(Planar3RParams\)"):
        s.params_as(PRSegmentParams)
