"""Robustness (issue 9): bad input, infeasible set-ups, singular states, divergence, Ctrl-C.

One section per case of the issue. Bad input and infeasible set-ups go through the
``testbed`` command (exit 2, one line naming file and key, nothing written, no step
taken); the singular and degenerate runs are checked against the closed forms at every
step; the divergent scenario (tests/data/diverge.yaml) and the interruptions run in real
subprocesses where the exit status and the streams are what a user sees. The
property-based tests close the file: random scenario files load and prepare or are
refused cleanly, and random configurations keep the analytic and MuJoCo models equal.

Set TESTBED_FUZZ_EXAMPLES to change the number of random scenario files (default 1000).
"""

from __future__ import annotations

import contextlib
import copy
import io
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from rerun.chunk import RrdReader

from controllers.min_energy_velocity import min_energy_velocity
from sim import report, runner, saved_runs
from sim.analytic import planar3r, rpr
from sim.analytic.pr_segment import PRSegment
from sim.errors import EXIT_BAD_INPUT, ScenarioError, SimulationError
from sim.loop import Simulation
from sim.model import MJCF_DIR, build, full_mass_matrix
from sim.params import Planar3RParams, PRSegmentParams, RPRParams
from sim.scenario import load, parse
from tests.conftest import ROOT, SCENARIOS

DATA = Path(__file__).resolve().parent / "data"
DIVERGE = DATA / "diverge.yaml"
QBAR = [math.pi / 4, 0.25, -math.pi / 4]
FUZZ_EXAMPLES = int(os.environ.get("TESTBED_FUZZ_EXAMPLES", "1000"))


