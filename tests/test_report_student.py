"""The report as a student reads it: their law's run first, named, with its diagnosis.

``testbed run --law ... --report`` (or ``run`` then ``testbed report``) puts a law's run in
the report under its file:Class; failing runs come first with the diagnosis; each plot
draws the reference curves and the tolerance band of its check; ``--logs DIR`` is what
the text names; errata appear only for the exam's exercises on the exam's data; the title
comes from the exercises present.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import yaml

matplotlib.use("Agg")
import matplotlib.image  # noqa: E402

from sim import report, report_figures  # noqa: E402
from sim.curves import Curve, constant  # noqa: E402
from sim.scenario import load  # noqa: E402
from tests.conftest import PLUGIN, ROOT, SCENARIOS, plugin_registered  # noqa: E402

LAWS = ROOT / "tests" / "laws"


def short_ex3(folder: Path, name: str = "ex3_short", **params) -> Path:
    """Exercise 3 over T = 0.5 s (a quarter of the steps), no errata declared."""
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    data.update(name=name, duration=0.5)
    data["controller"]["T"] = 0.5
    data.pop("errata")
    data["params"].update(params)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def student(tmp_path_factory):
    """A passing check of the exam's law, then a student's wrong law with --report."""
    from sim.cli import main

    root = tmp_path_factory.mktemp("student")
    scen = root / "mine"
    scen.mkdir()
    path = short_ex3(scen)
    logs = root / "results"
    assert main(["run", str(path), "--logs", str(logs)]) in (0, 1)  # the exam's law
    law = f"{LAWS / 'ex3.py'}:FlippedVelocityTerm"
    with pytest.MonkeyPatch.context() as patch:
        # The robot's still (a child process rendering it) is test_report's: none here.
        patch.setattr(report, "render_stills", lambda per_robot, out_dir: ({}, ""))
        status = main(["run", str(path), "--law", law, "--logs", str(logs), "--report"])
    return root, logs, law, status, (logs / "report.md").read_text(), \
        (logs / "report.html").read_text()


def test_run_writes_its_results_beside_the_recording(student):
    _, logs, law, status, _, _ = student
    assert status == 1
    name = "ex3_short--ex3-FlippedVelocityTerm"
    for ext in ("rrd", "json", "npz"):
        assert (logs / f"{name}.{ext}").is_file(), ext
    saved = json.loads((logs / f"{name}.json").read_text())
    assert saved["law"] == law and saved["diagnosis"]["terms"][0]["id"] == "ME_Adot_qdot"


def test_the_report_names_the_law_and_puts_its_failing_run_first(student):
    _, _, law, _, md, _ = student
    assert f"Law: `{law}`." in md
    mine, exam = "### ex3_short--ex3-FlippedVelocityTerm", "### ex3_short\n"
    assert md.index("## Runs not as expected") < md.index(mine) < md.index(exam)
    summary = md.split("## Runs not as expected", 1)[0]
    assert summary.index("ex3_short--ex3-FlippedVelocityTerm") < summary.index("[ex3_short]")
    section = md.split(mine, 1)[1].split("\n### ", 1)[0]
    # The diagnosis comes before the checks, which list the failing ones first.
    assert section.index("**Diagnosis**") < section.index("| check | pass |")
    assert "`ME_Adot_qdot`: the term -M E Adot qdot of (25) has its sign flipped" in section
    rows = [line for line in section.splitlines() if line.startswith("| ") and " | NO | " in line
            or " | yes | " in line]
    verdicts = [" | NO | " in line for line in rows]
    assert verdicts[0] and verdicts == sorted(verdicts, reverse=True)


def test_each_plot_names_its_reference_curve_and_band(student):
    _, logs, _, _, md, _ = student
    section = md.split("### ex3_short--ex3-FlippedVelocityTerm", 1)[1].split("\n### ", 1)[0]
    captions = dict(line[2:].split("](", 1) for line in section.splitlines()
                    if line.startswith("!["))
    force = next(c for c in captions if c.startswith("signal normal_force"))
    assert "dashed: lambda = 0 (lambda_d of (25))" in force
    assert "tolerance band of lambda_max ±0.01" in force
    line = next(c for c in captions if c.startswith("signal line_violation"))
    assert "tolerance band of line_violation_max ±0.0001" in line
    assert "dashed: q_d(t), the path_cubic plan on AB" in next(c for c in captions
                                                               if c.startswith("joint positions"))
    assert "dashed: (25) at the recorded states" in next(c for c in captions
                                                         if c.startswith("the law's command"))
    assert "dashed: p_d(t), the path_cubic plan from A to B" in next(
        c for c in captions if c.startswith("signal p"))
    for src in captions.values():
        assert (logs / src.rstrip(")")).read_bytes()[:4] == b"\x89PNG"


def test_the_logs_folder_named_is_the_one_the_text_names(student):
    _, logs, _, _, md, page = student
    assert f"`{logs / '<name>.rrd'}`" in md
    assert "`logs/<name>.rrd`" not in md and "logs/&lt;name&gt;.rrd" not in page


def test_report_without_a_folder_reports_the_logs_and_refuses_an_empty_one(student, cli,
                                                                          tmp_path, monkeypatch):
    _, logs, _, _, _, _ = student
    # The robot's still (a child process rendering it) is test_report's: none here.
    monkeypatch.setattr(report, "render_stills", lambda per_robot, out_dir: ({}, ""))
    res = cli("report", "--logs", logs)
    assert res.code == 0, res.err
    md = (logs / "report.md").read_text()
    assert "### ex3_short--ex3-FlippedVelocityTerm" in md and "### ex3_short\n" in md
    empty = tmp_path / "nothing"
    empty.mkdir()
    res = cli("report", "--logs", empty)
    assert res.code == 2 and res.err.count("\n") == 1 and "Traceback" not in res.err
    assert str(empty) in res.err and "expected results to report" in res.err
    assert not (empty / "report.md").exists()
    assert cli("run", SCENARIOS / "ex3.yaml", "--report", "--no-log").code == 2


def test_report_of_a_folder_takes_the_law_runs_of_its_scenarios(student):
    root, logs, _, _, _, _ = student
    out = report.write_report(root / "mine", logs, stills=False)
    assert [r.name for r in out["runs"]] == ["ex3_short", "ex3_short--ex3-FlippedVelocityTerm"]
    assert not any(r.rerun for r in out["runs"])


def test_the_band_is_drawn(tmp_path):
    t = np.linspace(0, 1, 50)
    values = 0.004 * np.sin(6 * t)[:, None]
    kw = {"title": "x", "ylabel": "lambda"}
    bare = report_figures.figure_series(t, values, ["lambda"], out=tmp_path / "a.png", **kw)
    band = report_figures.figure_series(t, values, ["lambda"], out=tmp_path / "b.png", **kw,
                                curves=[constant("lambda", "0", 0, 1, 0.0, band=0.01,
                                                 check="lambda_max")])
    a, b = (matplotlib.image.imread(p)[..., :3] for p in (bare, band))
    # The shaded band covers a large area of the axes the bare plot leaves white.
    assert a.shape == b.shape and np.mean(np.abs(a - b).sum(axis=2) > 0.05) > 0.05
    # A band a thousand times thinner than the series gets a zoomed panel of its own.
    tall = report_figures.figure_series(t, 1e3 * values, ["lambda"], out=tmp_path / "c.png", **kw,
                                curves=[constant("lambda", "0", 0, 1, 0.0, band=0.01,
                                                 check="lambda_max")])
    assert matplotlib.image.imread(tall).shape[0] > a.shape[0] * 1.4


def test_a_curve_checks_its_shapes():
    with pytest.raises(ValueError, match="expected t"):
        Curve("q", "x", np.zeros(3), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="band >= 0"):
        Curve("q", "x", np.zeros(3), np.zeros(3), band=-1.0)


def test_errata_count_only_for_the_exams_exercises_on_the_exams_data(tmp_path):
    exam = load(SCENARIOS / "ex3.yaml")
    assert report.shows_exam_errata(exam)
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    data["params"]["B"] = [0.4, 1.2]
    copy = tmp_path / "my_ex3.yaml"
    copy.write_text(yaml.safe_dump({**data, "name": "my_ex3"}))
    assert not report.shows_exam_errata(load(copy))  # E11-E14's numbers are not its own
    out = report.write_report(tmp_path, tmp_path / "logs", stills=False)
    md = out["md"].read_text()
    assert "Errata of the printed solution" not in md and "errata E1" not in md
    assert md.startswith("# Testbed report: the exam's controllers in MuJoCo")


@pytest.fixture
def plugin(monkeypatch):
    with plugin_registered(monkeypatch) as exercise:
        yield exercise


def test_a_plugin_exercise_is_titled_by_its_own_record_without_errata(plugin, tmp_path):
    scen = tmp_path / "scen"
    scen.mkdir()
    data = yaml.safe_load((PLUGIN / "testbed_2r" / "scenarios" / "tracking.yaml").read_text())
    (scen / "tracking.yaml").write_text(yaml.safe_dump({**data, "errata": ["E11"],
                                                         "duration": 0.5}))
    out = report.write_report(scen, tmp_path / "logs", stills=False)
    md = out["md"].read_text()
    assert md.startswith(f"# Testbed report: {plugin.title}\n")
    assert "the exam's controllers" not in md and "(a plug-in exercise)" in md
    assert "Errata" not in md and "erratum_" not in md
    assert "; q_d - e*(t), e* solving" in md and "tolerance band of error_dynamics ±0.002" in md
