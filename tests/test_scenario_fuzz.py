"""Property-based: any YAML-shaped input either loads or is refused with a one-line ScenarioError."""

from __future__ import annotations

import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim import exercises, robots
from sim.errors import ScenarioError
from sim.scenario import Scenario, parse

PARAMS = {name: robots.get(name).params for name in robots.names()}
CONTROLLER_TYPES = exercises.controller_types()
KEYS = sorted({*Scenario.model_fields, "task", "obstacle", "q", "qdot", "center", "radius",
               "type", "T", "kp", "alpha", "A_max", "timing", "pdot_d",
               *(k for c in PARAMS.values() for k in c.model_fields)})

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 5), st.text(max_size=4),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([*CONTROLLER_TYPES, *PARAMS, "pass", "fail", "euler"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(KEYS), inner, max_size=5)),
    max_leaves=12,
)
documents = st.dictionaries(st.sampled_from(KEYS), values, max_size=8)


def _plausible():
    """Mostly-valid scenarios, so that the accepting path is exercised too."""
    pos = st.floats(0.05, 3.0)
    return st.fixed_dictionaries(
        {
            "model": st.sampled_from(sorted(PARAMS)),
            "controller": st.fixed_dictionaries({"type": st.just("stop_to_rest"), "T": pos}),
            "duration": st.integers(1, 5).map(float),
        },
        optional={"timestep": st.sampled_from([1e-3, 5e-4]),
                  "initial": st.fixed_dictionaries({"q": st.lists(st.floats(-1, 1), min_size=2, max_size=3)}),
                  "expect": st.sampled_from(["pass", "fail"])},
    )


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(documents, _plausible(), values))
def test_any_input_loads_or_is_refused_cleanly(data):
    try:
        s = parse(data, source="fuzz.yaml")
    except ScenarioError as exc:
        message = str(exc)
        assert message.startswith("fuzz.yaml: ") and "\n" not in message
        assert exc.exit_code == 2
    else:
        assert isinstance(s, Scenario)
        assert math.isfinite(s.duration) and s.duration > 0 and s.timestep > 0
        s.robot_params  # noqa: B018 (validated params are constructible)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=60))
def test_any_text_as_yaml_loads_or_is_refused_cleanly(text):
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return  # load() reports these (tested in test_scenario.py)
    try:
        parse(data, source="fuzz.yaml")
    except ScenarioError as exc:
        assert "\n" not in str(exc)