def merged(base: dict, **changes) -> dict:
    """A deep copy of ``base`` with ``changes`` set at "a__b" key paths (None deletes).

    ``base`` is plain YAML data (dicts, lists, numbers, strings): copied as it is, not
    through a YAML round trip, which took half the fuzz test's time.
    """
    doc = copy.deepcopy(base)
    for path, value in changes.items():
        *parents, last = path.split("__")
        node = doc
        for p in parents:
            node = node.setdefault(p, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return doc


# Bases of the three exercises: one-step or short runs, valid as they are.
EX1 = {"model": "rpr", "initial": {"q": QBAR},
       "obstacle": {"center": [0.1 + 0.45 * math.sqrt(2), -0.1], "radius": 0.05},
       "task": {"pdot_d": [1.0, -1.0]},
       "controller": {"type": "min_energy_velocity_avoid", "alpha": 1.0},
       "duration": 0.001, "timestep": 0.001}
EX2 = {"model": "planar3r", "initial": {"q": [0.1, 0.2, 0.3], "qdot": [0.5, -0.4, 0.3]},
       "controller": {"type": "stop_to_rest", "T": 0.5, "A_max": [5.0, 5.0, 5.0]},
       "duration": 0.6, "timestep": 0.001}
EX3 = {"model": "pr_segment", "controller": {"type": "constrained_inverse_dynamics", "T": 2.0},
       "duration": 2.0, "timestep": 2e-4}


def _link2_point(u: float) -> list[float]:
    """A point of link 2 at q-bar, fraction u from its lower end A to joint 3."""
    pts = rpr.link_points(RPRParams(), np.array(QBAR))
    return (pts[2] + u * (pts[3] - pts[2])).tolist()


def _p0() -> np.ndarray:
    return rpr.fk(RPRParams(), np.array(QBAR))


@pytest.fixture
def no_stepping(monkeypatch):
    """Any step of a scenario that should have been refused fails the test."""

    def refuse(*args, **kwargs):
        raise AssertionError("stepped a scenario that should have been refused")

    monkeypatch.setattr(Simulation, "run", refuse)


def run_cli(*args) -> tuple[int, str, str]:
    """``testbed ARGS`` in-process, its streams captured (for use inside hypothesis)."""
    from sim.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def popen(*args, cwd: Path = ROOT) -> subprocess.Popen:
    """``python -m sim ARGS`` in a fresh interpreter that takes Ctrl-C as a user's shell does.

    A background job of a non-interactive shell inherits SIGINT ignored, and Python then
    never raises KeyboardInterrupt: the child restores the default before it starts.
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "sim", *map(str, args)], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def temporaries(folder: Path) -> list[str]:
    """Files a writer left under a temporary name (hidden, or with .tmp in the name)."""
    return sorted(p.name for p in folder.rglob("*") if p.name.startswith(".") or ".tmp" in p.name)


# --- 1. bad input, and 2. infeasible set-ups: exit 2 before any step ----------------------

BAD = [
    # (base, changes, key, words)
    pytest.param(EX2, {"params": {"m": [4.0, float("inf"), 2.0]}}, "params.m",
                 "item 1: expected a finite number", id="inf-mass"),
    pytest.param(EX1, {"params": {"l1": float("nan")}}, "params.l1",
                 "Input should be a finite number", id="nan-length"),
    pytest.param(EX1, {"params": {"l3": 0.0}}, "params.l3", "greater than 0, got 0.0",
                 id="zero-length"),
    pytest.param(EX3, {"params": {"L": -1.0}}, "params.L", "greater than 0, got -1.0",
                 id="negative-length"),
    pytest.param(EX1, {"params": {"m2": 0.0}}, "params.m2", "greater than 0, got 0.0",
                 id="zero-mass"),
    pytest.param(EX1, {"obstacle__radius": 0.0}, "obstacle.radius", "greater than 0",
                 id="zero-radius"),
    pytest.param(EX1, {"obstacle__radius": float("nan")}, "obstacle.radius",
                 "Input should be a finite number", id="nan-radius"),
    pytest.param(EX2, {"timestep": 0.0}, "timestep", "greater than 0", id="zero-timestep"),
    pytest.param(EX2, {"timestep": float("inf")}, "timestep", "Input should be a finite number",
                 id="inf-timestep"),
    pytest.param(EX2, {"duration": -1.0}, "duration", "greater than 0", id="negative-duration"),
    pytest.param(EX2, {"duration": 0.0}, "duration", "greater than 0", id="zero-duration"),
    pytest.param(EX2, {"duration": "long"}, "duration", "Input should be a valid number",
                 id="wrong-type"),
    pytest.param(EX2, {"initial__qdot": [0.5, -0.4]}, "initial.qdot", "expected 3 numbers, got 2",
                 id="wrong-length"),
    pytest.param(EX1, {"task": {"pdot": [1.0, 1.0]}}, "task.pdot",
                 "unknown key (did you mean 'pdot_d'?)", id="misspelled-nested-key"),
    pytest.param(EX1, {"initial__q": [0.5, 0.9, 0.0]}, "initial.q",
                 "item 1 (q2): expected a value in [0, 0.7], got 0.9", id="q2-beyond-l2"),
    pytest.param(EX2, {"control_period": 0.0025}, "control_period",
                 "expected a whole multiple of timestep 0.001 s, got 0.0025 s",
                 id="control-period-not-a-multiple"),
    pytest.param(EX2, {"duration": 0.0015}, "duration", "expected a whole number of timesteps",
                 id="duration-not-a-multiple"),
    # Infeasible set-ups of the list 2.
    pytest.param(EX2, {"controller__T": 0.0}, "controller.T", "greater than 0, got 0.0",
                 id="ex2-T-zero"),
    pytest.param(EX3, {"controller__T": -2.0}, "controller.T", "greater than 0, got -2.0",
                 id="ex3-T-negative"),
    pytest.param(EX3, {"controller__T": float("nan")}, "controller.T",
                 "Input should be a finite number", id="ex3-T-nan"),
    pytest.param(EX2, {"controller__A_max": [5.0, 0.0, 5.0]}, "controller.A_max",
                 "item 1: expected a positive number, got 0.0", id="A_max-zero"),
    pytest.param(EX2, {"controller__A_max": [-5.0, 5.0, 5.0]}, "controller.A_max",
                 "item 0: expected a positive number, got -5.0", id="A_max-negative"),
    pytest.param(EX1, {"obstacle__center": _link2_point(0.3)}, "initial.q",
                 "expected the robot's body outside the obstacle at t = 0 (H_obs(q0) > 0",
                 id="body-starts-in-obstacle"),
    pytest.param(EX1, {"obstacle__center": _link2_point(0.0), "obstacle__radius": 0.01},
                 "initial.q", "got H_obs = -0.01 m: link 2 starts inside it",
                 id="obstacle-centre-on-a-link-end"),
    pytest.param(EX1, {"task__pdot_d": [1.0, 1.0], "duration": 0.5}, "task.pdot_d",
                 "expected the desired path p_d(t) = p(0) + pdot_d t, t in [0, 0.5] s, within "
                 "the RPR's reach 0.1 m <= |p| <= 1.182 m", id="path-leaves-the-reach"),
    pytest.param(EX1, {"task__pdot_d": (-_p0()).tolist(), "duration": 1.0}, "task.pdot_d",
                 "got |p_d(1 s)| = 0 m", id="path-into-the-hole-at-the-base"),
]


@pytest.mark.parametrize(("base", "changes", "key", "words"), BAD)
def test_bad_or_infeasible_input_exits_2_naming_file_and_key(tmp_path, cli, no_stepping, base,
                                                             changes, key, words):
    doc = merged(base, **{k: v for k, v in changes.items() if "__" in k})
    doc.update({k: v for k, v in changes.items() if "__" not in k})
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "bad.rrd").write_bytes(b"a previous recording")
    res = cli("run", path, "--logs", logs)
    assert res.code == EXIT_BAD_INPUT, res.err
    assert res.out == ""
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.err
    assert lines[0].startswith(f"testbed: {path}: "), lines[0]
    assert f": {key}: " in lines[0] or f"; {key}: " in lines[0], lines[0]
    assert words in lines[0]
    # Nothing written, nothing overwritten.
    assert sorted(p.name for p in logs.iterdir()) == ["bad.rrd"]
    assert (logs / "bad.rrd").read_bytes() == b"a previous recording"


def test_yaml_tag_that_would_construct_an_object_exits_2_and_runs_nothing(tmp_path, cli):
    # In-process (sim.cli.main): a tag constructed here would run os.system all the same;
    # the console script's own status 2 with one line is test_exit_codes'.
    flag = tmp_path / "constructed"
    path = tmp_path / "tag.yaml"
    path.write_text(f"model: !!python/object/apply:os.system ['touch {flag}']\n"
                    "controller: {type: stop_to_rest, T: 1}\nduration: 1\n")
    res = cli("run", path)
    assert res.code == EXIT_BAD_INPUT and res.out == ""
    assert res.err.startswith(f"testbed: {path}: line 1, column 8: not valid YAML")
    assert len(res.err.strip().splitlines()) == 1 and "Traceback" not in res.err
    assert not flag.exists()


@pytest.mark.parametrize("kind", ["missing", "malformed"])
def test_missing_or_malformed_mjcf_exits_2_with_mujocos_message_and_the_file(
        tmp_path, cli, no_stepping, kind):
    arm = tmp_path / "arm.xml"
    if kind == "malformed":
        arm.write_text((MJCF_DIR / "pr_segment.xml").read_text().replace("</worldbody>", ""))
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump({**EX2, "model": {"mjcf": "arm.xml", "plane": "xz"}}))
    res = cli("run", path, "--no-log")
    assert res.code == EXIT_BAD_INPUT and res.out == ""
    line = res.err.strip()
    assert "\n" not in line and "Traceback" not in line
    if kind == "missing":
        assert line == f"testbed: {path}: model.mjcf: no such MJCF file: {arm}"
    else:  # MuJoCo's own words: the XML parser's complaint
        assert line.startswith(f"testbed: {path}: model.mjcf: cannot load MJCF {arm}: ")
        assert "XML" in line


@pytest.mark.parametrize(("params", "words"), [
    ({"l2": 1e-92, "l3": 1e-92}, "MuJoCo rejected the model: Error: fromto points too close"),
    ({"l1": 1e300}, "params: expected parameters whose inertias are finite numbers"),
    ({"Ip": 1e300}, "initial: expected an initial state MuJoCo accepts, got MuJoCo warning "
                    "INERTIA (joint q1): Inertia matrix is too close to singular"),
], ids=["lengths-mujoco-refuses", "length-whose-inertia-overflows", "inertia-mujoco-flags"])
def test_parameters_in_range_but_unusable_exit_2_naming_the_scenario(tmp_path, cli, no_stepping,
                                                                     params, words):
    # Found by the fuzz test below: positive and finite, yet no model can be built.
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(merged(EX1, params=params)))
    res = cli("run", path, "--no-log")
    assert res.code == EXIT_BAD_INPUT and res.out == ""
    line = res.err.strip()
    assert "\n" not in line and line.startswith(f"testbed: {path}: ") and words in line


def test_check_writes_no_results_for_a_bad_file(tmp_path, cli):
    scn = tmp_path / "scn"
    scn.mkdir()
    (scn / "bad.yaml").write_text(yaml.safe_dump(merged(EX2, controller__T=-1.0)))
    res = cli("check", scn, "--logs", tmp_path / "logs", "--no-report")
    assert res.code == EXIT_BAD_INPUT
    assert "ERROR  bad.yaml: " in res.out and "controller.T: " in res.out
    assert not (tmp_path / "logs").exists() or not list((tmp_path / "logs").iterdir())


# --- the RPR's reach, which the path check uses ------------------------------------------


@pytest.mark.parametrize("params", [
    {}, {"l1": 0.2, "l2": 0.3, "l3": 0.3}, {"l1": 0.2, "l2": 0.1, "l3": 0.6}],
    ids=["exam: l3 < l1", "l1 < l3 < sqrt(l1^2 + l2^2)", "l3 > sqrt(l1^2 + l2^2)"])
def test_reach_is_the_annulus_mujocos_end_effector_covers(params):
    robot = build("rpr", params)
    p, m = robot.params, robot.model
    r_min, r_max = rpr.reach(p, robot.joint_range(1))
    d = mujoco.MjData(m)
    ee = m.site("ee").id

    def radius(q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        return float(np.linalg.norm(d.site_xpos[ee, :2]))

    # The extremes are reached exactly (q1 plays no part): r_max with link 3 along the
    # line from the base to joint 3 at q2 = l2, r_min at q2 = 0 folded back, or where
    # the circle of link 3 passes through the base.
    assert radius([0.3, p.l2, math.atan2(p.l2, p.l1)]) == pytest.approx(r_max, abs=1e-12)
    rho_hi = math.hypot(p.l1, p.l2)
    if p.l3 < p.l1:
        q_min = [0.3, 0.0, math.pi]
    elif p.l3 > rho_hi:
        q_min = [0.3, p.l2, math.atan2(p.l2, p.l1) - math.pi]
    else:
        q2 = math.sqrt(p.l3**2 - p.l1**2)
        q_min = [0.3, q2, math.atan2(-q2, -p.l1)]
    assert radius(q_min) == pytest.approx(r_min, abs=1e-12)
    # And no configuration in the joint ranges goes beyond them.
    grid = np.stack(np.meshgrid(np.linspace(-math.pi, math.pi, 5), np.linspace(0.0, p.l2, 41),
                                np.linspace(-math.pi, math.pi, 181)), axis=-1).reshape(-1, 3)
    radii = np.array([radius(q) for q in grid])
    assert radii.max() <= r_max + 1e-12 and radii.min() >= r_min - 1e-12
    assert radii.max() > r_max - 1e-3 and radii.min() < r_min + 1e-3 + 0.02 * (p.l3 > p.l1)


@pytest.mark.parametrize(("target", "accepted"), [(-1e-3, True), (1e-3, False)])
def test_path_check_is_tight_at_the_outer_radius(target, accepted):
    # A radial line from p(0) ending 1 mm inside or outside r_max.
    p0 = _p0()
    r_max = rpr.reach(RPRParams())[1]
    v = (r_max + target - np.linalg.norm(p0)) / 0.5 * p0 / np.linalg.norm(p0)
    sc = parse(merged(EX1, task__pdot_d=v.tolist(), duration=0.5), source="edge.yaml")
    if accepted:
        runner.prepare(sc)
    else:
        with pytest.raises(ScenarioError, match=r"edge.yaml: task.pdot_d: .*got \|p_d\(0.5 s\)\|"):
            runner.prepare(sc)


# --- 3. singular and degenerate states during a run ----------------------------------------

SINGULAR = {"model": "rpr", "initial": {"q": [0.0, 0.0, -0.3]}, "task": {"pdot_d": [0.2, 0.2]},
            "controller": {"type": "min_energy_velocity", "kp": 20.0, "kv": 200.0,
                           "sigma_min": 1e-3, "damping": 1e-3},
            "duration": 1.0, "timestep": 0.001}


@pytest.fixture(scope="module")
def singular_run():
    return runner.run(parse(SINGULAR, source="singular.yaml"))


def test_run_through_the_singularity_is_damped_counted_and_finite(singular_run):
    """q2 = 0 and q3 = 0: J's columns are parallel, J M^-1 J^T drops rank; the run crosses it."""
    r = singular_run
    tr, p = r.trajectory, r.robot.params
    cfg = r.scenario.controller
    lam = np.empty(tr.n_steps)
    for k, q in enumerate(tr.q[:-1]):
        J, M = rpr.jacobian(p, q), rpr.mass_matrix(p, q)
        lam[k] = np.linalg.eigvalsh(J @ np.linalg.solve(M, J.T)).min()
    k = int(np.argmin(lam))
    assert lam[k] < 1e-6, "the run does not come near the singularity"
    assert abs(tr.q[k, 1]) < 5e-3 and abs(tr.q[k, 2]) < 5e-3  # q2 ~ 0, q3 crossing 0
    assert tr.q[0, 2] < 0 < tr.q[-1, 2]
    # Damped exactly where the smallest singular value is under sigma_min, and counted.
    damped = tr.signals["damped"][:, 0].astype(bool)
    borderline = np.abs(lam - cfg.sigma_min) < 1e-9
    np.testing.assert_array_equal(damped[~borderline], lam[~borderline] < cfg.sigma_min)
    assert damped.sum() > 0 and r.metrics["damped_solves"] == damped.sum()
    # No NaN ever reaches MuJoCo's controls; the command stays bounded.
    assert np.isfinite(tr.ctrl).all() and np.isfinite(tr.command).all()
    # The damped command is the numpy reference's damped solve at every damped state.
    p0 = rpr.fk(p, tr.q[0])
    pdot_d = np.array(r.scenario.task.pdot_d)
    for k in np.flatnonzero(damped)[::7]:
        q = tr.q[k]
        v = pdot_d + cfg.kp * (p0 + pdot_d * tr.t[k] - rpr.fk(p, q))
        ref = min_energy_velocity(rpr.mass_matrix(p, q), rpr.jacobian(p, q), v,
                                  sigma_min=cfg.sigma_min, damping=cfg.damping)
        np.testing.assert_allclose(tr.signals["qdot_task"][k], ref, rtol=0, atol=1e-6)
    # Past the singularity the task is tracked again.
    assert r.metrics["final_tracking_error"] < 1e-3


def test_damped_solves_are_in_the_metrics_json_and_the_recording(singular_run, tmp_path):
    from sim import recording

    r = singular_run
    n = int(r.trajectory.signals["damped"].sum())
    assert r.as_dict()["metrics"]["damped_solves"] == n > 0
    rrd = recording.record(r, tmp_path / "singular.rrd")
    rows = []
    for ch in RrdReader(rrd).stream().to_chunks():
        if ch.entity_path == "/timeseries/damped" and not ch.is_static:
            rows += ch.to_record_batch().column("Scalars:scalars").to_pylist()
    assert len(rows) == r.trajectory.n_steps
    assert sum(v[0] for v in rows) == n


def _gradient_bound(p: RPRParams) -> np.ndarray:
    """|dH/dq_i| <= max over body points a of |da/dq_i|: (r_max, 1, l3) for the RPR.

    q1 turns every point about the base (|z x a| = |a| <= r_max), q2 slides links 2 and 3
    at unit speed, q3 turns link 3 about joint 3 (|a - Q3| <= l3). H_obs is a minimum of
    such distances, so its central differences at a switch obey the same bound.
    """
    return np.array([rpr.reach(p)[1], 1.0, p.l3])


def _avoid(**changes) -> dict:
    doc = yaml.safe_load((SCENARIOS / "ex1_avoid_ii.yaml").read_text())
    doc["obstacle"].pop("outcome")
    doc["task"].pop("max_tracking_error")
    for k, v in changes.items():
        doc[k] = {**doc[k], **v} if isinstance(v, dict) else v
    return doc


def test_clearance_gradient_at_switches_of_the_closest_link_is_bounded():
    # An obstacle near joint 1, which links 1 and 2 pass in turn under law [ii].
    sc = parse(_avoid(obstacle={"center": [0.1, 0.4]}, duration=1.0), source="switch.yaml")
    r = runner.run(sc)
    tr = r.trajectory
    exp = runner.prepare(sc).experiment
    links = exp.summarize(tr).closest_link
    assert len(set(links.tolist())) >= 2, "the closest link never switches"
    fd = tr.signals["fd_fallback"][:, 0].astype(bool)
    assert fd.sum() > 0 and r.metrics["fd_fallbacks"] == fd.sum()
    grad = tr.signals["grad_H_obs"]
    assert np.isfinite(grad).all()
    assert (np.abs(grad) <= _gradient_bound(r.robot.params) + 1e-9).all()
    assert np.isfinite(tr.ctrl).all()
    assert r.metrics["min_clearance"] > 0 and r.metrics["collided"] == 0


def test_obstacle_on_the_end_effectors_path_is_reported_not_a_crash():
    # P must follow the line through the obstacle's centre: the task has priority over
    # avoidance in (6), so the run reports the collision of link 3 instead of failing.
    doc = _avoid()
    p0 = rpr.fk(RPRParams(), np.array(doc["initial"]["q"]))
    centre = p0 + np.array(doc["task"]["pdot_d"]) * 0.75
    r = runner.run(parse(_avoid(obstacle={"center": centre.tolist(), "radius": 0.03}),
                         source="through.yaml"))
    tr = r.trajectory
    assert r.trajectory.n_steps == r.scenario.n_steps
    assert np.isfinite(tr.ctrl).all() and np.isfinite(tr.signals["grad_H_obs"]).all()
    assert (np.abs(tr.signals["grad_H_obs"]) <= _gradient_bound(r.robot.params) + 1e-9).all()
    assert r.metrics["max_tracking_error"] < 1e-3
    assert r.metrics["collided"] == 1 and r.metrics["min_clearance_link"] == 3
    # The deepest point: P at the centre, H = -r, when p_d(t) passes it.
    assert r.metrics["min_clearance"] == pytest.approx(-0.03, abs=1e-4)
    assert r.metrics["min_clearance_time"] == pytest.approx(0.75, abs=2e-3)


# --- 4. divergence: exit 3, the recording so far, the report marks it failed ---------------


def _diverged() -> SimulationError:
    with pytest.raises(SimulationError) as info:
        runner.run(DIVERGE)
    return info.value


def test_divergent_scenario_keeps_the_rows_before_the_failing_step():
    exc = _diverged()
    assert 3 <= exc.step <= 50 and exc.time == pytest.approx(exc.step * 1e-3, abs=1e-12)
    assert exc.joint in ("q1", "q2", "q3") and "BADCTRL" in exc.warning
    assert exc.exit_code == 3
    tr = exc.trajectory
    assert tr.n_steps == exc.step and len(tr.q) == exc.step + 1
    assert tr.t[-1] == pytest.approx(exc.time, abs=1e-12)
    assert np.isfinite(tr.q).all() and np.isfinite(tr.ctrl).all()
    # The result the CLI records: no checks, the failure named.
    res = exc.result
    assert res.checks == [] and not res.passed and not res.as_expected
    assert res.failure["step"] == exc.step and res.failure["warning"] == exc.warning
    # What the description says: the task error grows about fourfold a step.
    p = res.robot.params
    pd = tr.q.shape[0]
    p0 = rpr.fk(p, tr.q[0])
    err = [np.linalg.norm(rpr.fk(p, tr.q[k]) - p0 - np.array([0.2, -0.2]) * tr.t[k])
           for k in range(pd)]
    growth = np.array(err[3:7]) / np.array(err[2:6])
    assert ((growth > 3.0) & (growth < 5.0)).all(), growth


def test_divergence_is_not_hidden_by_a_reset():
    # MuJoCo would reset the state to qpos0 and go on; the model disables that, and the
    # data still holds the diverged state when the loop stops.
    p = runner.prepare(load(DIVERGE))
    with pytest.raises(SimulationError):
        p.simulation.run(p.experiment.controller, p.scenario.n_steps, probes=p.experiment.probes)
    d = p.simulation.data
    assert d.warning.number.any()
    assert not (np.abs(np.nan_to_num(d.qvel, nan=np.inf)) < 1e10).all()
    assert d.time > 0


def test_run_of_the_divergent_scenario_exits_3_and_records_what_was_run(tmp_path):
    exc = _diverged()
    rrd = tmp_path / "diverge.rrd"
    proc = subprocess.run([sys.executable, "-m", "sim", "run", str(DIVERGE), "--log", str(rrd)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"testbed: simulation failed at step {exc.step} "
                               f"(t = {exc.time:g} s), joint {exc.joint}, MuJoCo warning ")
    assert "diverge: FAILED" in proc.stdout and f"recording: {rrd}" in proc.stdout
    # Closed properly: one recording, the rows run before the failing step, no temporary.
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1
    rows = {}
    for ch in reader.stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    assert rows["/timeseries/q"] == exc.step + 1 and rows["/timeseries/ctrl"] == exc.step
    assert temporaries(tmp_path) == []


def test_run_json_of_the_divergent_scenario_names_the_failure(cli):
    res = cli("run", DIVERGE, "--json", "--no-log")
    assert res.code == 3
    obj = json.loads(res.out)
    assert obj["passed"] is False and obj["checks"] == []
    assert obj["failure"]["step"] == _diverged().step and "BADCTRL" in obj["failure"]["warning"]


def test_check_saves_the_failed_run_and_the_report_marks_it(tmp_path, cli, monkeypatch):
    # The robot's still (a child process rendering it) is test_report's: none here.
    monkeypatch.setattr(report, "render_stills", lambda per_robot, out_dir: ({}, ""))
    scn = tmp_path / "scn"
    scn.mkdir()
    (scn / "a.yaml").write_text((SCENARIOS / "ex1_i.yaml").read_text())
    (scn / "diverge.yaml").write_text(DIVERGE.read_text())
    logs = tmp_path / "logs"
    res = cli("check", scn, "--logs", logs)
    assert res.code == 3
    assert "ok   ex1_i: 6/6 checks pass" in res.out
    assert "FAILED diverge: simulation failed at step" in res.out
    assert "2 scenarios: 1 as expected, 1 not" in res.out
    summary = json.loads((logs / "diverge.json").read_text())
    step = summary["failure"]["step"]
    assert summary["passed"] is False and summary["checks"] == []
    assert saved_runs.load_trajectory(logs / "diverge.npz").n_steps == step
    assert len(RrdReader(logs / "diverge.rrd").recordings()) == 1
    md = (logs / "report.md").read_text()
    law = "`controllers.min_energy_velocity:MinEnergyVelocity`"
    # The exam's law itself diverged: its commands equal law (2), no term is named.
    assert f"| [diverge](#scenario-diverge) | {law} | rpr | pass | - | NO: simulation failed " \
           f"at step {step} | no term named |" in md
    assert "**FAILED**: `simulation failed at step" in md
    assert temporaries(logs) == []
    # The report reads the saved failure back; it does not run the scenario again.
    runs = {r.name: r for r in report.write_report(scn, logs, stills=False)["runs"]}
    assert not runs["diverge"].rerun and runs["diverge"].summary["failure"]["step"] == step


class Scripted:
    """Writes a fixed command from t0 on; optionally raises once MuJoCo has warned."""

    def __init__(self, command, t0, *, fail_after_warning=False, fail_at=None):
        self.command, self.t0 = np.asarray(command, float), t0
        self.fail_after_warning, self.fail_at = fail_after_warning, fail_at

    def reset(self, m, d):
        pass

    def __call__(self, m, d):
        if self.fail_after_warning and d.warning.number.any():
            raise ZeroDivisionError("float division by zero")
        if self.fail_at is not None and d.time >= self.fail_at - 1e-12:
            raise ZeroDivisionError("a bug of the law")
        d.ctrl[:] = self.command if d.time >= self.t0 - 1e-12 else 0.0
        return d.ctrl


def test_controller_failing_on_a_state_mujoco_flagged_is_the_divergence():
    # A huge torque on a light link at step 120; the law then divides by zero (as a
    # law fed a diverged state does) before the loop reads the counters at step 200.
    sim = Simulation(build("planar3r", {"m": [1.0, 1.0, 1e-6]}).model)
    sim.reset([0.0, 0.0, 0.0])
    with pytest.raises(SimulationError) as info:
        sim.run(Scripted([0.0, 0.0, 1e9], 0.12, fail_after_warning=True), 1000)
    exc = info.value
    assert exc.step == 120 and exc.trajectory.n_steps == 120
    assert isinstance(exc.__context__, ZeroDivisionError)


def test_controller_bug_on_a_sane_state_is_not_masked():
    sim = Simulation(build("planar3r").model)
    sim.reset([0.0, 0.0, 0.0])
    with pytest.raises(ZeroDivisionError, match="a bug of the law"):
        sim.run(Scripted([0.0, 0.0, 0.0], 0.0, fail_at=0.15), 1000)


# --- 5. interruptions: Ctrl-C keeps what is finished, exits 130 ----------------------------


def test_ctrl_c_during_check_keeps_the_finished_results_and_exits_130(tmp_path):
    scn = tmp_path / "scn"
    scn.mkdir()
    (scn / "a_first.yaml").write_text((SCENARIOS / "ex1_i.yaml").read_text())
    long = yaml.safe_load((SCENARIOS / "ex2_planar3r.yaml").read_text())
    long.update(name="b_long", duration=300.0)  # 3 million steps: minutes, if not stopped
    (scn / "b_long.yaml").write_text(yaml.safe_dump(long))
    (scn / "c_never.yaml").write_text((SCENARIOS / "ex1_ii.yaml").read_text())
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "b_long.json").write_text("results of an earlier complete run\n")
    proc = popen("check", scn, "--logs", logs)
    deadline = time.monotonic() + 90
    while not (logs / "ex1_i.rrd").exists():  # the first scenario's last file
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.3)  # into the long one
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err
    assert err.strip() == f"testbed: interrupted after 1 of 3 scenarios; their results are in {logs}"
    assert "ok   ex1_i: 6/6 checks pass" in out
    # Stepping when the signal came (the usual case), or still setting it up.
    assert "INTERRUPT b_long: stopped at t = " in out or "b_long" not in out
    # The finished scenario's results load; nothing of the interrupted one was written,
    # its earlier results are as they were; the third never ran; no temporary is left.
    assert json.loads((logs / "ex1_i.json").read_text())["passed"] is True
    assert saved_runs.load_trajectory(logs / "ex1_i.npz").n_steps == 1
    assert len(RrdReader(logs / "ex1_i.rrd").recordings()) == 1
    assert sorted(p.name for p in logs.iterdir()) == [
        "b_long.json", "ex1_i.json", "ex1_i.npz", "ex1_i.rrd"]
    assert (logs / "b_long.json").read_text() == "results of an earlier complete run\n"
    assert temporaries(logs) == []


