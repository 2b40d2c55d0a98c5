"""testbed grade: hidden variants, the law run apart, its limits, the outputs."""

from __future__ import annotations

import json
import os
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim import runner
from sim.grading import grade as g
from sim.grading import outputs, variants
from sim.grading.remote import LawProcess, Limits
from sim.scenario import load
from tests.conftest import LAWS, ROOT, SCENARIOS, SUBMISSIONS, in_process, short_ex3
from tests.hostile import leftovers
from tests.test_grading_lockstep import assert_same_verdicts
from tests.test_wrong_laws import WRONG, spec

FAST = Limits(step=0.3, load=10.0)


def _law(tmp_path: Path, name: str, body: str) -> str:
    """Write a law file; return its spec."""
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:Law"


def _workers() -> list[int]:
    """Pids of law processes (or their sandbox launchers) of this test process still alive."""
    return leftovers(os.getpid())


@pytest.fixture(autouse=True)
def _private_tmp(tmp_path_factory, monkeypatch):
    """Law folders of this test in a temporary folder of its own (others may grade too)."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path_factory.mktemp("grade_tmp")))


def _grade_dirs() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("testbed-grade-*")}


# --- the law apart gives the in-process run, bit for bit ----------------------------


def _shortened(folder: Path, scenario: str, duration: float) -> Path:
    """The scenario with its run cut to ``duration`` [s] (exercise 3: T too, short_ex3)."""
    if scenario == "ex3.yaml":
        return short_ex3(folder, T=duration)
    data = yaml.safe_load((SCENARIOS / scenario).read_text())
    data["duration"] = duration
    path = folder / scenario
    path.write_text(yaml.safe_dump(data))
    return path


# Two paths of one law compared step by step: a few hundred steps run every term of it
# (ex1 [ii]'s null-space term acts from the first step), and both paths may fail a check.
@pytest.mark.parametrize("scenario, law, duration", [
    ("ex3.yaml", "controllers.constrained_inverse_dynamics:ConstrainedInverseDynamics", 0.2),
    ("ex1_avoid_ii.yaml", "controllers.obstacle_avoidance:ObstacleAvoidance", 0.3),
])
def test_remote_law_runs_the_same_trajectory_as_in_process(tmp_path, scenario, law, duration):
    s = load(_shortened(tmp_path, scenario, duration))
    here = runner.run(s, law=law)
    with LawProcess(law) as process:
        apart = runner.run(s, law=process.factory)
    np.testing.assert_array_equal(apart.trajectory.q, here.trajectory.q)
    np.testing.assert_array_equal(apart.trajectory.command, here.trajectory.command)
    assert [c.passed for c in apart.checks] == [c.passed for c in here.checks]


# --- hidden variants ----------------------------------------------------------------


def test_variants_are_drawn_from_the_seed():
    s = load(SCENARIOS / "ex3.yaml")
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    a = variants.draw(data, s, n=3, seed=7)
    b = variants.draw(data, s, n=3, seed=7)
    c = variants.draw(data, s, n=3, seed=8)
    assert a.data == b.data
    assert a.data[1:] != c.data[1:]
    assert a.data[0]["params"] == data["params"]  # index 0: the scenario itself
    for v in a.data[1:]:  # other data, inside the documented ranges
        assert v["params"]["L"] != data["params"]["L"]
        assert 0.9 <= v["params"]["L"] / data["params"]["L"] <= 1.1
        assert 0.75 * 2.0 <= v["controller"]["T"] <= 1.5 * 2.0


def test_infeasible_draws_are_redrawn_and_counted(write_scenario):
    text = (SCENARIOS / "ex3.yaml").read_text().replace("A: [0.7, 2.0]", "A: [0.97, 2.0]")
    path = write_scenario(text)
    data = yaml.safe_load(text)
    drawn = variants.draw(data, load(path), n=6, seed=0)
    assert drawn.rejected > 0
    for s in drawn.scenarios:  # every kept variant is in reach (|x_A| < L)
        p = s.robot_params
        assert abs(p.A[0]) < p.L and abs(p.B[0]) < p.L


# --- scores -------------------------------------------------------------------------


@pytest.mark.parametrize("scenario, law", [
    ("ex1_i.yaml", "controllers.min_energy_velocity:MinEnergyVelocity"),
    ("ex1_ii.yaml", "controllers.obstacle_avoidance:ObstacleAvoidance"),
    ("ex1_avoid_ii.yaml", "controllers.obstacle_avoidance:ObstacleAvoidance"),
    ("ex2_planar3r.yaml", "controllers.stop_to_rest:StopToRest"),
    ("ex2_rpr_scaled.yaml", "controllers.stop_to_rest:StopToRest"),
    ("ex3.yaml", "controllers.constrained_inverse_dynamics:ConstrainedInverseDynamics"),
])
def test_builtin_laws_score_one_on_hidden_variants(scenario, law):
    grade = g.grade(law, SCENARIOS / scenario, n=2, seed=1)
    assert grade.score == 1.0, outputs.format_table(grade)
    assert len(grade.variants) == 3
    assert {c["pass_rate"] for c in grade.as_dict()["checks"]} == {1.0}


@pytest.mark.parametrize(("module", "cls", "name", "check"), WRONG,
                         ids=[f"{m}.{c}@{n}" for m, c, n, _ in WRONG])
def test_a_wrong_law_scores_below_one_with_the_check_named(module, cls, name, check):
    # The scenario alone (n=0): the grade of one failing variant is below one and names
    # the check. Each wrong law fails its check on seeded variants too in test_wrong_laws
    # (in process, the same laws), and drawn variants graded apart are
    # test_builtin_laws_score_one_on_hidden_variants' and the worst-variant test's.
    grade = g.grade(spec(module, cls), SCENARIOS / f"{name}.yaml", n=0, seed=1)
    # Graded apart, the verdict of the in-process run, check for check (conftest's run of
    # the scenario, shared with test_wrong_laws and the batched judge's tests).
    assert_same_verdicts(grade, list(in_process(SCENARIOS / f"{name}.yaml", spec(module, cls),
                                                0)))
    assert grade.score < 1.0
    assert grade.pass_rate(check) < 1.0, outputs.format_table(grade)
    assert grade.pass_rate(g.COMPLETED) == 1.0  # it ran; the checks failed it
    worst = outputs.worst_variant(grade, check)
    assert worst is not None and check in worst.failed_checks


def test_the_worst_variant_file_reruns_the_failure(tmp_path, cli, short_scenario):
    # Exercise 3 at T = 0.2 s: the law fails lambda_max there as on the exam's run, and
    # the file's rerun is what is checked.
    law = str(SUBMISSIONS / "forgot_velocity_term.py") + ":Law"
    r = cli("grade", law, "--scenario", short_scenario, "--n", "1", "--out",
            tmp_path / "grades")
    assert r.code == 1
    worst = tmp_path / "grades" / "forgot_velocity_term.Law" / "worst-lambda_max.yaml"
    assert f"worst variant of lambda_max: {worst}" in r.out
    again = runner.run(worst, law=law)
    assert "lambda_max" in again.failed_checks


# --- hostile laws -------------------------------------------------------------------

HOSTILE = {
    "sleeps": ("""
        import time
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                if data.time > 0.001:
                    time.sleep(1e6)
                return [0.0] * self.n
        """, "timed out after 0.3 s at step"),
    "allocates": ("""
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                self.block = bytearray(10 * 1024**3)  # 10 GB
                return [0.0] * self.n
        """, "MemoryError"),
    "forks": ("""
        import os
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                while True:
                    os.fork()
        """, "may not start processes"),
    "exits": ("""
        import sys
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                sys.exit(0)
        """, "sys.exit(0)"),
    "dies": ("""
        import os
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                os._exit(0)
        """, "exited with status 0"),
    "prints": ("""
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                print("x" * 100_000)
                return [0.0] * self.n
        """, f"passed {Limits().output} bytes"),
    "prints_on": ("""
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                try:
                    print("x" * 100_000)
                except OSError:
                    pass
                return [0.0] * self.n
        """, f"its output passed {Limits().output} bytes"),
    "raises_in_init": ("""
        class Law:
            def __init__(self, model, setup): raise RuntimeError("no")
            def reset(self, model, data): pass
            def __call__(self, model, data): return [0.0, 0.0]
        """, "RuntimeError: no (in __init__)"),
}


@pytest.fixture(scope="module")
def short_scenario(scenario_file) -> Path:
    """Exercise 3 at T = 0.2 s (conftest.short_ex3, written once in a worker)."""
    return scenario_file("short/ex3.yaml")


@pytest.mark.parametrize("name", list(HOSTILE))
def test_a_hostile_law_scores_zero_with_a_reason_and_leaves_nothing(tmp_path, short_scenario,
                                                                   name):
    # Each law fails at its build or at a call in the first steps, or (prints_on) by its
    # output, counted when its variants have run: exercise 3 at T = 0.2 s (far more than
    # the 11 calls of 100 kB that pass the 1 MB cap) gives the exam's verdicts.
    body, reason = HOSTILE[name]
    before = _grade_dirs()
    grade = g.grade(_law(tmp_path, name, body), short_scenario, n=1, seed=0, limits=FAST)
    assert grade.score == 0.0
    for v in grade.variants:
        assert v.reason is not None and reason in v.reason, v.reason
        assert v.checks == {}
    assert _workers() == []
    assert _grade_dirs() <= before
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.py"]


FORGER = """
    import json
    class Law:  # writes a perfect results.json where it runs, then commands nothing
        def __init__(self, model, setup):
            self.n = model.nu
            with open("results.json", "w") as f:
                json.dump({"score": 1.0, "max_score": 1.0, "tests": []}, f)
        def reset(self, model, data): pass
        def __call__(self, model, data): return [0.0] * self.n
