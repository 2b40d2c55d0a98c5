"""Exercise 3 end to end: the PR on segment AB under law (25), in MuJoCo.

Issue 5's bars: tau_0 within 0.05 of (185.78, 28.65) (E14), lambda_max < 0.01 N, P
within 1e-4 m of the line and within 1 mm of B at T; the as-printed law fails visibly;
other data follow the formulas; bad segments exit 2 before any stepping.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
import yaml

from controllers.constrained_inverse_dynamics import ConstrainedInverseDynamics, tau_reference
from sim import runner
from sim.analytic.pr_segment import PathCubic, PRSegment, Q2Cubic
from sim.errors import ScenarioError, SimulationError
from sim.exercises.ex3.exercise import LineViolation, NormalForce, mujoco_ik
from sim.model import build
from sim.params import PRSegmentParams
from sim.scenario import load
from tests.conftest import SCENARIOS

CHECKS = ["q_0", "M_q0", "g_q0", "F_q0", "lambda_max", "line_violation_max", "p_T", "qdot_T",
          "Delta", "sddot_0", "vdot_d_0", "tau_0"]


def by_name(result):
    return {c.name: c for c in result.checks}


@pytest.fixture(scope="module")
def exam_run():
    return runner.run(SCENARIOS / "ex3.yaml")


@pytest.fixture(scope="module")
def printed_run():
    return runner.run(SCENARIOS / "ex3_as_printed.yaml")


def test_exam_scenario_passes_every_check(exam_run):
    assert [c.name for c in exam_run.checks] == CHECKS
    failed = [(c.name, c.error, c.tol) for c in exam_run.checks if not c.passed]
    assert not failed
    assert exam_run.scenario.expect == "pass" and exam_run.as_expected


def test_exam_scenario_meets_issue_5_bars(exam_run):
    c = by_name(exam_run)
    np.testing.assert_allclose(c["tau_0"].simulated, [185.78, 28.65], atol=0.05)  # E14
    np.testing.assert_allclose(c["tau_0"].analytic, [185.78, 28.65], atol=0.05)
    assert c["vdot_d_0"].analytic == pytest.approx(0.4201, abs=5e-5)  # E13
    np.testing.assert_allclose(c["F_q0"].analytic, [-4.2707, 1.0], atol=5e-5)  # E11
    assert c["lambda_max"].simulated < 0.01
    assert np.linalg.norm(np.subtract(c["p_T"].simulated, [0.5, 1.0])) < 1e-3
    assert c["line_violation_max"].simulated < 1e-4
    assert np.abs(c["qdot_T"].simulated).max() < 1e-3


def test_exam_scenario_json_passes(cli):
    res = cli("run", SCENARIOS / "ex3.yaml", "--json")
    assert res.code == 0, res.err
    out = json.loads(res.out)
    assert out["passed"] is True and out["scenario"] == "ex3"
    checks = {c["name"]: c for c in out["checks"]}
    assert list(checks) == CHECKS
    assert abs(checks["tau_0"]["simulated"][0] - 185.78) < 0.05
    assert abs(checks["tau_0"]["simulated"][1] - 28.65) < 0.05
    assert checks["lambda_max"]["simulated"] < 0.01


def test_as_printed_fails_where_the_errata_say(printed_run):
    assert printed_run.scenario.expected_failures
    assert printed_run.as_expected and not printed_run.passed
    c = by_name(printed_run)
    failed = {n for n, chk in c.items() if not chk.passed}
    # E11: F(q0) as printed is not the direction the constrained robot moves in, and
    # the command pushes P against the line: a normal force appears.
    assert {"F_q0", "lambda_max"} <= failed
    np.testing.assert_allclose(c["F_q0"].analytic, [4.27, 1.0], atol=5e-3)
    np.testing.assert_allclose(c["F_q0"].simulated, [-4.27, 1.0], atol=5e-3)  # the robot's
    assert c["lambda_max"].simulated > 10.0
    # E13 / E14: vdot_d = sddot_d, and tau(0) is the printed law's, not (26)'s.
    assert {"vdot_d_0", "tau_0", "p_T", "qdot_T", "Delta"} <= failed
    np.testing.assert_allclose(c["tau_0"].simulated, [381.03, 61.15], atol=5e-3)
    np.testing.assert_allclose(c["tau_0"].analytic, [185.78, 28.65], atol=5e-3)
    assert np.linalg.norm(np.subtract(c["p_T"].simulated, [0.5, 1.0])) > 0.1
    # What does not depend on the law still holds.
    assert {"q_0", "M_q0", "g_q0"}.isdisjoint(failed)


def test_as_printed_json_reports_the_expected_failure(cli):
    res = cli("run", SCENARIOS / "ex3_as_printed.yaml", "--json")
    assert res.code == 1
    out = json.loads(res.out)
    assert out["passed"] is False and out["as_expected"] is True
    assert set(out["expect"]["fail"]) == {c["name"] for c in out["checks"] if not c["passed"]}


def test_q2_cubic_scenario_passes_with_its_own_tau_0():
    result = runner.run(SCENARIOS / "ex3_q2_cubic.yaml")
    assert result.passed, [(c.name, c.error) for c in result.checks if not c.passed]
    c = by_name(result)
    np.testing.assert_allclose(c["tau_0"].simulated, [189.80, 29.08], atol=0.05)  # E14


# --- other data in the YAML ----------------------------------------------------------


def scenario_text(params=None, controller=None, **top):
    doc = {"model": "pr_segment", "params": params or {},
           "controller": {"type": "constrained_inverse_dynamics", **(controller or {})},
           "duration": top.pop("duration", (controller or {}).get("T", 2.0)),
           "timestep": 2e-4, **top}
    return yaml.safe_dump(doc)


VARIANTS = [
    pytest.param({"L": 1.3, "d2": 0.5, "m1": 10.0, "m2": 5.0, "I2": 0.6,
                  "A": [0.9, 1.6], "B": [0.2, 0.7]}, 1.5, "path_cubic", id="longer-link"),
    pytest.param({"A": [-0.3, 1.0], "B": [0.4, 1.8], "g0": 5.0}, 1.2, "path_cubic",
                 id="upward-through-x0"),
    pytest.param({"m1": 30.0, "m2": 2.0, "I2": 0.1, "d2": 0.3, "A": [0.2, 0.5],
                  "B": [0.8, 0.3]}, 2.0, "q2_cubic", id="shallow-q2-cubic"),
]


@pytest.mark.parametrize(("params", "T", "timing"), VARIANTS)
def test_other_data_follow_the_formulas(write_scenario, params, T, timing):
    path = write_scenario(scenario_text(params, {"T": T, "timing": timing}))
    result = runner.run(path)
    assert result.passed, [(c.name, c.analytic, c.simulated) for c in result.checks
                           if not c.passed]
    c = by_name(result)
    an = PRSegment.from_params(result.robot.params)
    plan = (PathCubic if timing == "path_cubic" else Q2Cubic)(an, T)
    q0 = an.ik(np.array(an.A))
    # Independent of the exam's numbers: the checks' analytic side is these formulas...
    np.testing.assert_allclose(c["q_0"].analytic, q0, atol=1e-12)
    np.testing.assert_allclose(c["tau_0"].analytic,
                               an.inertia(q0) @ an.F(q0) * plan.vdot_d(0) + an.gravity(q0),
                               atol=1e-9)
    assert np.abs(np.subtract(c["tau_0"].analytic, [185.78, 28.65])).max() > 1.0
    np.testing.assert_allclose(c["p_T"].analytic, an.B, atol=0)
    # ...and MuJoCo agrees: P started at A and ended at B.
    m = result.robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = result.trajectory.q[0]
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site_xpos[m.site("ee").id][[0, 2]], an.A, atol=1e-12)


def test_initial_state_is_derived_from_A_and_L(write_scenario):
    path = write_scenario(scenario_text({"L": 0.8, "A": [0.3, 1.4], "B": [0.6, 0.9]}))
    p = runner.prepare(load(path))
    q1, q2 = p.experiment.q0[:2]
    assert q2 == pytest.approx(math.acos(0.3 / 0.8), abs=1e-15)
    assert q1 == pytest.approx(1.4 - 0.8 * math.sin(q2), abs=1e-15)
    d = p.simulation.data
    np.testing.assert_allclose(d.site_xpos[p.robot.model.site("ee").id][[0, 2]], [0.3, 1.4],
                               atol=1e-12)
    assert not d.qvel.any()


# --- bad input: exit 2 before any stepping ---------------------------------------------


@pytest.fixture
def no_stepping(monkeypatch):
    from sim.loop import Simulation

    def refuse(*args, **kwargs):
        raise AssertionError("stepped a scenario that should have been refused")

    monkeypatch.setattr(Simulation, "run", refuse)


BAD = [
    pytest.param({"params": {"A": [1.2, 2.0]}}, "params.A", "expected |x_A| < L", id="A-out"),
    pytest.param({"params": {"B": [-1.0, 1.0]}}, "params.B", "expected |x_B| < L", id="B-at-L"),
    pytest.param({"params": {"L": 0.6}}, "params.A", "expected |x_A| < L = 0.6", id="short-L"),
    pytest.param({"params": {"A": [0.5, 2.0], "B": [0.5, 1.0]}}, "params.B", "vertical",
                 id="vertical"),
    pytest.param({"params": {"A": [0.7, 1.5], "B": [0.2, 1.5]}}, "params.B", "horizontal",
                 id="horizontal"),
    pytest.param({"params": {"A": [0.7, 1.5], "B": [0.7, 1.5]}}, "params.B", "distinct",
                 id="A-equals-B"),
    pytest.param({"initial": {"q": [1.0, 0.5]}}, "initial.q", "inverse kinematics",
                 id="initial-q"),
    pytest.param({"initial": {"qdot": [0.1, 0.0]}}, "initial.qdot", "at rest", id="initial-qdot"),
    pytest.param({"controller": {"formulas": "printed", "timing": "q2_cubic"}},
                 "controller.timing", "path_cubic", id="printed-q2-cubic"),
    pytest.param({"duration": 1.0}, "duration", "at least T = 2 s", id="too-short"),
]


@pytest.mark.parametrize(("change", "key", "words"), BAD)
def test_bad_input_exits_2_naming_the_key(write_scenario, cli, no_stepping, change, key, words):
    top = {k: v for k, v in change.items() if k not in ("params", "controller")}
    path = write_scenario(scenario_text(change.get("params"), change.get("controller"), **top))
    res = cli("run", path)
    assert res.code == 2, res.err
    assert f"{path}: {key}: " in res.err
    assert words in res.err
    assert len(res.err.strip().splitlines()) == 1


def test_wrong_model_for_the_controller_exits_2(write_scenario, cli, no_stepping):
    text = yaml.safe_dump({"model": "rpr", "initial": {"q": [0.1, 0.2, 0.3]},
                           "controller": {"type": "constrained_inverse_dynamics"},
                           "duration": 2.0})
    res = cli("run", write_scenario(text))
    assert res.code == 2 and "model: expected model pr_segment" in res.err


# --- the controller: fast path vs the numpy reference --------------------------------------


@pytest.mark.parametrize(("timing", "formulas"), [("path_cubic", "corrected"),
                                                   ("q2_cubic", "corrected"),
                                                   ("path_cubic", "printed")])
@pytest.mark.parametrize("params", [{}, {"L": 1.3, "d2": 0.5, "m1": 10.0, "m2": 5.0,
                                         "I2": 0.6, "A": [0.9, 1.6], "B": [0.2, 0.7]}])
def test_fast_law_matches_numpy_reference(params, timing, formulas):
    robot = build("pr_segment", params)
    m = robot.model
    d = mujoco.MjData(m)
    an = PRSegment.from_params(robot.params)
    T = 1.7
    plan = (PathCubic if timing == "path_cubic" else Q2Cubic)(an, T)
    law = ConstrainedInverseDynamics(m, robot=an, plan=plan, formulas=formulas)
    law.reset(m, d)
    rng = np.random.default_rng(7)
    for _ in range(50):
        # On the line or not, moving or not: the law is a function of (q, qdot, t).
        d.qpos[:] = [rng.uniform(-1, 3), rng.uniform(0.1, 3.0), rng.uniform(-0.5, 1.5)]
        d.qvel[:] = rng.normal(0, 1.5, 3)
        d.time = rng.uniform(-0.1, T + 0.1)
        mujoco.mj_forward(m, d)
        tau = law(m, d)
        ref = tau_reference(an, plan, d.qpos[:2], d.qvel[:2], d.time, formulas=formulas)
        np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-9)


def test_same_scenario_twice_gives_the_same_bits(write_scenario):
    path = write_scenario(scenario_text(controller={"T": 0.3}))
    a, b = runner.run(path), runner.run(path)
    np.testing.assert_array_equal(a.trajectory.ctrl, b.trajectory.ctrl)
    np.testing.assert_array_equal(a.trajectory.q, b.trajectory.q)
    np.testing.assert_array_equal(a.trajectory.signals["normal_force"],
                                  b.trajectory.signals["normal_force"])


def test_line_violation_probe_measures_the_distance_from_the_line():
    # Off the line by a known distance: the probe reads it (a zero would pass any run).
    robot = build("pr_segment")
    m = robot.model
    an = PRSegment.from_params(robot.params)
    probe = LineViolation(m, an)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    out = np.zeros(1)
    for _ in range(20):
        d.qpos[:2] = [rng.uniform(0.5, 2.5), rng.uniform(0.2, 1.4)]
        mujoco.mj_kinematics(m, d)
        probe(m, d, out)
        assert out[0] == pytest.approx(an.line_distance(an.fk(d.qpos[:2])), abs=1e-12)
        assert abs(out[0]) > 1e-6


def test_normal_force_probe_refuses_a_disabled_constraint():
    robot = build("pr_segment")
    m = robot.model
    d = mujoco.MjData(m)
    d.eq_active[m.equality("on_segment").id] = 0
    mujoco.mj_forward(m, d)
    d.time = 10 * m.opt.timestep  # after the step that started from state 9
    probe = NormalForce(m, PRSegment.from_params(robot.params))
    with pytest.raises(SimulationError, match="no constraint row") as info:
        probe(m, d, np.zeros(1))
    assert info.value.step == 9 and info.value.time == pytest.approx(9 * m.opt.timestep)


def test_parameters_mujoco_cannot_resolve_are_bad_input():
    # Found by the scenario fuzz: a centre of mass at 1e300 m leaves MuJoCo's Jacobian of P
    # singular at A; that is an exit 2 naming params, not a LinAlgError.
    sc = load(SCENARIOS / "ex3.yaml").with_overrides({"params.d2": 1e300})
    with pytest.raises(ScenarioError, match="params: expected parameters MuJoCo can resolve"):
        runner.prepare(sc)


@pytest.mark.parametrize("x_a", [-0.9, -0.6, 0.3, 0.9])
def test_mujoco_ik_of_q_0_finds_the_root_on_all_of_q2_in_0_pi(x_a):
    # q_0's independent side (Newton on MuJoCo's kinematics) for A left of the base too,
    # where q2 = arccos(x_A / L) is past pi/2.
    robot = build("pr_segment", PRSegmentParams(A=(x_a, 1.5), B=(0.2, 0.8)))
    an = PRSegment.from_params(robot.params)
    np.testing.assert_allclose(mujoco_ik(robot.model, np.array(an.A)), an.ik(np.array(an.A)),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["ex3", "ex3_q2_cubic", "ex3_as_printed"])
def test_batched_law_kernel_matches_its_numpy_form(name):
    """BatchedConstrainedInverseDynamics: the numba kernel and the numpy form to 1e-12 of
    the torques, at seeded states and times before, within and after [0, T], over
    episodes of other masses, segments and T (each on its own model)."""
    from mujoco import batch as mjbatch

    from controllers.constrained_inverse_dynamics import BatchedConstrainedInverseDynamics
    from sim import registry

    base = load(SCENARIOS / f"{name}.yaml")
    rng = np.random.default_rng(7)
    scs = [base] + [base.with_overrides({"params.m1": float(rng.uniform(5, 20)),
                                         "params.B": [float(rng.uniform(0.3, 0.6)), -0.4],
                                         "controller.T": float(rng.choice([1.0, 1.5, 1.8]))})
                    for _ in range(5)]
    experiments = [registry.create(sc, runner.build_robot(sc)) for sc in scs]
    models = [e.robot.model for e in experiments]
    b = mjbatch.Batch(models[0], nsim=len(models), nthread=1, persistent=True)
    b.set_models(models)
    law = BatchedConstrainedInverseDynamics(models[0], b, [e.law for e in experiments])
    qpos, qvel, time = b.bind("qpos"), b.bind("qvel"), b.bind("time")
    T = np.array([e.law.plan.T for e in experiments])
    for _ in range(20):
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        qpos[:] = np.array([e.q0 for e in experiments]) + rng.normal(0, 0.05, qpos.shape)
        qvel[:] = rng.normal(0, 1.0, qvel.shape)
        time[:] = T * rng.uniform(-0.1, 1.1, len(T))
        b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        law.compiled = False
        ref = law().copy()
        law.compiled = True
        fast = law()
        assert np.abs(fast - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
    assert law.compiled and np.abs(ref).max() > 1.0  # torques, not zeros


def test_batched_recording_kernels_match_their_numpy_form():
    """sim.exercises.ex3.batched.Recording: the numba kernels and the numpy form (the
    engine's copies and Episodes' signal reads) write the same rows to 1e-12, at seeded
    states and torques of episodes of other masses and segments, each on its own model."""
    from mujoco import batch as mjbatch

    from sim import registry
    from sim.exercises.ex3.batched import Episodes, Recording

    base = load(SCENARIOS / "ex3.yaml")
    rng = np.random.default_rng(11)
    scs = [base] + [base.with_overrides({"params.m1": float(rng.uniform(5, 20)),
                                         "params.B": [float(rng.uniform(0.3, 0.6)), -0.4]})
                    for _ in range(5)]
    experiments = [registry.create(sc, runner.build_robot(sc)) for sc in scs]
    models = [e.robot.model for e in experiments]
    nsim, rows = len(models), 8
    b = mjbatch.Batch(models[0], nsim=nsim, nthread=1, persistent=True)
    b.set_models(models)
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    b.bind("qacc")
    episodes = Episodes(experiments, b, models[0])
    m = models[0]

    def arrays() -> tuple[list[np.ndarray], dict[str, np.ndarray]]:
        fields = [np.full((rows, nsim, w), np.nan) for w in (m.nq, m.nv, m.nu, m.nu, m.nv)]
        return fields, {s.name: np.full((rows, nsim, *s.shape), np.nan)
                        for s in episodes.signals}

    (Qf, Vf, Cf, Uf, Af), Sf = arrays()
    (Qr, Vr, Cr, Ur, Ar), Sr = arrays()
    fast = Recording(episodes, Qf, Vf, Cf, Uf, Af, Sf)
    ref = Recording(episodes, Qr, Vr, Cr, Ur, Ar, Sr, compiled=False)
    b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    qpos[:] = np.array([e.q0 for e in experiments]) + rng.normal(0, 0.05, qpos.shape)
    qvel[:] = rng.normal(0, 1.0, qvel.shape)
    b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL.value)
    for j in range(rows):
        command = rng.normal(0, 50.0, (nsim, m.nu))
        ctrl[:] = command
        fast.before(j, command)
        ref.before(j, command)
        b.step(stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        fast.after(j)
        ref.after(j)
    assert fast.compiled and not ref.compiled
    for name, got, want in [("q", Qf, Qr), ("qdot", Vf, Vr), ("command", Cf, Cr),
                            ("ctrl", Uf, Ur), ("qacc", Af, Ar),
                            *((k, Sf[k], Sr[k]) for k in Sr)]:
        assert np.isfinite(want).all(), name  # every row written
        assert np.abs(want).max() > 1e-6, name  # values, not zeros
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()),
                                   err_msg=name)
