"""Exercise 3's experiment piece by piece, without a run: closed forms, measurements, probes.

The experiment of the exam's scenario (or one with another T) is built in a few ms; its
closed forms are compared with sim.analytic.pr_segment's timing laws and law (25) in
numpy, its measurements with values put into a made-up trajectory, and the normal force
read from two columns of qfrc_constraint (lambda_weights) with the efc rows MuJoCo
computed in a step. tests/test_ex3.py shows the same pieces on MuJoCo's runs.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controllers.constrained_inverse_dynamics import tau_reference
from sim import runner
from sim.analytic.pr_segment import TIMING_LAWS, PRSegment
from sim.errors import ScenarioError, SimulationError
from sim.exercises.ex3.exercise import EndEffector, NormalForce, lambda_weights
from sim.loop import Trajectory
from sim.model import build
from sim.params import PRSegmentParams
from sim.scenario import load
from tests.conftest import SCENARIOS

H = 2e-4  # [s] the exam scenario's timestep


def experiment(overrides: dict | None = None):
    sc = load(SCENARIOS / "ex3.yaml")
    return runner.prepare(sc.with_overrides(overrides or {})).experiment


@pytest.fixture(scope="module")
def short():
    """The exam's segment with T = 10 ms (i_T = 50) over 12 ms."""
    return experiment({"controller.T": 0.01, "duration": 0.012})


def made_up(e, n_steps: int, *, t0: float = 0.0, seed: int = 0) -> Trajectory:
    """Random states, commands and signals of ``n_steps`` steps of e's model from t0."""
    rng = np.random.default_rng(seed)
    m = e.robot.model
    q = np.tile(e.q0, (n_steps + 1, 1)) + rng.normal(0, 0.05, (n_steps + 1, m.nq))
    return Trajectory(timestep=H, t=t0 + H * np.arange(n_steps + 1), q=q,
                      qdot=rng.normal(0, 1, (n_steps + 1, m.nv)),
                      ctrl=rng.normal(0, 100, (n_steps, 2)), qacc=rng.normal(0, 1, (n_steps, m.nv)),
                      command=rng.normal(0, 100, (n_steps, 2)),
                      signals={"normal_force": rng.normal(0, 1e-3, (n_steps, 1)),
                               "p": rng.normal(0, 1, (n_steps, 2)),
                               "line_violation": rng.normal(0, 1e-5, (n_steps, 1))})


# --- closed forms ------------------------------------------------------------------


@pytest.mark.parametrize(("timing", "formulas"), [("path_cubic", "corrected"),
                                                   ("q2_cubic", "corrected"),
                                                   ("path_cubic", "printed")])
def test_first_step_closed_forms_are_the_timing_laws(timing, formulas):
    e = experiment({"controller.timing": timing, "controller.formulas": formulas,
                    "controller.T": 1.6, "duration": 1.6})
    r = e.model
    plan = TIMING_LAWS[timing](r, 1.6)
    q0 = e.q_start
    assert e.path_acceleration_0() == pytest.approx(plan.sddot(0.0), rel=1e-9)
    np.testing.assert_allclose(e.qddot_d_0(), r.F(q0) * plan.vdot_d(0.0), rtol=1e-9, atol=0)
    vdot = plan.sddot(0.0) if formulas == "printed" else plan.vdot_d(0.0)
    assert e.vdot_d_0() == pytest.approx(vdot, rel=1e-9)
    F = r.F_as_printed(q0) if formulas == "printed" else r.F(q0)
    np.testing.assert_array_equal(e.F_q0(), F)
    # (26) at rest: the corrected law (25) at t = 0, whatever the formulas.
    tau = tau_reference(r, plan, q0, np.zeros(2), 0.0)
    np.testing.assert_allclose(e.tau_0(), tau, rtol=1e-9, atol=0)


def test_the_exams_numbers():
    e = experiment()
    assert e.vdot_d_0() == pytest.approx(0.4201, abs=1e-4)
    assert e.path_acceleration_0() == pytest.approx(1.5297, abs=1e-4)
    np.testing.assert_allclose(e.tau_0(), [185.78, 28.65], rtol=0, atol=5e-3)
    np.testing.assert_allclose(e.F_q0(), [-4.2707, 1.0], rtol=0, atol=1e-4)


