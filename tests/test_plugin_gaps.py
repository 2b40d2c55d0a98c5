"""What a plug-in author relies on: the probe's timing, ``initial.q`` from the robot's home,
and a plug-in's own exception as one line with its file and line (exit 2)."""

from __future__ import annotations

import textwrap

import mujoco
import numpy as np
import pytest
import yaml

from sim import exercises, runner
from sim.bench import suite
from sim.exercises.common import home
from sim.loop import Simulation
from sim.model import build
from sim.scenario import parse


class _Stamp:
    """A probe of what it sees: data.time, qpos[0] and the site's world x."""

    name, shape = "stamp", (3,)

    def __init__(self, model):
        self.site = model.site("ee").id

    def __call__(self, model, data, out):
        out[0], out[1], out[2] = data.time, data.qpos[0], data.site_xpos[self.site][0]


class _Push:
    """A constant torque on every actuator."""

    def reset(self, model, data):
        pass

    def __call__(self, model, data):
        data.ctrl[:] = 3.0
        return data.ctrl


def test_a_probe_sees_time_and_qpos_of_the_next_step_and_the_kinematics_of_this_one():
    """As the Probe docstring says: called after mj_step2, before the next mj_step1."""
    robot = build("planar3r", None, timestep=1e-3)
    m = robot.model
    sim = Simulation(m)
    sim.reset(np.array([0.3, -0.2, 0.1]), np.array([1.0, 0.5, -0.4]))
    traj = sim.run(_Push(), 50, probes=[_Stamp(m)])
    s = traj.signals["stamp"]
    np.testing.assert_allclose(s[:, 0], traj.t[1:], rtol=0, atol=1e-12)  # time of step k + 1 (h = 1e-3)
    np.testing.assert_array_equal(s[:, 1], traj.q[1:, 0])  # qpos of step k + 1
    # The site's position is that of state k (mj_step1 has not run on k + 1 yet).
    d = mujoco.MjData(m)
    x_k, x_k1 = [], []
    for k in (10, 30):
        for row, out in ((k, x_k), (k + 1, x_k1)):
            d.qpos[:] = traj.q[row]
            mujoco.mj_kinematics(m, d)
            out.append(d.site_xpos[m.site("ee").id][0])
    np.testing.assert_allclose(s[[10, 30], 2], x_k, rtol=0, atol=1e-15)
    assert np.all(np.abs(np.array(x_k1) - s[[10, 30], 2]) > 1e-6)  # not step k + 1's


def _ex2_without_q(model="planar3r"):
    return {"model": model, "initial": {"qdot": [0.5, -0.3, 0.2]},
            "controller": {"type": "stop_to_rest", "T": 0.5}, "duration": 0.6, "timestep": 1e-3}


def test_initial_q_left_out_is_the_robots_home():
    sc = parse(_ex2_without_q(), source="ex2.yaml")
    robot = runner.build_robot(sc)
    assert home(robot) == sc.robot.home == (0.0, 0.0, 0.0)
    exp = exercises.create(sc, robot)
    np.testing.assert_array_equal(exp.q0, [0.0, 0.0, 0.0])
    assert exp.setup["initial"]["q"] == [0.0, 0.0, 0.0]
    assert runner.run(sc).passed


def test_initial_q_left_out_is_the_mjcf_files_home_keyframe(tmp_path):
    (tmp_path / "arm.xml").write_text(textwrap.dedent("""\
        <mujoco>
          <worldbody>
            <body name="a"><joint name="j1" type="hinge" axis="0 -1 0"/>
              <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/>
              <body name="b" pos="0.5 0 0"><joint name="j2" type="hinge" axis="0 -1 0"/>
                <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="1"/>
                <site name="ee" pos="0.4 0 0"/></body></body>
          </worldbody>
          <actuator><motor name="t1" joint="j1"/><motor name="t2" joint="j2"/></actuator>
          <keyframe><key name="home" qpos="0.4 -0.7"/></keyframe>
        </mujoco>"""))
    data = {**_ex2_without_q({"mjcf": "arm.xml", "plane": "xz"}), "initial": {"qdot": [0.5, -0.3]}}
    path = tmp_path / "s.yaml"
    sc = parse(data, source=str(path))
    exp = exercises.create(sc, runner.build_robot(sc))
    np.testing.assert_array_equal(exp.q0, [0.4, -0.7])


def test_initial_q_left_out_without_a_home_says_so(tmp_path):
    (tmp_path / "arm.xml").write_text(
        '<mujoco><worldbody><body><joint name="j" type="hinge" axis="0 -1 0"/>'
        '<geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/></body></worldbody>'
        '<actuator><motor name="t" joint="j"/></actuator></mujoco>')
    data = {**_ex2_without_q({"mjcf": "arm.xml", "plane": "xz"}), "initial": {"qdot": [0.5]}}
    sc = parse(data, source=str(tmp_path / "s.yaml"))
    with pytest.raises(Exception, match=r"initial\.q: expected 1 numbers, got none \(the robot "
                                         r"has no home configuration\)"):
        exercises.create(sc, runner.build_robot(sc))


