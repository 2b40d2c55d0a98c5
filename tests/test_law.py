"""The law contract (sim.law): loading a user's law, and what happens when it goes wrong."""

from __future__ import annotations

import json
import textwrap

import pytest

from sim import law as contract
from sim import runner
from sim.errors import ScenarioError
from sim.law import SETUP_KEYS, LawError
from sim.law_loading import load_class
from sim.scenario import load
from tests.conftest import ROOT, SCENARIOS

GOOD = ROOT / "tests" / "laws" / "ex2.py"

BAD_LAWS = '''
import numpy as np

class Raises:
    def __init__(self, model, setup):
        self.n = model.nu
    def reset(self, model, data):
        pass
    def __call__(self, model, data):
        if data.time > 0.01:
            return [1.0, 2.0] + None  # line 11
        return np.zeros(self.n)

class TooShort:
    def __init__(self, model, setup):
        pass
    def reset(self, model, data):
        pass
    def __call__(self, model, data):
        return [0.0, 0.0]

class NotASequence:
    def __init__(self, model, setup):
        pass
    def reset(self, model, data):
        pass
    def __call__(self, model, data):
        return None

class GoesNaN:
    def __init__(self, model, setup):
        self.n = model.nu
    def reset(self, model, data):
        pass
    def __call__(self, model, data):
        out = np.zeros(self.n)
        if data.time >= 0.05 - 1e-12:
            out[1] = np.nan
        return out

class FailsToStart:
    def __init__(self, model, setup):
        raise KeyError("A_max")
    def reset(self, model, data):
        pass
    def __call__(self, model, data):
        return []

class NoCall:
    def __init__(self, model, setup):
        pass
    def reset(self, model, data):
        pass
'''


@pytest.fixture
def bad(tmp_path):
    path = tmp_path / "bad_laws.py"
    path.write_text(textwrap.dedent(BAD_LAWS))
    return path


@pytest.mark.parametrize("scenario", ["ex1_avoid_ii.yaml", "ex2_planar3r.yaml", "ex3.yaml"])
def test_a_law_is_built_with_the_documented_setup_keys(scenario):
    seen = {}

    class Spy:
        def __init__(self, model, setup):
            seen.update(setup)

        def reset(self, model, data):
            pass

        def __call__(self, model, data):
            return [0.0] * model.nu

    sc = load(SCENARIOS / scenario)
    runner.prepare(sc, law=Spy)
    assert set(seen) == set(SETUP_KEYS) | set(sc.exercise.sections)
    assert isinstance(seen["model"], str) and seen["model"] == sc.robot.name
    assert seen["duration"] == pytest.approx(sc.duration, abs=0)


def test_the_contract_module_exports_only_the_contract():
    assert sorted(contract.__all__) == ["Law", "LawError", "SETUP_KEYS"]
    assert all(hasattr(contract, name) for name in contract.__all__)
    # The protocol names the constructor a law is built with.
    assert "__init__" in vars(contract.Law)
    assert list(contract.Law.__init__.__code__.co_varnames[:3]) == ["self", "model", "setup"]


def _run(law, scenario="ex2_planar3r.yaml"):
    return runner.run(SCENARIOS / scenario, law=law)


def test_a_law_that_raises_fails_at_its_step_naming_its_line(bad):
    with pytest.raises(LawError) as info:
        _run(f"{bad}:Raises")
    err = info.value
    assert err.exit_code == 3 and err.step == 101  # the first step with t > 0.01 s
    assert err.where == f"{bad}:11" and "TypeError" in str(err)
    assert err.result.trajectory.n_steps == 101 and err.result.checks == []
    assert err.result.failure["law"] == f"{bad}:11"


@pytest.mark.parametrize(("cls", "says"), [("TooShort", "expected 3 numbers, got 2"),
                                           ("NotASequence", "got NoneType")])
def test_a_wrong_number_of_values_is_named_with_what_it_returned(bad, cls, says):
    with pytest.raises(LawError) as info:
        _run(f"{bad}:{cls}")
    err = info.value
    assert err.step == 0 and says in str(err) and str(bad) in err.where
    assert err.returned in ("[0.0, 0.0]", "None")


def test_a_non_finite_command_stops_at_its_step(bad):
    with pytest.raises(LawError) as info:
        _run(f"{bad}:GoesNaN")
    err = info.value
    assert err.step == 500 and "non-finite value at item 1" in str(err)  # t = 0.05 s
    assert "nan" in err.returned and err.result.trajectory.n_steps == 500


def test_a_law_that_raises_in_its_constructor_fails_before_any_step(bad):
    with pytest.raises(LawError) as info:
        _run(f"{bad}:FailsToStart")
    assert "KeyError" in str(info.value) and "__init__" in str(info.value)
    assert info.value.result.trajectory.n_steps == 0


@pytest.mark.parametrize(("spec", "says"), [
    ("nothing_here.py:Law", "no such law file"),
    ("{bad}", "expected FILE.py:Class"),
    ("{bad}:Missing", "expected a class 'Missing'"),
    ("{bad}:NoCall", "to define __call__"),
    ("no_such_package.mod:Law", "cannot import module 'no_such_package.mod'"),
])
def test_a_law_that_cannot_be_loaded_is_bad_input(bad, spec, says):
    with pytest.raises(ScenarioError) as info:
        _run(spec.format(bad=bad))
    assert info.value.exit_code == 2 and says in str(info.value)
    assert str(info.value).startswith(str(SCENARIOS / "ex2_planar3r.yaml") + ": --law: ")


def test_a_law_file_that_does_not_import_names_its_line(tmp_path):
    path = tmp_path / "broken.py"
    path.write_text("import numpy\n\n1 / 0\n")
    with pytest.raises(ScenarioError, match=r"cannot import .*ZeroDivisionError.*\(line 3\)"):
        load_class(f"{path}:Law")


def test_the_scenario_names_its_law_relative_to_its_file(tmp_path):
    (tmp_path / "laws").mkdir()
    (tmp_path / "laws" / "mine.py").write_text(GOOD.read_text())
    text = (SCENARIOS / "ex2_rpr.yaml").read_text().replace(
        "type: stop_to_rest", "type: stop_to_rest\n  law: laws/mine.py:Cubic")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    r = runner.run(path)
    assert r.passed and r.law == "laws/mine.py:Cubic" and r.name == "ex2_rpr"


def test_cli_run_law_writes_results_under_their_own_name(cli):
    res = cli("run", SCENARIOS / "ex2_rpr.yaml", "--law", f"{GOOD}:Cubic", "--json")
    assert res.code == 0
    out = json.loads(res.out)
    assert out["passed"] and out["law"] == f"{GOOD}:Cubic" and out["name"] == "ex2_rpr--ex2-Cubic"
    assert "logs/ex2_rpr--ex2-Cubic.rrd" in res.err


def test_cli_law_failures_exit_3_in_one_line_and_bad_specs_exit_2(bad, cli):
    # In-process (sim.cli.main): the statuses and the last line; the console script's own
    # process (exit 3 without a traceback) is test_robustness' divergent run.
    res = cli("run", SCENARIOS / "ex2_planar3r.yaml", "--law", f"{bad}:GoesNaN", "--no-log")
    assert res.code == 3 and "Traceback" not in res.err
    last = res.err.strip().splitlines()[-1]
    assert last.startswith("testbed: law failed at step 500 (t = 0.05 s), ")
    assert "it returned [0.0, nan, 0.0]" in last
    res = cli("run", SCENARIOS / "ex2_planar3r.yaml", "--law", "nope.py:Law")
    assert res.code == 2 and res.err.count("\n") == 1 and "no such law file" in res.err