def cpu_seconds(pid: int) -> float:
    """The CPU time a process has used so far [s] (user + system, from /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# The signal comes once the command has used 4 s of CPU: past its imports (about 2 s of
# CPU, however loaded the machine: a wall-clock wait landed in them on a loaded one, where
# a signal during MuJoCo's own native module init surfaces as an ImportError), well
# before the sweep's end.
def test_ctrl_c_during_a_sweep_exits_130_without_a_traceback():
    proc = popen("sweep", SCENARIOS / "ex2_planar3r.yaml", "--n", "500")  # ~25 s if let run
    deadline = time.monotonic() + 120
    while cpu_seconds(proc.pid) < 4.0:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert out == "" and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("testbed: ") and "interrupted" in lines[0]


def test_interrupted_run_records_what_was_run_and_exits_130(tmp_path, monkeypatch, cli):
    calls = []
    check_chunk = Simulation._check_chunk

    def interrupt_on_third_chunk(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return check_chunk(self, *args, **kwargs)

    monkeypatch.setattr(Simulation, "_check_chunk", interrupt_on_third_chunk)
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(EX2))
    rrd = tmp_path / "arm.rrd"
    res = cli("run", path, "--log", rrd)
    assert res.code == 130
    assert res.out.startswith("arm: INTERRUPTED at t = 0.2 s\n  no checks: the run stopped "
                              "after 200 step(s) of 600")
    rows = sum(ch.num_rows for ch in RrdReader(rrd).stream().to_chunks()
               if ch.entity_path == "/timeseries/q" and not ch.is_static)
    assert rows == 201  # two whole chunks of 100 steps and the state they reached
    assert temporaries(tmp_path) == []


@pytest.fixture
def sigint_default():
    """SIGINT raising KeyboardInterrupt in this process, whatever pytest was started with
    (a background job inherits it ignored), and the disposition restored after."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_interrupt_while_a_scenarios_files_are_written_is_held_until_they_are(
        tmp_path, sigint_default):
    from sim.cli import _deferred_interrupt

    written = []
    with pytest.raises(KeyboardInterrupt):
        with _deferred_interrupt():
            os.kill(os.getpid(), signal.SIGINT)
            written.append("json")
            written.append("npz")
    assert written == ["json", "npz"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_where_sigint_is_ignored_writing_the_files_keeps_it_ignored(sigint_default):
    from sim.cli import _deferred_interrupt

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    written = []
    with _deferred_interrupt():  # no KeyboardInterrupt after: the signal is ignored
        os.kill(os.getpid(), signal.SIGINT)
        written.append("json")
    assert written == ["json"]
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_interrupted_array_write_leaves_no_temporary_and_the_previous_file(tmp_path,
                                                                           monkeypatch):
    r = runner.run(parse(EX2, source="arm.yaml"))
    path = tmp_path / "arm.npz"
    saved_runs.save_trajectory(r.trajectory, path)
    before = path.read_bytes()

    def interrupted(*args, **kwargs):
        Path(args[0]).write_bytes(b"half an archive")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        saved_runs.save_trajectory(r.trajectory, path)
    assert path.read_bytes() == before and temporaries(tmp_path) == []


# --- 6. property-based: random scenario files, random configurations ----------------------

finite = st.floats(-5.0, 5.0, allow_nan=False)
junk = st.one_of(
    st.none(), st.booleans(), st.text(max_size=3), st.integers(-3, 3),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, float("nan"), float("inf"), -float("inf")]),
    st.floats(-1e3, 1e3), st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.dictionaries(st.sampled_from(["q", "T", "x", "center"]), st.floats(-2, 2), max_size=2),
)
KEYS_OF = {
    "rpr": ["params__l1", "params__l2", "params__l3", "params__m1", "params__m3", "params__mp",
            "params__Ip", "params__tau_max", "initial__q", "initial__qdot", "obstacle__center",
            "obstacle__radius", "task__pdot_d", "controller__alpha", "controller__kp",
            "controller__kv", "controller__sigma_min", "controller__type", "obstacle"],
    "planar3r": ["params__l", "params__m", "params__g0", "initial__q", "initial__qdot",
                 "controller__T", "controller__A_max", "controller__scale_time",
                 "controller__formulas", "sweep__qdot_max"],
    "pr_segment": ["params__L", "params__d2", "params__A", "params__B", "params__m1",
                   "params__I2", "params__g0", "controller__T", "controller__timing",
                   "controller__formulas", "initial__q"],
}
TOP = ["duration", "timestep", "control_period", "integrator", "model", "nmae", "expect"]