_BOOM = '''\
from typing import Literal

from sim.exercises import ControllerType, Exercise, register
from sim.exercises.ex2.exercise import EXERCISE as EX2, Experiment, StopToRestConfig

WHERE = "{where}"


class BoomConfig(StopToRestConfig):
    type: Literal["boom"]


class Boom(Experiment):
    def __init__(self, scenario, robot, *, law=None):
        if WHERE == "set-up":
            {{}}["missing"]
        super().__init__(scenario, robot, law=law)

    def checks(self, traj):
        if WHERE == "checks":
            return [1 / 0]
        return super().checks(traj)


def variants(data, scenario, rng):
    raise RuntimeError("no variants today")


register(Exercise(name="boom", title="a plug-in whose own code raises",
                  controllers={{"boom": ControllerType(BoomConfig, EX2.controllers["stop_to_rest"].law)}},
                  experiment=Boom, variants=variants), replace=True)
'''


@pytest.fixture
def boom(tmp_path):
    def write(where: str):
        (tmp_path / "boom.py").write_text(_BOOM.format(where=where))
        path = tmp_path / "boom.yaml"
        data = {**_ex2_without_q(), "plugins": ["boom.py"]}
        data["controller"] = {**data["controller"], "type": "boom"}
        path.write_text(yaml.safe_dump(data))
        return path

    yield write
    exercises.unregister("boom")


def _line(marker: str) -> int:
    """The line of _BOOM that holds ``marker`` (1-based)."""
    return next(i for i, text in enumerate(_BOOM.splitlines(), 1) if marker in text)


@pytest.mark.parametrize(("where", "line", "what", "error"), [
    ("set-up", _line('["missing"]'), "set-up", "KeyError: 'missing'"),
    ("checks", _line("1 / 0"), "checks", "ZeroDivisionError: division by zero"),
])
def test_an_exception_in_a_plugins_own_code_exits_2_with_its_file_and_line(
        cli, boom, tmp_path, where, line, what, error):
    import sim.plugins

    sim.plugins._FILES.clear()  # the file is rewritten: import it afresh
    path = boom(where)
    r = cli("run", path, "--no-log")
    assert r.code == 2, r.err
    assert r.err.strip().splitlines() == [
        f"testbed: {path}: plug-in exercise 'boom' raised in its {what} at "
        f"{tmp_path / 'boom.py'}:{line}: {error}"]


def test_an_exception_in_a_plugins_variants_exits_2_naming_them(cli, boom, tmp_path):
    import sim.plugins

    sim.plugins._FILES.clear()
    path = boom("none")
    r = cli("grade", "controllers.stop_to_rest:StopToRest", "--scenario", path, "--n", "1")
    assert r.code == 2, r.err
    assert "plug-in exercise 'boom' raised in its variants at" in r.err
    line = _line("no variants today")
    assert f"{tmp_path / 'boom.py'}:{line}: RuntimeError: no variants today" in r.err
    assert "Traceback" not in r.err


def test_a_builtin_exercises_bug_is_not_blamed_on_a_plugin(monkeypatch):
    from sim.exercises.ex2 import exercise as ex2

    def broken(self, traj):
        raise ZeroDivisionError("a bug of the testbed")

    monkeypatch.setattr(ex2.Experiment, "checks", broken)
    with pytest.raises(ZeroDivisionError):
        runner.run(parse(_ex2_without_q(), source="ex2.yaml"))


def test_bench_names_the_extra_of_each_missing_peer(monkeypatch, cli):
    import sys

    import gymnasium

    def no_mujoco_envs(*args, **kwargs):
        raise gymnasium.error.DependencyNotInstalled('No module named "imageio"')

    monkeypatch.setattr(gymnasium, "make", no_mujoco_envs)
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    missing = {s["extra"]: s for s in suite.missing_peers()}
    assert set(missing) == {"testbed[bench]", "testbed[cluster]"}
    assert "imageio" in missing["testbed[bench]"]["why"]
    r = cli("bench", "--peers")
    assert r.code == 0
    assert "pip install 'testbed[bench]'" in r.out and "pip install 'testbed[cluster]'" in r.out


def test_bench_with_every_peer_says_so(cli):
    pytest.importorskip("ray")
    r = cli("bench", "--peers")
    assert (r.code, r.out.strip()) == (0, "every optional peer is installed")


def test_an_exception_in_a_plugins_variants_stops_a_sweep_with_exit_2(cli, boom, tmp_path):
    # A sweep with no sweep: section draws from the exercise's variants, as grade does.
    import sim.plugins

    sim.plugins._FILES.clear()
    path = boom("none")
    r = cli("sweep", path, "--n", "2", "--workers", "1", "--no-log", "--logs", tmp_path / "logs")
    assert r.code == 2, r.err
    assert "plug-in exercise 'boom' raised in its variants at" in r.err
    line = _line("no variants today")
    assert f"{tmp_path / 'boom.py'}:{line}: RuntimeError: no variants today" in r.err
    assert "Traceback" not in r.err
