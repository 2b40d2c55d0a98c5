"""Exercise 2's experiment piece by piece, without a run: set-up, closed forms, checks.

Each test builds the experiment of a small RPR or planar 3R scenario (a few ms) and
hands it a trajectory or a Summary made up for the case, so the value every check reads
(the drift after T, the peak acceleration ratio and its joint, the largest jump of the
command...) is known by construction, and a wrong formula in the judge changes it.
The closed-loop tests (tests/test_ex2.py) show the same pieces on MuJoCo's runs.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from sim import runner
from sim.analytic import cubic_rest_plan as plan
from sim.errors import ScenarioError
from sim.exercises.ex2.exercise import Summary, coordination, rest_index
from sim.loop import Trajectory
from sim.scenario import parse

H = 1e-3  # [s] the scenarios' timestep
BASE = {
    "model": "rpr",
    "initial": {"q": [0.5, 0.3, 0.0], "qdot": [1.0, 0.2, -1.0]},
    "controller": {"type": "stop_to_rest", "T": 0.8, "A_max": [1.0, 1.0, 4.0]},
    "duration": 1.0,
    "timestep": H,
}


def scenario(**changes):
    """BASE with top-level keys replaced and ``controller`` keys updated."""
    data = copy.deepcopy(BASE)
    data["controller"].update(changes.pop("controller", {}))
    data.update(changes)
    return parse(data, source="ex2.yaml")


def experiment(**changes):
    return runner.prepare(scenario(**changes)).experiment


def trajectory(n_steps: int, n: int = 3, *, t0: float = 0.0, seed: int = 0) -> Trajectory:
    """Random states and commands of n_steps steps from time t0 (every field distinct)."""
    rng = np.random.default_rng(seed)
    return Trajectory(timestep=H, t=t0 + H * np.arange(n_steps + 1),
                      q=rng.uniform(0.1, 0.6, (n_steps + 1, n)),
                      qdot=rng.normal(0, 1, (n_steps + 1, n)),
                      ctrl=rng.normal(0, 1, (n_steps, n)),
                      qacc=rng.normal(0, 1, (n_steps, n)),
                      command=rng.normal(0, 1, (n_steps, n)))


def checks(exp, summary) -> dict:
    return {c.name: c for c in exp.checks_from(summary)}


def summary(**changes) -> Summary:
    """A Summary of a run that meets every check of BASE, with fields replaced."""
    fields = dict(q_T=np.zeros(3), qdot_T=np.zeros(3), qdot_start=np.array([1.0, 0.2, -1.0]),
                  qacc_0=np.zeros(3), drift=0.0, peak_ratio=1.0, peak_joint=0,
                  coordination=0.0, tau_jump=0.0, tau_peak=1.0)
    return Summary(**(fields | changes))


# --- helpers -----------------------------------------------------------------------


def test_coordination_is_the_largest_distance_from_the_line_along_qdot0():
    q0, v = np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 2.0])  # |v| = 3
    on_line = q0 + np.outer([0.0, 0.5, -0.2, 1.3], v)
    assert coordination(on_line, q0, v) == pytest.approx(0.0, abs=1e-15)
    off = np.array([2.0, -1.0, 0.0]) / math.sqrt(5.0)  # unit, normal to v
    q = np.vstack([on_line, q0 + 0.7 * v + 0.25 * off, q0 + 0.1 * off])
    assert coordination(q, q0, v) == pytest.approx(0.25, abs=1e-15)


def test_rest_index_is_the_first_row_at_or_after_T():
    assert rest_index(0.8, 1e-3) == 800  # T on a step: that step, not the next
    assert rest_index(0.3, 1e-4) == 3000  # 0.3 / 1e-4 = 2999.9999999999995
    assert rest_index(0.8004, 1e-3) == 801
    assert rest_index(0.8, 2e-3) == 400


# --- set-up ------------------------------------------------------------------------


def test_time_scaling_picks_k_from_the_formulas_or_time_scaling():
    v, T, A = np.array([1.0, 0.2, -1.0]), 0.8, np.array([1.0, 1.0, 4.0])
    k, k_printed = plan.time_scale(v, T, A), plan.printed_time_scale(v, T, A)
    assert k == pytest.approx(2.5) and k_printed == pytest.approx(2**0.5 / 0.8)
    for controller, want in [({}, k), ({"formulas": "printed"}, k_printed),
                             ({"time_scaling": "printed"}, k_printed),
                             ({"formulas": "printed", "time_scaling": "corrected"}, k)]:
        e = experiment(controller=controller)
        assert e.k == want, controller
        assert e.i_star == 0 and e.T == T and e.T_plan == T  # scale_time off: T runs
    e = experiment(controller={"scale_time": True}, duration=2.5)
    assert e.T == pytest.approx(T * k, abs=1e-15) and e.T_plan == T
    assert e.i_T == 2000 and e.scaled
    assert e._reference_T() == pytest.approx(T * k, abs=1e-15)
    # Printed (16) runs T' = k_printed T; the reference (the exam's law) keeps the corrected k.
    e = experiment(controller={"scale_time": True, "formulas": "printed"}, duration=2.5)
    assert e.T == pytest.approx(T * k_printed, abs=1e-15)
    assert e._reference_T() == pytest.approx(T * k, abs=1e-15)


def test_without_A_max_there_is_no_k_and_no_worst_joint():
    e = experiment(controller={"A_max": None})
    assert math.isnan(e.k) and e.i_star == -1 and e.A_max is None
    assert e.T == 0.8 and not e.scaled and not e.printed
    names = [c.name for c in e.checks_from(summary(peak_ratio=math.nan, peak_joint=-1))]
    assert names == ["q_f", "qddot_0", "qdot_T", "rest_drift", "coordinated", "tau_jump"]
    assert set(e.metrics(trajectory(1000))) == {"T", "T_plan", "max_abs_tau", "tau_end"}


def test_the_worst_joint_is_the_largest_qdot0_over_A_max():
    e = experiment(controller={"A_max": [4.0, 0.1, 2.0]})  # 0.25, 2, 0.5
    assert e.i_star == 1 and e.k == pytest.approx(2 * 0.2 / (0.1 * 0.8))


@pytest.mark.parametrize(("changes", "key", "message"), [
    ({"duration": 0.8}, "duration", "longer than the motion time T = 0.8 s"),  # i_T = end
    ({"controller": {"scale_time": True}, "duration": 2.0}, "duration",
     "longer than the motion time T = 2 s"),  # T' = 2.5 T = 2 s
    ({"controller": {"scale_time": True}, "design": "own", "duration": 2.5}, "design",
     "expected the exam's design with scale_time"),
    ({"controller": {"A_max": [1.0, 2.0, 3.0, 4.0]}}, "controller.A_max",
     "expected 3 numbers, got 4"),
])
def test_bad_set_up_names_its_key(changes, key, message):
    with pytest.raises(ScenarioError) as info:
        experiment(**changes)
    assert info.value.key == key and message in str(info.value)


@pytest.mark.parametrize("changes", [{"duration": 0.801}, {"design": "own"},
                                     {"controller": {"scale_time": True}, "duration": 2.001}])
def test_a_good_set_up_is_accepted(changes):
    e = experiment(**changes)
    assert e.i_T < round(e.duration / H)


def test_a_robot_whose_dofs_are_not_its_joints_is_refused():
    sc = scenario()
    # The RPR's three joints, and a free body beside them: 9 dofs.
    xml = """<mujoco><worldbody>
      <body><joint name="q1"/><geom size=".1"/>
        <body><joint name="q2"/><geom size=".1"/>
          <body><joint name="q3"/><geom size=".1"/></body></body></body>
      <body pos="1 0 0"><freejoint/><geom size=".1"/></body>
    </worldbody></mujoco>"""
    robot = dataclasses.replace(runner.build_robot(sc), model=mujoco.MjModel.from_xml_string(xml))
    from sim.exercises.ex2.exercise import Experiment

    with pytest.raises(ScenarioError, match="expected a robot whose dofs are its 3 joints, got 9 "
                                            "dofs") as info:
        Experiment(sc, robot)
    assert info.value.key == "model"


def test_a_printed_motion_that_overshoots_a_joint_range_and_comes_back_is_refused():
    # Printed (15) with T = 0.5: qdot = v (1 - 8 t + 8 t^2) reverses at t* = 0.146 s, so
    # q2 (in [0, 0.7]) goes up by 0.021 first, then down below its start (0.2 lower at the
    # end). Only the samples near t* see it leave its range.
    ts = (1 - 2**-0.5) / 2
    q2_peak = 0.3 * (ts - 4 * ts**2 + 8 / 3 * ts**3)
    assert 0.02 < q2_peak < 0.021
    changes = {"initial": {"q": [0.5, 0.69, 0.0], "qdot": [0.1, 0.3, 0.1]},
               "controller": {"T": 0.5, "formulas": "printed", "A_max": None}}
    with pytest.raises(ScenarioError, match="planned motion leaves a joint range: item 1"):
        experiment(**changes)
    changes["initial"]["q"] = [0.5, 0.67, 0.0]  # 0.67 + 0.019 stays in range
    e = experiment(**changes)
    t = np.linspace(0.0, 1.0, 2001)
    assert e.predicted_path(t)[:, 1].max() == pytest.approx(0.67 + q2_peak, abs=1e-4)


# --- closed forms ------------------------------------------------------------------


@pytest.mark.parametrize("formulas", ["corrected", "printed"])
def test_predicted_path_integrates_the_laws_qddot(formulas):
    # q(t) of qddot = u(t) (corrected or printed (15)) from q0, qdot0: its finite
    # differences give the law's qdot and u, before and after T.
    e = experiment(controller={"formulas": formulas, "A_max": None})
    u = plan.printed_command if formulas == "printed" else plan.command
    v, T = e.qdot0, e.T
    t = np.array([0.0, 0.13, 0.41, 0.7, 0.79, 0.85, 0.97])
    d = 1e-5
    q = e.predicted_path(np.concatenate([t - d, t, t + d]))
    qm, q0, qp = q[: len(t)], q[len(t): 2 * len(t)], q[2 * len(t):]
    np.testing.assert_allclose(e.predicted_path(np.array([0.0]))[0], e.q0, rtol=0, atol=1e-15)
    qddot = (qp - 2 * q0 + qm) / d**2
    for k, tk in enumerate(t[1:], start=1):
        if abs(tk - T) > 2 * d:
            np.testing.assert_allclose(qddot[k], u(v, T, tk), rtol=0, atol=1e-4)
    # Velocity: qdot0 plus the integral of u.
    qdot = (qp - qm) / (2 * d)
    s = np.minimum(t, T)[:, None]
    a = 2 * v / T**2 if formulas == "printed" else 2 * v / T
    want = v + a * (s**2 / (2 * T) - s)
    np.testing.assert_allclose(qdot[1:], want[1:], rtol=0, atol=1e-6)


def test_final_configuration_and_initial_acceleration_follow_the_formulas():
    v, q0, T = np.array([1.0, 0.2, -1.0]), np.array([0.5, 0.3, 0.0]), 0.8
    e = experiment()
    np.testing.assert_allclose(e.final_configuration(), q0 + T * v / 3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(e.initial_acceleration(), -2 * v / T, rtol=0, atol=1e-15)
    e = experiment(controller={"formulas": "printed"})
    np.testing.assert_allclose(e.final_configuration(), q0 + v / 3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(e.initial_acceleration(), -2 * v / T**2, rtol=0, atol=1e-15)


def test_known_factor_is_one_over_the_reference_T():
    e = experiment(controller={"scale_time": True}, duration=2.5)
    ((factor, text),) = e.known_factors()["M_u"]
    assert factor == pytest.approx(1 / (0.8 * 2.5), abs=1e-15) and "T = 2 s" in text


def test_terms_are_M_u_of_the_time_since_the_first_row_and_rne():
    e = experiment(controller={"A_max": None})
    tr = trajectory(20, t0=0.35)
    rows = np.array([0, 3, 19])
    terms = e.terms(tr, rows)
    m, d = e.robot.model, mujoco.MjData(e.robot.model)
    M = np.zeros((3, 3))
    for j, k in enumerate(rows):
        d.qpos[:], d.qvel[:] = tr.q[k], tr.qdot[k]
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        u = plan.command(e.qdot0, 0.8, k * H)  # t from the run's start, not from 0
        np.testing.assert_allclose(terms["M_u"][j], M @ u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(terms["c"][j] + terms["g"][j], d.qfrc_bias, rtol=0, atol=1e-12)


def test_reference_curves_span_the_run_from_its_first_time():
    e = experiment(controller={"A_max": None})
    tr = trajectory(1000, t0=0.25)
    q_d, rest, law = e.reference_curves(tr)
    assert q_d.t[0] == 0.25 and q_d.t[-1] == tr.t[-1] and len(q_d.t) == 400
    np.testing.assert_allclose(q_d.values, plan.plan(e.q0, e.qdot0, 0.8, q_d.t - 0.25).q,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(q_d.values[0], e.q0, rtol=0, atol=1e-15)
    assert rest.t[0] >= 0.25 + 0.8 > rest.t[0] - (q_d.t[1] - q_d.t[0])
    assert rest.band == 1e-3 and rest.check == "rest_drift"
    np.testing.assert_allclose(rest.values, e.final_configuration() + 0 * rest.values,
                               rtol=0, atol=1e-15)
    assert law.series == "command" and law.t[0] == 0.25


def test_the_rest_curve_starts_at_a_sample_on_T():
    # 400 samples over [0, 3.99] s: one every 0.01 s, one of them on T = 0.8.
    e = experiment(controller={"A_max": None}, duration=3.99)
    tr = trajectory(3990)
    q_d, rest, _ = e.reference_curves(tr)
    on_T = np.flatnonzero(q_d.t >= 0.8)[0]
    assert q_d.t[on_T] == 0.8 and rest.t[0] == 0.8 and len(rest.t) == 400 - on_T


# --- what the checks read ----------------------------------------------------------


def test_summarize_reads_each_quantity_where_it_is_defined():
    e = experiment()  # i_T = 800, A_max = (1, 1, 4)
    tr = trajectory(1000)
    tr.q[800:] = tr.q[800]
    tr.q[900, 1] += 0.004  # the drift after T
    tr.q[100, 0] += 1.0  # before T: not drift
    tr.qacc[:] = 0.1
    tr.qacc[0] = [0.3, -0.2, 0.5]  # the first step's, not the second's
    tr.qacc[300, 1] = 1.4  # ratio 1.4
    tr.qacc[500, 2] = -6.0  # ratio 1.5: the peak, on joint 2
    tr.command[:] = [1.0, 2.0, 4.0]
    tr.command[400:, 1] += 0.3
    s = e.summarize(tr)
    np.testing.assert_array_equal(s.q_T, tr.q[800])
    np.testing.assert_array_equal(s.qdot_T, tr.qdot[800])
    np.testing.assert_array_equal(s.qdot_start, tr.qdot[0])
    np.testing.assert_array_equal(s.qacc_0, tr.qacc[0])
    assert s.drift == pytest.approx(0.004, abs=1e-15)
    assert s.peak_ratio == pytest.approx(1.5, abs=1e-15) and s.peak_joint == 2
    assert s.tau_jump == pytest.approx(0.3, abs=1e-15) and s.tau_peak == 4.0
    assert s.coordination == coordination(tr.q, e.q0, e.qdot0)
    assert e.answer_values(tr)["q_f"].tolist() == tr.q[800].tolist()
    assert e.answer_values(tr)["qddot_0"].tolist() == tr.qacc[0].tolist()


def test_without_A_max_the_summary_has_no_peak():
    e = experiment(controller={"A_max": None})
    s = e.summarize(trajectory(1000))
    assert math.isnan(s.peak_ratio) and s.peak_joint == -1


@pytest.mark.parametrize(("control_period", "jump"), [(0.01, 0.0), (0.005, 0.5)])
def test_a_run_of_one_or_two_commands(control_period, jump):
    # One command over the whole run: no jump. Two: the jump between them, not the
    # changes inside a control period (the command is held there).
    e = experiment(controller={"T": 0.002, "A_max": None}, duration=0.01,
                   control_period=control_period)
    tr = trajectory(10)
    tr.command[:] = 1.0
    tr.command[5:] = 1.5
    tr.command[3] = 9.0  # not at a control step
    assert e.summarize(tr).tau_jump == jump


def test_tau_jump_bound_is_one_percent_of_the_largest_tau():
    e = experiment()
    c = checks(e, summary(tau_jump=0.5, tau_peak=60.0))["tau_jump"]
    assert c.analytic == pytest.approx(0.6) and c.passed
    assert not checks(e, summary(tau_jump=0.7, tau_peak=60.0))["tau_jump"].passed


def test_the_checks_of_each_configuration():
    s = summary(peak_ratio=2.5, peak_joint=0, qdot_start=np.array([1.0, 0.2, -1.0]))
    e = experiment()
    c = checks(e, s)
    assert list(c) == ["q_f", "qddot_0", "qdot_T", "rest_drift", "coordinated", "tau_jump", "k"]
    assert c["k"].analytic == 2.5 and c["k"].passed
    assert "(14) corrected" in c["q_f"].note and "(16) corrected" in c["k"].note
    e = experiment(controller={"scale_time": True}, duration=2.5)
    c = checks(e, s._replace(peak_ratio=1.0))
    assert list(c)[-2:] == ["peak_accel_ratio", "peak_joint"] and "k" not in c
    assert c["peak_accel_ratio"].analytic == 1.0 and c["peak_accel_ratio"].passed
    assert c["peak_joint"].analytic == 0 and c["peak_joint"].passed
    assert c["peak_joint"].tol == 0.0
    assert not checks(e, s._replace(peak_ratio=1.0, peak_joint=1))["peak_joint"].passed
    e = experiment(controller={"formulas": "printed"})
    c = checks(e, s)
    assert "printed (14)" in c["q_f"].note and "printed (16)" in c["k"].note
    # E5: the printed plan starts at qdot0 / T.
    np.testing.assert_allclose(c["plan_qdot_0"].analytic, [1.25, 0.25, -1.25], rtol=0, atol=1e-15)


def test_metrics_name_the_run():
    e = experiment(controller={"scale_time": True}, duration=2.5)
    tr = trajectory(2500)
    m = e.metrics(tr)
    assert m["T"] == e.T and m["T_plan"] == 0.8 and m["k"] == e.k and m["i_star"] == 0
    assert m["max_abs_tau"] == np.abs(tr.command).max() and m["tau_end"] == tr.ctrl[-1].tolist()


def test_units_per_joint_and_over_joints():
    e = experiment()
    u = e.units
    assert (u.q, u.qdot, u.qddot) == ("rad, m, rad", "rad/s, m/s, rad/s", "rad/s^2, m/s^2, rad/s^2")
    assert (u.q_max, u.tau_max) == ("rad | m", "N m | N")
    e = runner.prepare(scenario(model="planar3r", initial={"q": [0.1, 0.2, 0.3],
                                                           "qdot": [0.5, -0.4, 0.3]})).experiment
    u = e.units
    assert (u.q, u.qdot, u.qddot, u.q_max, u.tau_max) == ("rad", "rad/s", "rad/s^2", "rad", "N m")
