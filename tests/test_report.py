"""The report: every scenario in it with its checks, figures written and non-empty,
results read back instead of re-run, errata mapped to the scenarios naming them."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.image  # noqa: E402

from sim import render, report, report_figures, saved_runs  # noqa: E402
from sim.cli import main  # noqa: E402
from sim.errata import BY_ID, ERRATA  # noqa: E402
from sim.loop import Trajectory  # noqa: E402
from sim.scenario import parse  # noqa: E402
from tests.conftest import SCENARIOS  # noqa: E402

pytest.importorskip("sim.exercises.ex2.exercise")

STOP_3R = """\
name: stop_3r
description: the 3R arm brought to rest in T = 0.2 s
errata: [E7, E8]
model: planar3r
initial: {q: [0.3, -0.5, 0.8], qdot: [0.5, -0.4, 0.6]}
controller: {type: stop_to_rest, T: 0.2}
duration: 0.3
timestep: 1.0e-3
"""
STOP_RPR = """\
name: stop_rpr
model: rpr
initial: {q: [0.78539816, 0.25, -0.78539816], qdot: [0.3, 0.1, -0.2]}
controller: {type: stop_to_rest, T: 0.2}
duration: 0.25
timestep: 1.0e-3
"""
BROKEN = """\
model: planar3r
controller: {type: stop_to_rest, T: 0.2}
duration: 0.1
"""


@pytest.fixture(scope="module")
def checked(tmp_path_factory):
    """``testbed check`` of a folder of three scenarios (one of them bad input)."""
    root = tmp_path_factory.mktemp("rep")
    scen = root / "scenarios"
    scen.mkdir()
    (scen / "a_stop_3r.yaml").write_text(STOP_3R)
    (scen / "b_stop_rpr.yaml").write_text(STOP_RPR)
    (scen / "c_broken.yaml").write_text(BROKEN)
    logs = root / "logs"
    os.environ.setdefault("MUJOCO_GL", "egl")
    status = main(["check", str(scen), "--logs", str(logs)])
    # The report as check wrote it (later tests rewrite it).
    return scen, logs, status, (logs / "report.md").read_text(), (logs / "report.html").read_text()


def _images(md: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)


def test_check_writes_results_recordings_and_report(checked):
    scen, logs, status, _, _ = checked
    assert status == 2  # c_broken has no initial q: bad input, reported, others still run
    for name in ("stop_3r", "stop_rpr"):
        for ext in ("rrd", "json", "npz"):
            assert (logs / f"{name}.{ext}").stat().st_size > 0, (name, ext)
    assert (logs / "report.md").is_file() and (logs / "report.html").is_file()


def test_json_result_is_the_run_json_object(checked, capsys):
    scen, logs, _, md, page = checked
    stored = json.loads((logs / "stop_3r.json").read_text())
    main(["run", str(scen / "a_stop_3r.yaml"), "--json", "--no-log"])
    # ... and the scenario it ran, from which the report rebuilds it.
    assert stored.pop("scenario_file") == str(scen / "a_stop_3r.yaml")
    data = stored.pop("scenario_data")
    assert parse(data, source="x.yaml") == parse(data, source="x.yaml").model_copy()
    assert data["controller"]["T"] == 0.2 and data["name"] == "stop_3r"
    assert json.loads(capsys.readouterr().out) == stored


def test_report_contains_every_scenario_and_its_checks(checked):
    scen, logs, _, md, page = checked
    stored = json.loads((logs / "stop_3r.json").read_text())
    for name in ("stop_3r", "stop_rpr", "c_broken"):
        assert f"### {name}" in md
        assert f"id='scenario-{name.replace('_', '-')}'" in page
    assert "Could not run" in md and "initial.q" in md
    for c in stored["checks"]:
        assert re.search(rf"^\| {re.escape(c['name'])} \|", md, re.MULTILINE), c["name"]
    assert ("| check | pass | kind | analytic | simulated | error | tol | margin | unit | measures |"
            in md)


def test_figures_written_and_not_blank(checked):
    _, logs, _, md, page = checked
    images = _images(md)
    names = {Path(p).name for p in images}
    for expected in ("stop_3r_q.png", "stop_3r_command.png", "stop_rpr_q.png",
                     "stop_rpr_command.png"):
        assert expected in names
    for rel in images:
        png = logs / rel
        assert png.stat().st_size > 2000, rel
        img = matplotlib.image.imread(png)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
        assert float(np.ptp(img[..., :3])) > 0.2, f"{rel} is blank"
        assert f"src='{rel}'" in page


def test_q_figure_has_q_f_lines_from_the_q_f_check(checked):
    _, logs, _, md, page = checked
    stored = json.loads((logs / "stop_3r.json").read_text())
    qf = report_figures._q_final(stored, 3)
    assert qf is not None
    check = next(c for c in stored["checks"] if c["name"] == "q_f")
    np.testing.assert_array_equal(qf, check["analytic"])


def test_report_reads_results_and_reruns_only_stale_ones(checked):
    scen, logs, _, md, page = checked
    out = report.write_report(scen, logs, stills=False)
    ran = {r.name: r.rerun for r in out["runs"] if r.summary is not None}
    assert ran == {"stop_3r": False, "stop_rpr": False}
    # Results older than their scenario file are stale.
    past = (scen / "b_stop_rpr.yaml").stat().st_mtime - 100
    for ext in ("json", "npz"):
        os.utime(logs / f"stop_rpr.{ext}", (past, past))
    out = report.write_report(scen, logs, stills=False)
    by_name = {r.name: r for r in out["runs"]}
    assert by_name["stop_rpr"].rerun and not by_name["stop_3r"].rerun
    assert (logs / "stop_rpr.json").stat().st_mtime > past + 50


def test_stored_trajectory_round_trips(tmp_path):
    tr = Trajectory(timestep=1e-3, t=np.arange(4) * 1e-3, q=np.random.rand(4, 2),
                    qdot=np.random.rand(4, 2), ctrl=np.random.rand(3, 2),
                    qacc=np.random.rand(3, 2), signals={"lambda": np.random.rand(3, 1)})
    saved_runs.save_trajectory(tr, tmp_path / "x.npz")
    back = saved_runs.load_trajectory(tmp_path / "x.npz")
    assert back.timestep == tr.timestep
    for k in ("t", "q", "qdot", "ctrl", "qacc"):
        np.testing.assert_array_equal(getattr(back, k), getattr(tr, k))
    np.testing.assert_array_equal(back.signals["lambda"], tr.signals["lambda"])


def test_errata_table_maps_each_erratum_to_its_scenarios(checked):
    _, logs, _, md, page = checked
    section = md.split("## Errata of the printed solution", 1)[1]
    for e in ERRATA:
        row = next(line for line in section.splitlines() if line.startswith(f"| {e.id} |"))
        if e.id in ("E7", "E8"):
            assert "[stop_3r](#scenario-stop-3r)" in row
        else:
            assert row.rstrip().endswith("| - |"), row


def test_errata_ids_are_the_exams_fourteen_then_the_testbeds_own():
    assert [e.id for e in ERRATA] == [f"E{i}" for i in range(1, 15)] + ["T1", "T2"]
    assert [e.exercise for e in ERRATA] == [1] * 4 + [2] * 5 + [3] * 5 + [3, 3]
    assert BY_ID["E11"].exercise == 3


def test_clearance_comparison_overlays_runs_with_the_same_obstacle(tmp_path):
    from sim.scenario import parse

    runs = []
    for i, kind in enumerate(("min_energy_velocity", "min_energy_velocity_avoid")):
        s = parse({"name": f"ex1_{i}", "model": "rpr", "initial": {"q": [0.785, 0.25, -0.785]},
                   "obstacle": {"center": [0.7364, -0.1], "radius": 0.05},
                   "controller": {"type": kind}, "task": {"pdot_d": [1.0, -1.0]},
                   "duration": 0.01}, source=f"x{i}.yaml")
        tr = Trajectory(timestep=1e-3, t=np.arange(11) * 1e-3, q=np.zeros((11, 3)),
                        qdot=np.zeros((11, 3)), ctrl=np.zeros((10, 3)), qacc=np.zeros((10, 3)),
                        signals={"H_obs": np.linspace(0.09, 0.09 + 0.01 * i, 10)})
        runs.append(saved_runs.Run(path=Path(f"x{i}.yaml"), scenario=s, summary={"checks": []},
                               trajectory=tr))
    figs = report_figures.clearance_comparison(runs, tmp_path)
    assert len(figs) == 1
    caption, png = figs[0]
    assert caption == "clearance, ex1_0 vs ex1_1"
    assert png.stat().st_size > 2000


def test_stills_skip_with_a_clear_message_when_no_backend_works(tmp_path, monkeypatch):
    scen = tmp_path / "s.yaml"
    scen.write_text(STOP_3R)
    monkeypatch.setattr(render, "backends", lambda: ("not_a_backend",))
    stills, message = render.render_stills({"planar3r": scen}, tmp_path / "out")
    assert stills == {}
    assert "robot stills skipped for planar3r" in message and "MUJOCO_GL" in message


def test_still_is_rendered_when_a_backend_works(checked):
    _, logs, _, md, page = checked
    png = logs / "figures" / "planar3r.png"
    if "robot stills skipped" in md:
        pytest.skip("no OpenGL backend here: " + md.split("robot stills skipped", 1)[1][:200])
    img = matplotlib.image.imread(png)
    assert img.shape[:2] == (render.HEIGHT, render.WIDTH)
    assert float(np.ptp(img[..., :3])) > 0.2
    assert "![planar3r](figures/planar3r.png)" in md


def test_link_clearance_from_mujoco_geometry_matches_the_recorded_H_obs():
    """Two independent measures of exercise 1's clearance agree where the links are clear."""
    path = SCENARIOS / "ex1_avoid_ii.yaml"
    from sim import runner

    res = runner.run(path)
    t, h = report_figures.link_clearance(res.robot, res.trajectory, max_points=len(res.trajectory.q))
    recorded = res.trajectory.signals["H_obs"].reshape(-1)
    np.testing.assert_allclose(h[:-1], recorded, rtol=0, atol=1e-9)
    assert h.min() > 0


def test_errata_are_shown_printed_vs_derived_offline(checked):
    _, logs, _, md, page = checked
    section = md.split("## Errata as computed differences", 1)[1]
    images = _images(section)
    shown = {line.split("![", 1)[1].split(":", 1)[0] for line in section.splitlines() if "![" in line}
    assert shown == {"E7", "E8"}  # only those a scenario of the report declares
    for src in images:
        assert (logs / src).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "http://" not in page.replace("http://www.w3.org", "") and "https://" not in page
    assert "<script" not in page