@pytest.mark.parametrize(("overrides", "key", "words"), [
    ({"controller.T": 0.00101}, "controller.T", "expected T a whole number of timesteps"),
    ({"controller.T": 1.0001}, "controller.T", "expected T a whole number of timesteps"),
    ({"controller.T": 2.0, "duration": 1.9998}, "duration", "at least T = 2 s"),
])
def test_T_on_a_step_and_a_duration_of_at_least_T(overrides, key, words):
    with pytest.raises(ScenarioError) as info:
        experiment(overrides)
    assert info.value.key == key and words in str(info.value)


@pytest.mark.parametrize("overrides", [{"controller.T": 0.001}, {"controller.T": 3.0002,
                                                                 "duration": 3.0002}])
def test_T_on_a_step_and_a_duration_of_T_are_accepted(overrides):
    e = experiment(overrides)
    assert e.i_T == round(e.T / H) and e.i_T * H == pytest.approx(e.T, abs=1e-15)


def test_a_segment_end_at_the_reach_L_is_refused():
    with pytest.raises(ScenarioError, match=r"expected \|x_B\| < L = 1"):
        experiment({"params.B": [-1.0, 1.0]})
    with pytest.raises(ScenarioError, match=r"expected \|x_A\| < L = 1"):
        experiment({"params.A": [1.0, 2.0]})
    experiment({"params.A": [0.999, 2.0]})


# --- measurements ------------------------------------------------------------------


def test_measured_reads_each_value_where_it_is_defined(short):
    e = short
    r = e.model
    tr = made_up(e, 60)
    A, B = np.asarray(r.A), np.asarray(r.B)
    tr.signals["p"][:50] = A + np.outer(np.arange(50) / 50, B - A)  # along AB
    tr.q[50, :2] = r.ik(B)  # P at B at T
    tr.signals["normal_force"][7] = -0.02  # the largest |lambda|
    tr.signals["line_violation"][33] = -3e-4
    s = e.measured(tr)
    np.testing.assert_allclose(s["q_0"], e.q_start, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s["p_T"], B, rtol=0, atol=1e-12)
    assert s["Delta"] == pytest.approx(r.delta, abs=1e-12)
    J = r.jacobian(e.q_start)
    assert s["sddot_0"] == pytest.approx(r.direction @ J @ tr.qacc[0, :2], abs=1e-9)
    assert s["vdot_d_0"] == pytest.approx(r.dy * tr.qacc[0, 1], abs=1e-15)
    np.testing.assert_array_equal(s["tau_0"], tr.command[0])
    assert s["lambda_max"] == 0.02 and s["line_violation_max"] == 3e-4
    np.testing.assert_array_equal(s["qdot_T"], tr.qdot[50, :2])
    # F_q0: qdot / (D qdot) at 10 ms, row 50.
    np.testing.assert_allclose(s["F_q0"], tr.qdot[50, :2] / (r.dy * tr.qdot[50, 1]), rtol=1e-15)
    np.testing.assert_allclose(s["M_q0"], r.inertia(e.q_start), rtol=0, atol=1e-9)
    np.testing.assert_allclose(s["g_q0"], r.gravity(e.q_start), rtol=0, atol=1e-9)
    a = e.answer_values(tr)
    assert a["tau_0"].tolist() == tr.command[0].tolist()
    assert a["vdot_d_0"] == pytest.approx(r.dy * tr.qacc[0, 1], abs=1e-15)
    m = e.metrics(tr)
    assert m["p_T_error"] == pytest.approx(0.0, abs=1e-12) and m["T"] == 0.01
    assert m["max_abs_tau"] == np.abs(tr.ctrl).max() and m["lambda_max"] == 0.02


def test_the_motion_direction_of_a_short_run_and_of_a_robot_at_rest(short):
    e = short
    tr = made_up(e, 30)  # 6 ms, shorter than the 10 ms: its last state
    tr.qdot[30, :2] = [0.3, 0.2]
    np.testing.assert_allclose(e._motion_direction(tr), np.array([0.3, 0.2]) / (e.model.dy * 0.2),
                               rtol=1e-15)
    tr.qdot[30, 1] = 0.0
    assert np.isnan(e._motion_direction(tr)).all() and e._motion_direction(tr).shape == (2,)


def test_the_checks_tolerances_on_first_step_values_are_relative(short):
    e = short
    tr = made_up(e, 60)
    c = {k.name: k for k in e.checks(tr)}
    for name in ("sddot_0", "vdot_d_0"):
        side = abs(c[name].analytic)
        assert c[name].tol == pytest.approx(1e-3 * max(1.0, side), rel=1e-12), name
    assert c["tau_0"].tol == 1e-6 and c["M_q0"].tol == 1e-9


