"""Exercise 2 closed loop in MuJoCo: the scenarios, the closed forms along the run, errata."""

from __future__ import annotations

import numpy as np
import pytest

from sim import runner
from sim.analytic import cubic_rest_plan as s
from sim.analytic import planar3r as arm
from sim.errors import ScenarioError
from sim.scenario import load, parse
from tests.conftest import SCENARIOS


def _scenario(name: str, **controller):
    sc = load(SCENARIOS / name)
    if controller:
        sc = sc.model_copy(update={"controller": sc.controller.model_copy(update=controller)})
    return sc


def _short(name: str, *, T: float, duration: float, timestep: float | None = None, **controller):
    sc = _scenario(name, T=T, **controller)
    update = {"duration": duration}
    if timestep is not None:
        update["timestep"] = timestep
    return sc.model_copy(update=update)


@pytest.fixture(scope="module")
def results():
    return {name: runner.run(SCENARIOS / f"{name}.yaml")
            for name in ("ex2_planar3r", "ex2_rpr", "ex2_rpr_scaled", "ex2_as_printed")}


def _checks(result):
    return {c.name: c for c in result.checks}


@pytest.mark.parametrize("name", ["ex2_planar3r", "ex2_rpr", "ex2_rpr_scaled"])
def test_corrected_scenarios_pass_with_q_f_within_1e_3_for_T_not_1(results, name):
    r = results[name]
    assert r.passed, [c for c in r.checks if not c.passed]
    c = _checks(r)
    assert r.metrics["T"] != 1.0
    exp_q0 = np.array(r.scenario.initial.q)
    exp_v = np.array(r.scenario.initial.qdot)
    np.testing.assert_allclose(c["q_f"].analytic, exp_q0 + r.metrics["T"] * exp_v / 3,
                               rtol=0, atol=1e-12)
    assert c["q_f"].error < 1e-3
    np.testing.assert_allclose(c["qddot_0"].analytic, -2 * exp_v / r.metrics["T"], rtol=0,
                               atol=1e-12)
    assert c["qddot_0"].error < 1e-9
    assert c["qdot_T"].error < 1e-3 and c["rest_drift"].error < 1e-3


def test_rpr_unscaled_k_equals_measured_peak_ratio(results):
    c = _checks(results["ex2_rpr"])
    assert c["k"].analytic == pytest.approx(1.5, abs=1e-12)  # 2 * 1.2 / (2.0 * 0.8)
    assert c["k"].simulated > 1.0  # the unscaled run violates a bound
    assert c["k"].error < 1e-9


def test_rpr_scaled_peak_ratio_is_one_on_joint_i_star(results):
    r = results["ex2_rpr_scaled"]
    c = _checks(r)
    assert r.metrics["T"] == pytest.approx(1.5 * 0.8, abs=1e-12)
    assert c["peak_accel_ratio"].simulated == pytest.approx(1.0, abs=1e-9)
    assert c["peak_joint"].simulated == 0 == r.metrics["i_star"]
    # Every joint within its bound over the whole run.
    A = np.array(r.scenario.controller.A_max)
    assert (np.abs(r.trajectory.qacc) / A).max() <= 1.0 + 1e-12


def test_as_printed_fails_on_E5_E7_E8_and_the_rest_pass(results):
    r = results["ex2_as_printed"]
    assert r.scenario.expected_failures and not r.passed and r.as_expected
    failed = {c.name for c in r.checks if not c.passed}
    assert failed == {"plan_qdot_0", "q_f", "qdot_T", "rest_drift"}
    c = _checks(r)
    v = np.array(r.scenario.initial.qdot)
    T = r.metrics["T"]
    assert T == pytest.approx(2.0, abs=1e-12)  # printed k = 4/3 times T = 1.5
    # E8: the printed (15) leaves qdot(T) = qdot0 (1 - 1/T), here qdot0 / 2.
    np.testing.assert_allclose(c["qdot_T"].simulated, v * (1 - 1 / T), rtol=0, atol=1e-3)
    # E7: the printed q_f = q0 + qdot0/3; the robot is at q0 + qdot0 (T - 2/3) at T.
    q0 = np.array(r.scenario.initial.q)
    np.testing.assert_allclose(c["q_f"].simulated, q0 + v * (T - 2 / 3), rtol=0, atol=1e-3)
    assert c["q_f"].error > 0.5
    # The printed (14) q̈0 and (15) agree with each other, as do (15) and (16).
    assert c["qddot_0"].passed and c["peak_accel_ratio"].passed
    # E5: the printed plan starts at qdot0 / T, the robot at qdot0.
    np.testing.assert_allclose(c["plan_qdot_0"].analytic, v / T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c["plan_qdot_0"].simulated, v, rtol=0, atol=1e-12)
    # E5 is read on the robot's qdot(0), the scenario's qdot0 itself (not a later step).
    np.testing.assert_array_equal(c["plan_qdot_0"].simulated, v)


