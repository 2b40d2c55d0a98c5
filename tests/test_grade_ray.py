"""``testbed grade`` of a folder as Ray tasks: the same grades as the local pool's."""

from __future__ import annotations

import pytest

from sim.grading import grade as g
from sim.grading.remote import Limits
from sim.sweep import backends
from tests.conftest import ex2_submission, short_ex2

# The wall-time limits of a law call, of its import and of a variant's run, wide for both
# backends: a Ray task starts its worker (imports, then the law's process) while the
# machine may be loaded, and a law stopped at the default 2 s step, 10 s load or 120 s run
# would give the two backends different grades for a reason that is not the backend's.
# The CPU, memory and output limits stay the defaults.
PATIENT = Limits(step=30.0, load=60.0, variant=600.0)


@pytest.fixture(scope="module")
def ray_running():
    """One local Ray (2 CPUs) for the module's tests, shut down after the last.

    grade_many starts Ray where none runs and shuts down what it started; with this one
    running it only submits its tasks, as on a cluster it connects to. Its processes go
    before the next module's tests (some count a test's leftover processes).
    """
    ray = pytest.importorskip("ray")
    started = backends.start_ray(address=None, workers=2)
    yield
    if started:
        ray.shutdown()


def test_a_folder_graded_on_ray_gets_the_local_grades(monkeypatch, tmp_path, ray_running):
    # A law that passes and one that fails, on a fifth of the exam's ex2 (conftest.short_ex2):
    # what is compared is the two backends' grades, check for check.
    scenario = short_ex2(tmp_path)
    folder = tmp_path / "subs"
    folder.mkdir()
    for name, cls in (("correct", "Cubic"), ("no_gravity", "NoGravity")):
        ex2_submission(folder / f"{name}.py", cls)
    monkeypatch.chdir(tmp_path)  # the folder's laws by relative path, as the CLI names them
    laws = g.submissions(folder.relative_to(tmp_path), "Law")
    kw = {"n": 0, "seed": 3, "limits": PATIENT, "isolate": False, "jobs": 2}
    local = g.grade_many(laws, scenario, **kw)
    remote = g.grade_many(laws, scenario, backend="ray", **kw)
    assert [r["law"] for r in remote] == laws
    for a, b in zip(local, remote, strict=True):
        ga, gb = a["grade"], b["grade"]
        assert [v.passed for v in ga.variants] == [v.passed for v in gb.variants], (
            a["law"], [v.reason for v in gb.variants], [v.failed_checks for v in gb.variants])
        assert [v.failed_checks for v in ga.variants] == [v.failed_checks for v in gb.variants]
        assert [v.data for v in ga.variants] == [v.data for v in gb.variants]
    # The wrong law fails the scenario where the right one passes it, on either backend.
    scores = {r["law"].split("/")[-1]: r["grade"].score for r in remote}
    assert scores["no_gravity.py:Law"] < scores["correct.py:Law"]


def test_a_ray_task_runs_the_plugins_as_read_before_any_law(tmp_path, monkeypatch,
                                                            ray_running):
    """The plug-in a scenario names is read once, by the caller: a Ray task runs those
    bytes, so a file changed (or gone) after the scenario was read changes nothing."""
    import yaml

    plug = tmp_path / "plug.py"
    plug.write_text("READ_ONCE = True\n")
    # A fifth of the exam's ex2 (conftest.short_ex2), which the law passes.
    data = {**yaml.safe_load(short_ex2(tmp_path).read_text()), "plugins": ["plug.py"]}
    scenario = tmp_path / "exam.yaml"
    scenario.write_text(yaml.safe_dump(data))
    prepare = g.prepare

    def then_tampered(*args, **kwargs):
        prepared = prepare(*args, **kwargs)
        plug.write_text("raise RuntimeError('read again')\n")
        return prepared

    monkeypatch.setattr(g, "prepare", then_tampered)
    law = f"{ex2_submission(tmp_path / 'correct.py', 'Cubic')}:Law"
    [row] = g.grade_many([law], scenario, n=0, seed=0, limits=PATIENT, jobs=1, backend="ray")
    assert row["grade"].score == 1.0