EX2_RPR = merged(EX2, model="rpr", controller__A_max=None, initial__q=[0.2, 0.3, 0.1])


def _near(x: float) -> st.SearchStrategy:
    """Plausible values around x: scaled, negated, zero."""
    return st.sampled_from([0.5, 0.9, 1.0, 1.1, 2.0, -1.0, 0.0]).map(lambda s: s * x)


@st.composite
def scenario_documents(draw) -> dict:
    """A scenario of one of the exercises with a few keys changed, often to bad values.

    Half the documents get mild changes only (numbers scaled by 0.9 to 1.1, lists moved by
    up to 0.05), so that the accepting path is exercised as much as the refusing one.
    """
    base = draw(st.sampled_from([EX1, EX2, EX3, EX2_RPR]))
    doc = merged(base)
    keys = KEYS_OF[doc["model"]] + TOP
    mild = draw(st.booleans())
    for key in draw(st.lists(st.sampled_from(keys), max_size=3, unique=True)):
        *parents, last = key.split("__")
        node = doc
        for p in parents:
            node = node.setdefault(p, {}) if isinstance(node.get(p, {}), dict) else {}
        old = node.get(last)
        number = isinstance(old, (int, float)) and not isinstance(old, bool)
        numbers = isinstance(old, list) and old and all(isinstance(v, float) for v in old)
        if mild:
            if number:
                node[last] = old * draw(st.floats(0.9, 1.1))
            elif numbers:
                node[last] = [v + draw(st.floats(-0.05, 0.05)) for v in old]
            continue
        if number:
            value = draw(st.one_of(_near(float(old)), junk))
        elif numbers:
            value = draw(st.one_of(
                st.lists(finite, min_size=len(old), max_size=len(old)),
                st.lists(finite, max_size=4), junk))
        else:
            value = draw(junk)
        node[last] = value
    return doc


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