def test_printed_k_E9_leaves_the_corrected_run_peak_ratio_at_two():
    """The corrected law run over T' = k_printed T: its peak ratio is k / k_printed = 2."""
    sc = _scenario("ex2_as_printed.yaml")
    v, A = np.array(sc.initial.qdot), np.array(sc.controller.A_max)
    T = sc.controller.T
    k_printed = s.printed_time_scale(v, T, A)
    run = runner.run(_short("ex2_as_printed.yaml", T=k_printed * T, duration=2.2,
                            formulas="corrected", scale_time=False))
    peak = (np.abs(run.trajectory.qacc) / A).max()
    assert peak == pytest.approx(2.0, abs=1e-9)
    assert _checks(run)["k"].simulated == pytest.approx(2.0, abs=1e-9)
    # With the corrected k the same run peaks at exactly 1.
    k = s.time_scale(v, T, A)
    run = runner.run(_short("ex2_as_printed.yaml", T=k * T, duration=4.2,
                            formulas="corrected", scale_time=False))
    assert (np.abs(run.trajectory.qacc) / A).max() == pytest.approx(1.0, abs=1e-9)
    assert run.passed


def test_printed_k_scenario_E9_fails_only_on_the_peak_ratio():
    """ex2_printed_k: corrected law, printed k; the peak ratio is k / k_printed, not 1."""
    result = runner.run(SCENARIOS / "ex2_printed_k.yaml")
    checks = _checks(result)
    assert [c.name for c in result.checks if not c.passed] == ["peak_accel_ratio"]
    sc = result.scenario
    v, A, T = np.array(sc.initial.qdot), np.array(sc.controller.A_max), sc.controller.T
    expected = s.time_scale(v, T, A) / s.printed_time_scale(v, T, A)
    assert checks["peak_accel_ratio"].simulated == pytest.approx(expected, abs=1e-9)
    assert abs(expected - 1.0) > 0.05
    assert result.as_expected


def test_closed_loop_follows_the_plan_with_first_order_error_in_h():
    """q(t) - q_d(t) shrinks tenfold with the timestep: the only error is Euler's."""
    errors = []
    for h in (1e-3, 1e-4):
        sc = _short("ex2_planar3r.yaml", T=0.4, duration=0.5, timestep=h)
        r = runner.run(sc)
        tr = r.trajectory
        plan = s.plan(np.array(sc.initial.q), np.array(sc.initial.qdot), 0.4, tr.t)
        errors.append(np.abs(tr.q - plan.q).max())
        np.testing.assert_allclose(tr.qacc[0], -2 * np.array(sc.initial.qdot) / 0.4, rtol=0,
                                   atol=1e-9)
    assert errors[1] < 1e-3
    assert 8 < errors[0] / errors[1] < 12


def test_qacc_equals_u_at_every_step_before_T():
    sc = _short("ex2_planar3r.yaml", T=0.3, duration=0.35)
    r = runner.run(sc)
    tr = r.trajectory
    v = np.array(sc.initial.qdot)
    u = np.array([s.command(v, 0.3, t) for t in tr.t[:-1]])
    np.testing.assert_allclose(tr.qacc, u, rtol=0, atol=1e-9)


def test_at_rest_the_torque_is_gravity_of_the_analytic_model(results):
    r = results["ex2_planar3r"]
    tr = r.trajectory
    q_end = tr.q[-2]
    g = arm.gravity(r.robot.params, q_end)
    c = arm.coriolis(r.robot.params, q_end, tr.qdot[-2])
    np.testing.assert_allclose(tr.ctrl[-1], g + c, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.ctrl[-1], g, rtol=0, atol=1e-6)  # qdot ~ 1e-4: c ~ 1e-8
    assert np.abs(g).max() > 1.0


def test_rpr_at_rest_the_torque_vanishes_g_is_zero(results):
    tr = results["ex2_rpr"].trajectory
    i_T = int(np.ceil(0.8 / tr.timestep - 1e-6))
    assert np.abs(tr.ctrl[i_T:]).max() < 1e-6


def test_same_scenario_twice_same_bits():
    sc = _short("ex2_rpr_scaled.yaml", T=0.5, duration=1.3)  # T' = 2.4 T
    a, b = runner.run(sc).trajectory, runner.run(sc).trajectory
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.ctrl, b.ctrl)


# --- bad input: raised before any stepping ---------------------------------------------