# --- the diagnosis' terms and the report's curves -----------------------------------


@pytest.mark.parametrize("timing", ["path_cubic", "q2_cubic"])
def test_terms_add_up_to_law_25_at_the_time_since_the_first_row(timing):
    e = experiment({"controller.timing": timing, "controller.T": 0.02, "duration": 0.02})
    r = e.model
    plan = TIMING_LAWS[timing](r, 0.02)
    tr = made_up(e, 100, t0=0.5)
    rows = np.array([0, 17, 99])
    terms = e.terms(tr, rows)
    for j, k in enumerate(rows):
        q, qdot, t = tr.q[k, :2], tr.qdot[k, :2], k * H
        law = terms["MF_vdot_d"][j] + terms["c"][j] + terms["g"][j] + terms["ME_Adot_qdot"][j]
        np.testing.assert_allclose(law, tau_reference(r, plan, q, qdot, t), rtol=1e-12, atol=1e-9)
        printed = (terms["MF_printed_sddot_d"][j] + terms["c"][j] + terms["g"][j]
                   + terms["ME_Adot_qdot"][j])
        np.testing.assert_allclose(printed, tau_reference(r, plan, q, qdot, t, formulas="printed"),
                                   rtol=1e-12, atol=1e-9)
        M = r.inertia(q)
        np.testing.assert_allclose(terms["MF_printed_vdot_d"][j],
                                   M @ r.F_as_printed(q) * plan.vdot_d(t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(terms["M_F_sddot_d"][j], M @ r.F(q) * plan.sddot(t),
                                   rtol=1e-12, atol=1e-12)
        # A^T lambda of 1 N along n is J^T n, from MuJoCo's Jacobian of P.
        m = e.robot.model
        d = mujoco.MjData(m)
        d.qpos[:] = tr.q[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, m.site("ee").id)
        np.testing.assert_allclose(terms["AT_lambda"][j], jac[[0, 2]][:, :2].T @ r.normal,
                                   rtol=0, atol=1e-12)


def test_reference_curves_start_at_A_at_the_first_recorded_time():
    e = experiment({"controller.T": 0.01, "duration": 0.02})
    r = e.model
    tr = made_up(e, 100, t0=0.3)
    lam, line, p_d, q_d, law = e.reference_curves(tr)
    for c in (lam, line):
        assert c.t.tolist() == [0.3, tr.t[-1]] and c.values.ravel().tolist() == [0.0, 0.0]
    assert p_d.t[0] == 0.3 and p_d.t[-1] == tr.t[-1] and len(p_d.t) == 400
    np.testing.assert_allclose(p_d.values[0], r.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p_d.values[-1], r.B, rtol=0, atol=1e-12)  # at rest at B
    for k in (0, 77, 150, 399):
        q = q_d.values[k, :2]
        np.testing.assert_allclose(r.fk(q), p_d.values[k], rtol=0, atol=1e-9)
    np.testing.assert_allclose(q_d.values[0, :2], e.q_start, rtol=0, atol=1e-9)
    assert law.t[0] == 0.3


# --- probes and the normal force from qfrc_constraint ------------------------------


def test_end_effector_probe_is_the_sites_x_and_z():
    robot = build("pr_segment")
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = [0.4, 0.9, 0.1]
    mujoco.mj_kinematics(m, d)
    out = np.zeros(2)
    EndEffector(m)(m, d, out)
    x, _, z = d.site_xpos[m.site("ee").id]
    assert out.tolist() == [x, z] and abs(x - z) > 0.1


def _stepped(m, seed: int):
    """A state off the line's rest, pushed by random torques, after one mj_step."""
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(m)
    e = experiment()
    d.qpos[:] = e.q0
    d.qvel[:2] = rng.normal(0, 0.5, 2)
    d.ctrl[:] = rng.normal(0, 200, 2)
    mujoco.mj_step(m, d)
    return d, e


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lambda_weights_read_the_normal_force_of_the_efc_rows(seed):
    e = experiment()
    m = e.robot.model
    d, _ = _stepped(m, seed)
    n = e.model.normal
    w = lambda_weights(m, m.site("ee").id, (float(n[0]), float(n[1])), 0)
    assert (w.q1, w.s) == (0, 2)
    lam = np.zeros(1)
    NormalForce(m, e.model)(m, d, lam)
    assert abs(lam[0]) > 1.0
    got = w.w_q1 * d.qfrc_constraint[w.q1] + w.w_s * d.qfrc_constraint[w.s]
    assert got == pytest.approx(lam[0], rel=1e-9)
    # The probe's row: the connect's three rows, x and z of the force on P.
    f = d.efc_force[:3]
    assert lam[0] == pytest.approx(n[0] * f[0] + n[1] * f[2], rel=1e-12)


def test_lambda_weights_in_a_shared_data_are_those_of_a_new_one():
    # sim.exercises.ex3.batched computes every episode's weights in one MjData: one left
    # in another (here non-finite) state by another model of the same sizes gives the
    # same weights.
    e = experiment()
    m = e.robot.model
    other = build("pr_segment", PRSegmentParams(A=(0.6, 1.8), B=(0.2, 0.9))).model
    shared, _ = _stepped(other, 4)
    shared.qpos[1] = np.nan  # as a diverged episode would leave it
    for model in (m, other):
        n = PRSegment.from_params(build("pr_segment").params).normal
        args = (model, model.site("ee").id, (float(n[0]), float(n[1])), 0)
        assert lambda_weights(*args, data=shared) == lambda_weights(*args)
    assert lambda_weights(*args) != lambda_weights(m, *args[1:])  # the models differ


def _weights(m):
    n = PRSegment.from_params(build("pr_segment").params).normal
    return lambda_weights(m, m.site("ee").id, (float(n[0]), float(n[1])), 0)


def _refused(m, words: str):
    with pytest.raises(ValueError, match=words):
        _weights(m)


def _accepted(m):
    assert (_weights(m).q1, _weights(m).s) == (0, 2)


def test_lambda_weights_refuse_what_else_could_act_on_the_sliders():
    dsbl = mujoco.mjtDisableBit
    base = build("pr_segment").model
    _accepted(base)
    for flag in (dsbl.mjDSBL_EQUALITY, dsbl.mjDSBL_CONSTRAINT):
        m = build("pr_segment").model
        m.opt.disableflags |= flag
        _refused(m, "expected the equality constraint enabled")
    for dof in (0, 2):
        m = build("pr_segment").model
        m.jnt_limited[m.dof_jntid[dof]] = 1
        _refused(m, f"a limit acts on dof {dof}")
        m.opt.disableflags |= dsbl.mjDSBL_LIMIT
        _accepted(m)
        m = build("pr_segment").model
        m.dof_frictionloss[dof] = 0.5
        _refused(m, f"friction loss acts on dof {dof}")
        m.opt.disableflags |= dsbl.mjDSBL_FRICTIONLOSS
        _accepted(m)
    m = build("pr_segment").model
    m.geom_contype[0] = 1
    m.geom_conaffinity[1] = 1
    _refused(m, "a contact may act on the robot")
    m.opt.disableflags |= dsbl.mjDSBL_CONTACT
    _accepted(m)
    m = build("pr_segment").model
    m.geom_contype[0] = 2  # 2 & 1 = 0: no pair can touch
    m.geom_conaffinity[:] = 1
    m.geom_contype[1:] = 0
    _accepted(m)
    m = build("pr_segment").model
    m.jnt_type[m.dof_jntid[0]] = mujoco.mjtJoint.mjJNT_HINGE
    _refused(m, "expected dof 0 to be a slider")


@pytest.mark.parametrize("time_steps", [0, 10])
def test_normal_force_probe_finds_no_row_among_other_constraints(time_steps):
    # The equality off and three joint limits active: three efc rows, none of them the
    # connect's (the first of them has id 0, as the equality does). 0 would pass for none.
    robot = build("pr_segment")
    m = robot.model
    m.jnt_limited[:] = 1
    m.jnt_range[:] = [5.0, 6.0]  # every joint below its range
    d = mujoco.MjData(m)
    d.eq_active[m.equality("on_segment").id] = 0
    mujoco.mj_forward(m, d)
    assert d.nefc == 3 and d.efc_id[0] == 0
    assert (d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT).all()
    d.time = time_steps * m.opt.timestep
    probe = NormalForce(m, PRSegment.from_params(robot.params))
    with pytest.raises(SimulationError, match="no constraint row") as info:
        probe(m, d, np.zeros(1))
    step = max(time_steps - 1, 0)  # the step that started from the state before
    assert info.value.step == step and info.value.time == pytest.approx(step * m.opt.timestep)