_FUZZ_FILES = itertools.count()


def fuzz_file(folder: Path, stem: str) -> Path:
    """A scenario file of ``folder`` that no example wrote before: one per example.

    Rewriting one file in place (truncate, then write) makes ext4 start writing it to the
    disk when it is closed (its auto_da_alloc guard for replace-by-truncate): 0.2 to 1.5 ms
    a write as the disk is more or less busy, against 0.04 to 0.06 ms for a new file.
    """
    return folder / f"{stem}{next(_FUZZ_FILES)}.yaml"


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(doc=scenario_documents())
def test_random_scenario_files_prepare_or_are_refused_cleanly(fuzz_dir, doc):
    path = fuzz_file(fuzz_dir, "random")
    path.write_text(yaml.safe_dump(doc))
    try:
        prepared = runner.prepare(load(path))
    except ScenarioError as exc:
        message = str(exc)
        assert exc.exit_code == EXIT_BAD_INPUT
        assert "\n" not in message
        assert message.startswith(f"{path}: "), message  # the scenario file first
        event("refused (exit 2)")
        return
    event("prepared")
    d = prepared.simulation.data
    assert d.time == 0.0, "prepare stepped"
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    assert not d.warning.number.any()
    exp = prepared.experiment
    assert exp.duration > 0 and np.isfinite(exp.q0).all()
    for i in range(prepared.robot.n):
        rng = prepared.robot.joint_range(i)
        if rng is not None:
            assert rng[0] <= exp.q0[i] <= rng[1]