"""


def test_a_law_that_forges_results_json_changes_nothing(tmp_path, cli):
    # The exam's scenario, where a law that commands nothing earns no point in any check
    # (at T = 0.2 s some pass): a results.json of score 0 is the judge's, not the law's.
    # Alone (--n 0): its instance writes the file as each variant's would.
    spec = _law(tmp_path, "forger", FORGER)
    before = _grade_dirs()
    r = cli("grade", spec, "--scenario", SCENARIOS / "ex3.yaml", "--n", "0",
            "--gradescope", "results.json", "--json")
    assert r.code == 1
    assert json.loads(r.out)["score"] == 0.0
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["score"] == 0.0 and results["tests"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["forger.py", "grades", "results.json"]
    assert _grade_dirs() <= before and _workers() == []


# --- the command --------------------------------------------------------------------


def test_grade_json_has_the_documented_keys(cli, tmp_path):
    r = cli("grade", "controllers.min_energy_velocity:MinEnergyVelocity", "--scenario",
            SCENARIOS / "ex1_i.yaml", "--n", "2", "--seed", "3", "--json")
    assert r.code == 0, r.err
    out = json.loads(r.out)
    assert list(out) == ["law", "scenario", "n", "seed", "score", "isolation",
                         "scenario_sha256", "checks", "variants"]
    assert (out["n"], out["seed"], out["score"]) == (2, 3, 1.0)
    assert all(set(c) == {"name", "pass_rate"} for c in out["checks"])
    assert [v["index"] for v in out["variants"]] == [0, 1, 2]
    for v in out["variants"]:
        assert set(v) == {"index", "passed", "failed_checks", "reason", "data"}
        assert v["reason"] is None and v["failed_checks"] == []
        load_again = yaml.safe_load(yaml.safe_dump(v["data"]))
        assert load_again["model"] == "rpr"


@pytest.mark.parametrize("args, text", [
    (["nowhere.py:Law"], "cannot read the law file"),
    (["{bad}:Law"], "SyntaxError"),
    (["{good}:Missing"], "expected a class 'Missing'"),
    (["{good}"], "expected FILE.py:Class"),
])
def test_a_law_that_cannot_be_loaded_is_bad_input(cli, tmp_path, args, text):
    bad = tmp_path / "bad.py"
    bad.write_text("class Law(:\n")
    good = tmp_path / "good.py"
    good.write_text("class Law:\n    pass\n")
    args = [a.format(bad=bad, good=good) for a in args]
    r = cli("grade", *args, "--scenario", SCENARIOS / "ex3.yaml", "--n", "1")
    assert r.code == 2
    assert text in r.err and "Traceback" not in r.err
    assert len(r.err.strip().splitlines()) == 1


def test_a_bad_scenario_is_bad_input(cli, write_scenario):
    path = write_scenario((SCENARIOS / "ex3.yaml").read_text().replace("T: 2.0", "T: -1"))
    r = cli("grade", "controllers.stop_to_rest:StopToRest", "--scenario", path)
    assert r.code == 2 and "controller.T" in r.err


@pytest.fixture(scope="module")
def passing(scenario_file) -> tuple[str, Path]:
    """A law and a scenario it passes (conftest.short_ex2: a fifth of the exam's ex2)."""
    return f"{LAWS / 'ex2.py'}:Cubic", scenario_file("short/ex2_planar3r.yaml")


def test_isolate_is_accepted_and_changes_nothing(cli, passing):
    law, scenario = passing
    r = cli("grade", law, "--scenario", scenario, "--n", "0", "--isolate",
            "--json")
    assert r.code == 0, r.err
    assert json.loads(r.out)["isolation"].startswith("sandbox")


def test_a_machine_without_the_sandbox_is_refused_in_one_line(cli, monkeypatch):
    # A bind whose source is missing: the sandbox's mount fails as on a machine that
    # refuses namespaces or mounts, and grading says what failed and how to go on.
    from sim.grading import remote

    binds = (*remote.law_binds(), ("/nonexistent/testbed", "/site/missing"))
    monkeypatch.setattr(remote, "law_binds", lambda: binds)
    r = cli("grade", str(SUBMISSIONS / "correct.py") + ":Law", "--scenario",
            SCENARIOS / "ex3.yaml", "--n", "0")
    assert r.code == 2
    assert "cannot make the law's sandbox here" in r.err and "--trusted" in r.err
    assert "/nonexistent/testbed" in r.err
    assert len(r.err.strip().splitlines()) == 1 and "Traceback" not in r.err


def test_trusted_runs_without_the_sandbox_and_says_so(cli, passing):
    law, scenario = passing
    r = cli("grade", law, "--scenario", scenario, "--n", "0", "--trusted")
    assert r.code == 0, r.err
    assert "isolation: none (trusted" in r.out


def test_the_sandbox_hides_the_grader_and_the_network(tmp_path):
    probe = tmp_path / "probe.txt"
    body = f"""
        import os, socket
        class Law:
            def __init__(self, model, setup):
                self.n = model.nu
                found = []
                for path in ({str(ROOT / "sim")!r}, {str(tmp_path)!r}):
                    found.append(os.path.exists(path))
                try:
                    open({str(probe)!r}, "w").write("escaped")
                except OSError as exc:
                    found.append(type(exc).__name__)
                try:
                    socket.create_connection(("127.0.0.1", 9), timeout=1)
                except OSError as exc:
                    found.append(type(exc).__name__)
                raise RuntimeError(repr(found))
            def reset(self, model, data): pass
            def __call__(self, model, data): return [0.0] * self.n
    """
    grade = g.grade(_law(tmp_path, "nosy", body), SCENARIOS / "ex3.yaml", n=0, limits=FAST)
    reason = grade.variants[0].reason or ""
    assert "[False, False, 'FileNotFoundError', 'PermissionError']" in reason, reason
    assert not probe.exists()


def test_the_law_process_loads_no_opengl_back_end(tmp_path):
    # Its start-up: MuJoCo's import without a GL context (glfw) is 0.2-0.3 s shorter.
    body = """
        import sys
        class Law:
            def __init__(self, model, setup):
                raise RuntimeError(repr(sorted(m for m in ("glfw", "mujoco.glfw", "OpenGL")
                                               if m in sys.modules)))
            def reset(self, model, data): pass
            def __call__(self, model, data): return [0.0] * model.nu
    """
    grade = g.grade(_law(tmp_path, "gl", body), SCENARIOS / "ex3.yaml", n=0, limits=FAST)
    reason = grade.variants[0].reason or ""
    assert "RuntimeError: []" in reason, reason


def test_a_folder_of_laws_gets_one_table_and_one_results_file_each(cli, tmp_path):
    out = tmp_path / "grades"
    # The scenario alone (--n 0): what is checked is one row and one file per law of the
    # folder; drawn variants are the hidden-variants tests'.
    r = cli("grade", SUBMISSIONS, "--scenario", SCENARIOS / "ex3.yaml",
            "--n", "0", "--out", out, "--jobs", "2")
    assert r.code == 1  # one law is wrong
    lines = {line.split()[0]: line for line in r.out.splitlines()[3:]}
    assert lines["correct.Law"].split()[1] == "1"
    assert lines["forgot_velocity_term.Law"].split()[1] == "0"
    assert "lambda_max" in lines["forgot_velocity_term.Law"]
    for stem, score in (("correct", 1.0), ("forgot_velocity_term", 0.0)):
        assert json.loads((out / f"{stem}.Law.json").read_text())["score"] == score
