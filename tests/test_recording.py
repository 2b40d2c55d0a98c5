"""The rerun recording: it loads with the SDK's own reader, with the expected entities,
row counts and values; the scene's poses match the arm's closed-form kinematics."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from sim import recording, runner, saved_runs
from sim.checks import compare
from sim.cli import main
from sim.loop import Simulation
from sim.model import build
from sim.runner import Result
from sim.scenario import load
from tests.conftest import SCENARIOS

SCENARIO = """\
model: planar3r
initial: {q: [0.3, -0.5, 0.8]}
controller: {type: stop_to_rest, T: 1.0}
duration: 0.25     # [s]
timestep: 1.0e-3   # [s]
"""
Q_GOAL = np.array([0.6, -0.2, 0.4])  # [rad] set point of the test's own PD law


class PD:
    """PD with gravity compensation: a law of the test's own, not an exercise's."""

    def reset(self, model, data):
        self.calls = 0

    def __call__(self, model, data):
        data.ctrl[:] = 40.0 * (Q_GOAL - data.qpos) - 4.0 * data.qvel + data.qfrc_bias
        self.calls += 1
        return data.ctrl


class EEPoint:
    """The end effector in the arm's plane (exam x, y = world x, z)."""

    name, shape = "closest_point", (2,)

    def __init__(self, model):
        self.site = model.site("ee").id

    def __call__(self, model, data, out):
        out[0] = data.site_xpos[self.site, 0]
        out[1] = data.site_xpos[self.site, 2]


class Clearance:
    """Distance of the end effector from a fixed point [m]."""

    name, shape = "clearance", (1,)

    def __init__(self, model):
        self.site = model.site("ee").id

    def __call__(self, model, data, out):
        out[0] = math.hypot(data.site_xpos[self.site, 0] - 1.0, data.site_xpos[self.site, 2])


class Block:
    """A (2, 2) signal, to check flattening: [[q1, q2], [q3, t]]."""

    name, shape = "block", (2, 2)

    def __call__(self, model, data, out):
        out[0, 0], out[0, 1], out[1, 0] = data.qpos
        out[1, 1] = data.time


@pytest.fixture(scope="module")
def result(tmp_path_factory) -> Result:
    path = tmp_path_factory.mktemp("scn") / "arm_pd.yaml"
    path.write_text(SCENARIO)
    s = load(path)
    robot = build(s.model, s.robot_params, timestep=s.timestep)
    sim = Simulation(robot.model)
    sim.reset(s.initial.q)
    traj = sim.run(PD(), s.n_steps, probes=[EEPoint(robot.model), Clearance(robot.model), Block()])
    checks = [compare("q_end", Q_GOAL, traj.q[-1], 0.5), compare("t_end", 0.25, traj.t[-1], 1e-12)]
    return Result(scenario=s, robot=robot, trajectory=traj, checks=checks, metrics={})


@pytest.fixture(scope="module")
def rrd(result, tmp_path_factory) -> Path:
    return recording.record(result, tmp_path_factory.mktemp("rec") / "arm_pd.rrd")


def chunks(path):
    """Temporal chunks by entity path (merged rows), and static chunks by path."""
    temporal, static = {}, {}
    for ch in RrdReader(path).stream().to_chunks():
        (static if ch.is_static else temporal).setdefault(ch.entity_path, []).append(ch)
    return temporal, static


def column(chs, name):
    """Column ``name`` of chunks, rows concatenated in time order."""
    rows = []
    for ch in chs:
        rb = ch.to_record_batch()
        times = rb.column("sim_time").to_numpy().astype("int64")  # [ns]
        values = rb.column(name).to_pylist()
        rows += list(zip(times, values, strict=True))
    rows.sort(key=lambda r: r[0])
    return np.array([r[0] for r in rows]), [r[1] for r in rows]


def test_scene_stride_and_rows():
    assert recording.scene_stride(1e-3) == 10
    assert recording.scene_stride(1e-4) == 100
    assert recording.scene_stride(0.05) == 1
    np.testing.assert_array_equal(recording.scene_rows(26, 10), [0, 10, 20, 25])
    np.testing.assert_array_equal(recording.scene_rows(21, 10), [0, 10, 20])


def test_rrd_loads_with_one_recording_and_one_blueprint(rrd):
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1
    assert reader.recordings()[0].application_id == recording.APP_ID
    assert not list(rrd.parent.glob(".*tmp*")), "temporary file left behind"