@st.composite
def valid_documents(draw) -> dict:
    """Scenarios valid by construction, for each exercise, with random data."""
    kind = draw(st.sampled_from(["ex1", "ex2", "ex3"]))
    pos = st.floats(0.2, 1.5)
    if kind == "ex1":
        p = RPRParams(l1=draw(pos), l2=draw(pos), l3=draw(pos), m1=draw(pos), m2=draw(pos),
                      m3=draw(pos))
        q = [draw(st.floats(-3.0, 3.0)), draw(st.floats(0.0, p.l2)), draw(st.floats(-3.0, 3.0))]
        r_min, r_max = rpr.reach(p)
        assume(r_min + 0.02 < np.linalg.norm(rpr.fk(p, np.array(q))) < r_max - 0.02)
        far = r_max + 0.2
        return {"model": "rpr", "params": p.model_dump(exclude={"tau_max"}),
                "initial": {"q": q}, "task": {"pdot_d": [draw(finite), draw(finite)]},
                "obstacle": {"center": [far, 0.0], "radius": 0.1},  # beyond the reach
                "controller": {"type": "min_energy_velocity_avoid",
                               "alpha": draw(st.floats(0.0, 2.0))},
                "duration": 0.002, "timestep": 0.001}
    if kind == "ex2":
        q = [draw(st.floats(-1.0, 1.0)) for _ in range(3)]
        qdot = [draw(st.floats(0.1, 1.0)) * draw(st.sampled_from([-1, 1])) for _ in range(3)]
        T = draw(st.sampled_from([0.2, 0.5, 1.0]))
        return {"model": "planar3r", "params": {"l": [draw(pos) for _ in range(3)],
                                                "m": [draw(pos) for _ in range(3)]},
                "initial": {"q": q, "qdot": qdot},
                "controller": {"type": "stop_to_rest", "T": T,
                               "A_max": [draw(st.floats(0.5, 50.0)) for _ in range(3)],
                               "scale_time": draw(st.booleans())},
                "duration": 100.0 * T, "timestep": 0.01}
    L = draw(st.floats(0.5, 2.0))
    xa, xb = draw(st.floats(-0.9, 0.9)) * L, draw(st.floats(-0.9, 0.9)) * L
    ya, yb = draw(st.floats(0.0, 2.0)), draw(st.floats(0.0, 2.0))
    assume(abs(xa - xb) > 0.05 and abs(ya - yb) > 0.05)
    return {"model": "pr_segment",
            "params": {"L": L, "d2": draw(st.floats(0.1, 1.0)) * L, "m1": draw(pos),
                       "m2": draw(pos), "I2": draw(pos), "A": [xa, ya], "B": [xb, yb]},
            "controller": {"type": "constrained_inverse_dynamics", "T": 1.0,
                           "timing": draw(st.sampled_from(["path_cubic", "q2_cubic"]))},
            "duration": 1.0, "timestep": 1e-3}