BASE = {
    "model": "rpr",
    "initial": {"q": [0.5, 0.3, 0.0], "qdot": [1.0, 0.2, -1.0]},
    "controller": {"type": "stop_to_rest", "T": 0.8, "A_max": [1.0, 1.0, 1.0]},
    "duration": 1.0,
    "timestep": 1e-3,
}


def _with(path: str, value):
    import copy

    data = copy.deepcopy(BASE)
    *head, last = path.split(".")
    node = data
    for key in head:
        node = node[key]
    node[last] = value
    return data


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        (_with("controller.A_max", [1.0, 1.0]), "controller.A_max", "expected 3 numbers, got 2"),
        (_with("controller.A_max", None) | {"controller": {"type": "stop_to_rest", "T": 0.8,
                                                           "scale_time": True}},
         "controller.scale_time", "expected controller.A_max"),
        (_with("initial.qdot", [0.0, 0.0, 0.0]), "initial.qdot", "non-zero initial velocity"),
        (_with("initial.qdot", [1.0, 2.0, -1.0]), "initial.qdot", "leaves a joint range"),
        (_with("duration", 0.5), "duration", "longer than the motion time T = 0.8 s"),
        (_with("controller.scale_time", True) | {"duration": 1.5}, "duration",
         "longer than the motion time T = 2 s"),  # k = 2.5
    ],
)
def test_bad_input_is_rejected_before_stepping(data, key, message):
    sc = parse(data, source="bad.yaml")
    with pytest.raises(ScenarioError) as info:
        runner.prepare(sc)
    assert info.value.key == key
    assert str(info.value).startswith(f"bad.yaml: {key}: ")
    assert message in str(info.value)


def test_cli_run_json_of_the_as_printed_scenario(cli):
    import json

    res = cli("run", SCENARIOS / "ex2_as_printed.yaml", "--json", "--no-log")
    assert res.code == 1
    obj = json.loads(res.out)
    assert obj["expect"] == {"fail": ["q_f", "qdot_T", "rest_drift", "plan_qdot_0"]}
    assert obj["passed"] is False and obj["as_expected"] is True
    assert {c["name"] for c in obj["checks"] if not c["passed"]} == {
        "plan_qdot_0", "q_f", "qdot_T", "rest_drift"}


def test_expect_fail_is_met_only_by_exactly_the_named_checks(tmp_path, cli):
    # The errata predict q_f, qdot_T, rest_drift, plan_qdot_0: a list with one of them
    # missing, or one too many, is not what the run shows.
    text = (SCENARIOS / "ex2_as_printed.yaml").read_text()
    folder = tmp_path / "sc"
    folder.mkdir()
    for name, fail in [("right", "[q_f, qdot_T, rest_drift, plan_qdot_0]"),
                       ("missing", "[q_f, qdot_T, rest_drift]"),
                       ("extra", "[q_f, qdot_T, rest_drift, plan_qdot_0, qddot_0]")]:
        (folder / f"{name}.yaml").write_text(
            text.replace("expect: {fail: [q_f, qdot_T, rest_drift, plan_qdot_0]}",
                         f"expect: {{fail: {fail}}}").replace("name: ex2_as_printed", f"name: {name}"))
    res = cli("check", folder, "--no-log")
    assert res.code == 1
    assert "ok   right: 4/9 checks fail, as the errata predict" in res.out
    assert "BAD  missing: expected to fail q_f, qdot_T, rest_drift; failed q_f, qdot_T, " \
           "rest_drift, plan_qdot_0" in res.out
    assert "BAD  extra:" in res.out and "3 scenarios: 1 as expected, 2 not" in res.out


def test_the_old_expect_fail_is_refused_with_the_new_form(write_scenario):
    path = write_scenario((SCENARIOS / "ex2_as_printed.yaml").read_text().replace(
        "expect: {fail: [q_f, qdot_T, rest_drift, plan_qdot_0]}", "expect: fail"))
    with pytest.raises(ScenarioError, match=r"expect: expected 'pass' or \{fail: \[check names\]\}"):
        load(path)


def test_a_planned_motion_out_of_a_joint_range_names_the_joint(write_scenario):
    # q2 of the RPR is limited to [0, l2]: a q2 velocity that carries it past l2 before
    # the robot stops is refused before any step, naming the joint.
    text = (SCENARIOS / "ex2_rpr.yaml").read_text().replace(
        "qdot: [1.2, 0.3, -1.5]", "qdot: [1.2, 2.5, -1.5]")
    with pytest.raises(ScenarioError) as info:
        runner.prepare(load(write_scenario(text)))
    msg = str(info.value)
    assert "initial.qdot: the planned motion leaves a joint range: item 1 (q2): expected a " \
           "value in [0, 0.7]" in msg