def test_entity_paths_and_row_counts(result, rrd):
    temporal, static = chunks(rrd)
    n = result.trajectory.n_steps
    assert n == 250
    frames = len(recording.scene_rows(n + 1, 10))  # 100 Hz scene of a 1 kHz run
    assert frames == 26
    expected = {
        "/timeseries/q": n + 1, "/timeseries/qdot": n + 1,
        "/timeseries/ctrl": n, "/timeseries/qacc": n,
        "/timeseries/closest_point": n, "/timeseries/clearance": n, "/timeseries/block": n,
        "/checks/q_end": 2, "/checks/t_end": 2,
        "/scene/robot/link1": frames, "/scene/robot/link2": frames,
        "/scene/robot/link3": frames, "/scene/ee_trace": frames,
        "/scene/closest_point": frames - 1,  # signals have no row for the final state
    }
    rows = {p: sum(ch.num_rows for ch in chs) for p, chs in temporal.items()}
    assert rows == expected
    for path in ("/scene/robot/link1/link1_geom", "/scene/robot/link3/link3_geom",
                 "/scene/world/base", "/checks/table", "/__properties/testbed", "/scene"):
        assert path in static, path
    assert all(ch.timeline_names == ["sim_time"] for chs in temporal.values() for ch in chs)


def test_series_hold_the_recorded_arrays_exactly(result, rrd):
    temporal, static = chunks(rrd)
    tr = result.trajectory
    t, q = column(temporal["/timeseries/q"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(q), tr.q)
    np.testing.assert_allclose(t * 1e-9, tr.t, rtol=0, atol=1e-9)
    _, ctrl = column(temporal["/timeseries/ctrl"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(ctrl), tr.ctrl)
    t, clr = column(temporal["/timeseries/clearance"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(clr), tr.signals["clearance"])
    np.testing.assert_allclose(t * 1e-9, tr.t[:-1], rtol=0, atol=1e-9)
    _, block = column(temporal["/timeseries/block"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(block), tr.signals["block"].reshape(-1, 4))
    names = static["/timeseries/block"][0].to_record_batch().column("SeriesLines:names")
    assert names.to_pylist()[0] == ["block[0, 0]", "block[0, 1]", "block[1, 0]", "block[1, 1]"]
    names = static["/timeseries/ctrl"][0].to_record_batch().column("SeriesLines:names")
    assert names.to_pylist()[0] == ["tau1", "tau2", "tau3"]


def test_checks_hold_analytic_beside_simulated(result, rrd):
    temporal, _ = chunks(rrd)
    t, rows = column(temporal["/checks/q_end"], "Scalars:scalars")
    c = result.checks[0]
    for row in rows:
        np.testing.assert_array_equal(row, [*c.analytic, *c.simulated])
    np.testing.assert_allclose(t * 1e-9, [0.0, 0.25], atol=1e-9)


def _rotate_x(quat_xyzw):
    x, y, z, w = quat_xyzw
    # First column of the rotation matrix of a unit quaternion.
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def test_scene_poses_match_closed_form_kinematics(result, rrd):
    """Body frames and the end-effector trace vs the 3R arm's own direct kinematics."""
    temporal, _ = chunks(rrd)
    l1, l2, l3 = result.robot.params.l
    tr = result.trajectory
    rows = recording.scene_rows(len(tr.t), 10)
    q = tr.q[rows]
    a1, a12, a123 = q[:, 0], q[:, 0] + q[:, 1], q.sum(axis=1)
    # Joint axes are -y: q > 0 turns +x towards +z (exam x, y = world x, z).
    origin3 = np.stack([l1 * np.cos(a1) + l2 * np.cos(a12), 0 * a1,
                        l1 * np.sin(a1) + l2 * np.sin(a12)], axis=1)
    ee = origin3 + l3 * np.stack([np.cos(a123), 0 * a1, np.sin(a123)], axis=1)
    t, pos = column(temporal["/scene/robot/link3"], "Transform3D:translation")
    np.testing.assert_allclose(np.array(pos)[:, 0], origin3, rtol=0, atol=1e-6)  # float32
    np.testing.assert_allclose(t * 1e-9, tr.t[rows], atol=1e-9)
    _, quat = column(temporal["/scene/robot/link3"], "Transform3D:quaternion")
    x_axis = np.array([_rotate_x(qq[0]) for qq in quat])
    np.testing.assert_allclose(x_axis, np.stack([np.cos(a123), 0 * a1, np.sin(a123)], axis=1),
                               rtol=0, atol=1e-6)
    _, pts = column(temporal["/scene/ee_trace"], "Points3D:positions")
    np.testing.assert_allclose(np.array(pts)[:, 0], ee, rtol=0, atol=1e-6)
    _, cp = column(temporal["/scene/closest_point"], "Points3D:positions")
    # The point signal in the arm's plane, lifted to world x-z.
    np.testing.assert_allclose(np.array(cp)[:, 0], ee[:-1], rtol=0, atol=1e-6)


def test_properties_hold_sdk_version_and_scenario_yaml(result, rrd):
    _, static = chunks(rrd)
    rb = static["/__properties/testbed"][0].to_record_batch()
    props = {name: rb.column(name).to_pylist()[0] for name in rb.schema.names if ":" not in name
             and not name.startswith("rerun")}
    props = {k: v[0] if isinstance(v, list) else v for k, v in props.items()}
    assert props["sdk_version"] == rr.__version__
    assert props["mujoco_version"] == mujoco.__version__
    assert props["scenario_yaml"] == SCENARIO
    assert props["scenario"] == "arm_pd"


def test_blueprint_puts_scene_beside_a_plot_per_signal(result):
    bp = recording.blueprint(result)
    root = bp.root_container
    assert isinstance(root, rrb.Horizontal)
    left, grid = root.contents
    assert isinstance(left.contents[0], rrb.Spatial3DView) and left.contents[0].origin == "scene"
    origins = [v.origin for v in grid.contents]
    for path in ("timeseries/q", "timeseries/ctrl", "timeseries/clearance",
                 "timeseries/closest_point", "timeseries/block", "timeseries/qdot", "checks"):
        assert path in origins, path


def test_failed_write_leaves_no_file(result, tmp_path, monkeypatch):
    def broken(self):
        raise RuntimeError("boom")

    monkeypatch.setattr(recording._Writer, "scene", broken)
    target = tmp_path / "x.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        recording.record(result, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(recording.viewer_command() is None, reason="rerun CLI not installed")
def test_rerun_cli_verifies_the_file(rrd):
    proc = subprocess.run([recording.viewer_command(), "rrd", "verify", str(rrd)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "verified without error" in proc.stdout + proc.stderr


def test_qpos_labels_name_every_joint():
    pr = build("pr_segment").model
    assert recording.qpos_labels(pr) == ["q1", "q2", "s"]
    assert recording.dof_labels(pr) == ["q1", "q2", "s"]


# --- the CLI: run records by default, --json keeps stdout to the JSON object ---------


@pytest.fixture()
def ex2_file(tmp_path):
    pytest.importorskip("sim.exercises.ex2.exercise")
    path = tmp_path / "short_stop.yaml"
    path.write_text("model: planar3r\ninitial: {q: [0.3, -0.5, 0.8], qdot: [0.5, -0.4, 0.6]}\n"
                    "controller: {type: stop_to_rest, T: 0.2}\nduration: 0.3\ntimestep: 1.0e-3\n")
    return path


def test_run_json_writes_recording_and_only_json_on_stdout(ex2_file, tmp_path, capsys,
                                                           monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    logs = tmp_path / "logs"
    status = main(["run", str(ex2_file), "--json", "--logs", str(logs), "--viewer"])
    out, err = capsys.readouterr()
    obj = json.loads(out)  # the whole of stdout is one JSON object
    assert obj["scenario"] == "short_stop"
    assert status in (0, 1)
    assert (logs / "short_stop.rrd").is_file()
    assert "recording:" in err and "no display" in err
    assert len(RrdReader(logs / "short_stop.rrd").recordings()) == 1


def test_run_log_path_and_no_log(ex2_file, tmp_path, capsys):
    target = tmp_path / "elsewhere" / "mine.rrd"
    main(["run", str(ex2_file), "--log", str(target)])
    assert target.is_file()
    assert f"recording: {target}" in capsys.readouterr().out
    logs = tmp_path / "logs2"
    main(["run", str(ex2_file), "--no-log", "--logs", str(logs)])
    assert not logs.exists()


def test_play_without_display_says_how_to_view(rrd, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("a display is assumed off Linux")
    assert main(["play", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert f"rerun {rrd}" in out or f"{Path(recording.viewer_command() or 'rerun')} {rrd}" in out
    assert "--web-viewer" in out


def test_play_missing_file_is_bad_input(tmp_path, capsys):
    assert main(["play", str(tmp_path / "none.rrd")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_viewer_command_is_the_venvs_rerun():
    exe = recording.viewer_command()
    if exe is None:
        pytest.skip("rerun CLI not installed")
    assert Path(exe).name == "rerun" and (Path(exe).is_file() or shutil.which(exe))


def test_a_velocity_laws_command_is_recorded_beside_ctrl(tmp_path):
    # Exercise 1's law returns q'_r, which the velocity loop turns into ctrl: the
    # recording and the saved arrays keep both; a torque law's command is its ctrl.
    res = runner.run(SCENARIOS / "ex1_avoid_ii.yaml")
    path = recording.record(res, tmp_path / "ex1.rrd")
    temporal, _ = chunks(path)
    _, cmd = column(temporal["/timeseries/command"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(cmd), res.trajectory.command)
    assert not np.array_equal(res.trajectory.command, res.trajectory.ctrl)
    saved_runs.save_trajectory(res.trajectory, tmp_path / "ex1.npz")
    back = saved_runs.load_trajectory(tmp_path / "ex1.npz")
    np.testing.assert_array_equal(back.command, res.trajectory.command)
    torque = runner.run(SCENARIOS / "ex2_rpr.yaml")
    assert not recording.has_own_command(torque.trajectory)