@settings(max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(doc=valid_documents())
def test_random_valid_scenarios_load_and_prepare(fuzz_dir, doc):
    path = fuzz_file(fuzz_dir, "valid")
    path.write_text(yaml.safe_dump(doc))
    prepared = runner.prepare(load(path))
    assert prepared.simulation.data.time == 0.0
    assert np.isfinite(prepared.experiment.q0).all()


# (key path, bad value, key named, found by the schema): the schema reports all its
# problems at once; the set-up checks (lengths against the model) come after it.
BROKEN = [("duration", -1.0, "duration", True), ("timestep", float("nan"), "timestep", True),
          ("controller__T", 0.0, "controller.T", True),
          ("initial__qdot", [1.0], "initial.qdot", False),
          ("params__m", [1.0, -2.0, 3.0], "params.m", True), ("controler", {}, "controler", True),
          ("controller__A_max", [1.0, 0.0, 1.0], "controller.A_max", True),
          ("controller__A_max", [1.0, 1.0], "controller.A_max", False),
          ("params__l", [0.5, float("inf"), 0.3], "params.l", True)]


@settings(max_examples=12, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(which=st.lists(st.sampled_from(range(len(BROKEN))), min_size=1, max_size=3,
                     unique_by=lambda i: BROKEN[i][0]), data=st.data())
def test_random_invalid_scenarios_exit_2_through_the_cli(fuzz_dir, which, data):
    broken = [BROKEN[i] for i in which]
    doc = merged(EX2, initial__q=[data.draw(st.floats(-1, 1)) for _ in range(3)])
    for path, value, _, _ in broken:
        doc = merged(doc, **{path: value})
    path = fuzz_file(fuzz_dir, "invalid")
    path.write_text(yaml.safe_dump(doc))
    logs = fuzz_dir / "invalid_logs"
    code, out, err = run_cli("run", path, "--logs", logs)
    assert code == EXIT_BAD_INPUT and out == "" and not logs.exists()
    line = err.strip()
    assert "\n" not in line and line.startswith(f"testbed: {path}: ")
    schema = [key for _, _, key, by_schema in broken if by_schema]
    for key in schema:
        assert f"{key}: " in line  # every problem the schema finds, all at once
    if not schema:
        assert any(line.startswith(f"testbed: {path}: {key}: ") for _, _, key, _ in broken)


angles = st.floats(-math.pi, math.pi)
speeds = st.floats(-4.0, 4.0)
lengths = st.floats(0.05, 2.0)
masses = st.floats(0.05, 50.0)


def _assert_close(analytic, simulated, what):
    scale = max(1.0, float(np.abs(simulated).max()))
    np.testing.assert_allclose(analytic, simulated, rtol=0, atol=1e-9 * scale, err_msg=what)


def _gravity_and_bias(m, d, q, qdot):
    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    g = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 0, g)
    d.qvel[:] = qdot
    mujoco.mj_forward(m, d)
    return g, d.qfrc_bias.copy()


@settings(max_examples=60, deadline=None, database=None)
@given(lens=st.tuples(lengths, lengths, lengths), m=st.tuples(masses, masses, masses),
       payload=st.one_of(st.just((0.0, 0.0)), st.tuples(masses, st.floats(1e-3, 1.0))),
       q=st.tuples(angles, st.floats(0.0, 1.0), angles), qdot=st.tuples(speeds, speeds, speeds))
def test_rpr_closed_forms_equal_mujoco_at_random_configurations(lens, m, payload, q, qdot):
    p = RPRParams(l1=lens[0], l2=lens[1], l3=lens[2], m1=m[0], m2=m[1], m3=m[2], mp=payload[0],
                  Ip=payload[1])
    q = np.array([q[0], q[1] * p.l2, q[2]])
    robot = build("rpr", p)
    mm, d = robot.model, mujoco.MjData(robot.model)
    g, bias = _gravity_and_bias(mm, d, q, qdot)
    jacp = np.zeros((3, mm.nv))
    mujoco.mj_jacSite(mm, d, jacp, None, mm.site("ee").id)
    _assert_close(rpr.fk(p, q), d.site("ee").xpos[:2], "fk")
    _assert_close(rpr.jacobian(p, q), jacp[:2], "J (3), E1")
    _assert_close(rpr.mass_matrix(p, q), full_mass_matrix(mm, d), "M (4), E2")
    _assert_close(rpr.gravity(p, q), g, "g")
    _assert_close(rpr.coriolis(p, q, np.array(qdot)), bias - g, "c")


@settings(max_examples=60, deadline=None, database=None)
@given(lens=st.tuples(lengths, lengths, lengths), m=st.tuples(masses, masses, masses),
       g0=st.floats(0.0, 20.0), q=st.tuples(angles, angles, angles),
       qdot=st.tuples(speeds, speeds, speeds))
def test_planar3r_closed_forms_equal_mujoco_at_random_configurations(lens, m, g0, q, qdot):
    p = Planar3RParams(l=lens, m=m, g0=g0)
    robot = build("planar3r", p)
    mm, d = robot.model, mujoco.MjData(robot.model)
    q = np.array(q)
    g, bias = _gravity_and_bias(mm, d, q, qdot)
    jacp = np.zeros((3, mm.nv))
    mujoco.mj_jacSite(mm, d, jacp, None, mm.site("ee").id)
    _assert_close(planar3r.fk(p, q), d.site("ee").xpos[[0, 2]], "fk")
    _assert_close(planar3r.jacobian(p, q), jacp[[0, 2]], "J")
    _assert_close(planar3r.inertia(p, q), full_mass_matrix(mm, d), "M")
    _assert_close(planar3r.gravity(p, q), g, "g")
    _assert_close(planar3r.coriolis(p, q, np.array(qdot)), bias - g, "c")


@settings(max_examples=60, deadline=None, database=None)
@given(L=lengths, d2=st.floats(0.05, 1.0), m=st.tuples(masses, masses), I2=st.floats(0.01, 5.0),
       g0=st.floats(0.0, 20.0), q=st.tuples(st.floats(-2.0, 2.0), angles),
       qdot=st.tuples(speeds, speeds))
def test_pr_segment_closed_forms_equal_mujoco_at_random_configurations(L, d2, m, I2, g0, q,
                                                                        qdot):
    # The free PR (the constraint off), as in test_analytic_pr_segment: its robot block is (17).
    p = PRSegmentParams(L=L, d2=d2 * L, m1=m[0], m2=m[1], I2=I2, g0=g0)
    robot = build("pr_segment", p)
    mm = robot.model
    mm.eq_active0[:] = 0
    d = mujoco.MjData(mm)
    an = PRSegment.from_params(p)
    qq, vv = np.array([*q, 0.0]), np.array([*qdot, 0.0])
    g, bias = _gravity_and_bias(mm, d, qq, vv)
    jacp = np.zeros((3, mm.nv))
    mujoco.mj_jacSite(mm, d, jacp, None, mm.site("ee").id)
    q2, v2 = np.array(q), np.array(qdot)
    _assert_close(an.fk(q2), d.site("ee").xpos[[0, 2]], "fk")
    _assert_close(an.jacobian(q2), jacp[[0, 2]][:, :2], "J")
    _assert_close(an.inertia(q2), full_mass_matrix(mm, d)[:2, :2], "M")
    _assert_close(an.gravity(q2), g[:2], "g (E10)")
    _assert_close(an.coriolis(q2, v2), (bias - g)[:2], "c")


def test_recording_of_a_failed_run_says_why_in_its_checks_table(tmp_path):
    from sim import recording
    from tests.test_recording import chunks

    exc = _diverged()
    path = recording.record(exc.result, tmp_path / "diverge.rrd")
    _, static = chunks(path)
    text = static["/checks/table"][0].to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    assert text.startswith("**simulation failed**: simulation failed at step 10")
    assert f"joint {exc.joint}" in text
