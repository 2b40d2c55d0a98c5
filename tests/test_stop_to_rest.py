"""Exercise 2's closed forms (sim.analytic.cubic_rest_plan) and the control law's three forms."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controllers.stop_to_rest import BatchedStopToRest, StopToRest, reference_torque, scaled_time
from sim.analytic import cubic_rest_plan as s
from sim.model import build, full_mass_matrix

RNG_SEED = 20220111


def _cases(n_cases: int = 40, n: int = 3):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(n_cases):
        q0 = rng.uniform(-2, 2, n)
        v = rng.uniform(-2, 2, n)
        T = rng.uniform(0.2, 3.0)
        yield q0, v, T


# --- closed forms --------------------------------------------------------------------


def test_plan_meets_boundary_conditions_11():
    for q0, v, T in _cases():
        start, end = s.plan(q0, v, T, 0.0), s.plan(q0, v, T, T)
        np.testing.assert_allclose(start.q, q0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(start.qdot, v, rtol=0, atol=1e-15)
        np.testing.assert_allclose(end.qdot, 0.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(end.qddot, 0.0, rtol=0, atol=1e-15)


def test_plan_derivatives_match_central_differences():
    eps = 1e-6
    for q0, v, T in _cases(20):
        t = np.linspace(0.05 * T, 0.95 * T, 7)
        p = s.plan(q0, v, T, t)
        fd_v = (s.plan(q0, v, T, t + eps).q - s.plan(q0, v, T, t - eps).q) / (2 * eps)
        fd_a = (s.plan(q0, v, T, t + eps).qdot - s.plan(q0, v, T, t - eps).qdot) / (2 * eps)
        np.testing.assert_allclose(p.qdot, fd_v, rtol=0, atol=1e-8)
        np.testing.assert_allclose(p.qddot, fd_a, rtol=0, atol=1e-8)


def test_cubic_coefficients_E5_give_the_plan():
    for q0, v, T in _cases(10):
        a, b, c, d = s.cubic_coefficients(q0, v, T)
        np.testing.assert_allclose(c, T * v, rtol=0, atol=0)  # E5: c = T qdot0, not qdot0
        for t in (0.0, 0.3 * T, 0.8 * T, T):
            sig = t / T
            np.testing.assert_allclose(a * sig**3 + b * sig**2 + c * sig + d,
                                       s.plan(q0, v, T, t).q, rtol=0, atol=1e-14)


def test_plan_holds_rest_after_T():
    q0, v, T = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -1.5]), 1.3
    late = s.plan(q0, v, T, np.array([T, 1.5 * T, 10 * T]))
    np.testing.assert_allclose(late.q, np.tile(s.final_configuration(q0, v, T), (3, 1)),
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(late.qdot, 0.0)
    np.testing.assert_array_equal(late.qddot, 0.0)


def test_final_configuration_and_initial_acceleration_14_E7():
    for q0, v, T in _cases():
        np.testing.assert_allclose(s.final_configuration(q0, v, T), s.plan(q0, v, T, T).q,
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(s.final_configuration(q0, v, T), q0 + T * v / 3, rtol=0,
                                   atol=1e-15)
        np.testing.assert_allclose(s.initial_acceleration(v, T), s.plan(q0, v, T, 0.0).qddot,
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(s.initial_acceleration(v, T), -2 * v / T, rtol=0, atol=0)


def test_command_is_the_plan_acceleration_15_E8():
    for q0, v, T in _cases(10):
        for t in np.linspace(0, 1.4 * T, 15):
            np.testing.assert_allclose(s.command(v, T, t), s.plan(q0, v, T, t).qddot,
                                       rtol=0, atol=1e-15)


def test_printed_forms_agree_with_corrected_only_at_T_equal_1_E7():
    q0, v = np.array([0.2, -0.4, 0.9]), np.array([1.2, -0.7, 2.0])
    np.testing.assert_allclose(s.printed_final_configuration(q0, v),
                               s.final_configuration(q0, v, 1.0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.printed_initial_acceleration(v, 1.0),
                               s.initial_acceleration(v, 1.0), rtol=0, atol=1e-15)
    for t in (0.0, 0.4, 0.9):
        np.testing.assert_allclose(s.printed_command(v, 1.0, t), s.command(v, 1.0, t),
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(s.printed_plan_position(q0, v, 1.0, t),
                                   s.plan(q0, v, 1.0, t).q, rtol=0, atol=1e-15)
    T = 2.0
    assert np.abs(s.printed_final_configuration(q0, v) - s.final_configuration(q0, v, T)).min() > 0.2
    assert np.abs(s.printed_initial_acceleration(v, T) - s.initial_acceleration(v, T)).min() > 0.3


def test_printed_15_is_the_second_derivative_of_printed_13_at_any_T():
    # The printed u of (15) and qdot_d are consistent with the printed plan (13): they lose
    # the same factor T (E5, E6, E8), so at T != 1 they are derivatives of printed (13).
    q0, v, T, e = np.array([0.2, -0.4, 0.9]), np.array([1.2, -0.7, 2.0]), 1.7, 1e-4
    for t in (0.1, 0.6, 1.3):
        pos = [s.printed_plan_position(q0, v, T, t + k * e) for k in (-1, 0, 1)]
        np.testing.assert_allclose(s.printed_plan_velocity(v, T, t), (pos[2] - pos[0]) / (2 * e),
                                   rtol=0, atol=1e-7)
        np.testing.assert_allclose(s.printed_command(v, T, t), (pos[0] - 2 * pos[1] + pos[2]) / e**2,
                                   rtol=0, atol=1e-6)
        np.testing.assert_allclose(T * s.printed_command(v, T, t), s.command(v, T, t), rtol=1e-15)
    np.testing.assert_array_equal(s.printed_command(v, T, T), np.zeros(3))


def test_printed_plan_starts_at_qdot0_over_T_E5():
    v = np.array([1.2, -0.7, 2.0])
    for T in (0.5, 2.0):
        np.testing.assert_allclose(s.printed_plan_velocity(v, T, 0.0), v / T, rtol=0, atol=1e-15)
        eps = 1e-6
        q0 = np.zeros(3)
        fd = (s.printed_plan_position(q0, v, T, eps) - s.printed_plan_position(q0, v, T, -eps)) \
            / (2 * eps)
        np.testing.assert_allclose(fd, v / T, rtol=0, atol=1e-8)


def test_worst_joint_and_peak_ratio():
    v, A = np.array([1.0, -3.0, 0.5]), np.array([2.0, 4.0, 0.2])
    assert s.worst_joint(v, A) == 2  # 0.5 / 0.2 = 2.5 is the largest ratio
    T = 0.8
    assert s.peak_accel_ratio(v, T, A) == pytest.approx(2 * 0.5 / (T * 0.2), abs=1e-15)
    # The peak of |qddot_d| over [0, T] is at t = 0.
    t = np.linspace(0, T, 101)
    peak = (np.abs(s.plan(np.zeros(3), v, T, t).qddot) / A).max()
    assert peak == pytest.approx(s.peak_accel_ratio(v, T, A), abs=1e-14)


def test_time_scale_16_E9_brings_the_replanned_peak_to_one():
    rng = np.random.default_rng(1)
    for _ in range(40):
        v = rng.uniform(-2, 2, 3)
        A = rng.uniform(0.3, 3.0, 3)
        T = rng.uniform(0.2, 2.0)
        k = s.time_scale(v, T, A)
        assert k == pytest.approx(s.peak_accel_ratio(v, T, A), rel=1e-14)
        # The motion replanned over kT from the same state peaks at exactly A_max_i*.
        assert s.peak_accel_ratio(v, k * T, A) == pytest.approx(1.0, abs=1e-14)
        i = s.worst_joint(v, A)
        assert abs(s.initial_acceleration(v, k * T)[i]) == pytest.approx(A[i], rel=1e-14)


def test_printed_time_scale_E9_leaves_the_replanned_peak_off_one():
    v, A, T = np.array([1.2, 0.15, -0.9]), np.array([0.6, 1.0, 1.2]), 1.5
    k_printed = s.printed_time_scale(v, T, A)
    k = s.time_scale(v, T, A)
    assert k_printed == pytest.approx(4 / 3, abs=1e-12)
    assert k == pytest.approx(8 / 3, abs=1e-12)
    # Over k_printed T, the corrected plan from the robot's state peaks at k / k_printed = 2.
    assert s.peak_accel_ratio(v, k_printed * T, A) == pytest.approx(2.0, abs=1e-12)
    # It is consistent only with the printed law (15), whose peak falls as 1/T^2.
    i = s.worst_joint(v, A)
    assert abs(s.printed_initial_acceleration(v, k_printed * T)[i]) == pytest.approx(A[i])


# --- the law: fast path vs plain numpy reference, and the batched form ---------------


@pytest.fixture(params=["planar3r", "rpr"])
def robot(request):
    return build(request.param, timestep=1e-4)


def _random_data(robot, rng):
    m = robot.model
    d = mujoco.MjData(m)
    for i in range(robot.n):
        lo, hi = robot.joint_range(i) or (-np.pi, np.pi)
        d.qpos[i] = rng.uniform(lo, hi)
    d.qvel[:] = rng.uniform(-2, 2, m.nv)
    mujoco.mj_forward(m, d)
    return d


@pytest.mark.parametrize("formulas", ["corrected", "printed"])
def test_fast_law_matches_numpy_reference(robot, formulas):
    m = robot.model
    rng = np.random.default_rng(7)
    for _ in range(50):
        d0 = _random_data(robot, rng)
        T = rng.uniform(0.3, 2.0)
        law = StopToRest(T=T, formulas=formulas)
        law.reset(m, d0)
        qdot0 = d0.qvel.copy()
        d = _random_data(robot, rng)  # a later state of the run
        for t in (0.0, 0.37 * T, 0.99 * T, T, 1.5 * T):
            d.time = t
            out = law(m, d)
            tau = reference_torque(full_mass_matrix(m, d), d.qfrc_bias, qdot0, T, t,
                                   formulas=formulas)
            np.testing.assert_allclose(out, tau, rtol=0, atol=1e-9)


def test_fast_law_gives_qacc_equal_u(robot):
    """With tau from the M and qfrc_bias of mj_step1, MuJoCo's qacc is u exactly."""
    m = robot.model
    rng = np.random.default_rng(8)
    for _ in range(30):
        d = _random_data(robot, rng)
        T = rng.uniform(0.3, 2.0)
        law = StopToRest(T=T)
        law.reset(m, d)
        t = rng.uniform(0, T)
        d.time = t
        mujoco.mj_step1(m, d)
        d.ctrl[:] = law(m, d)
        mujoco.mj_step2(m, d)
        np.testing.assert_allclose(d.qacc, law.acceleration(t), rtol=0, atol=1e-9)
        np.testing.assert_allclose(law.acceleration(t), s.command(law.qdot0, T, t), rtol=0,
                                   atol=1e-15)


def test_after_T_the_law_is_the_bias_torque(robot):
    m = robot.model
    rng = np.random.default_rng(9)
    d = _random_data(robot, rng)
    law = StopToRest(T=0.5)
    law.reset(m, d)
    d.time = 0.5
    np.testing.assert_array_equal(law(m, d), d.qfrc_bias)


def _batch_inputs(robot, rng, nsim):
    """nsim random states, their qdot0 and T, and M (sparse) and qfrc_bias as Batch binds them."""
    datas = [_random_data(robot, rng) for _ in range(nsim)]
    qdot0 = rng.uniform(-2, 2, (nsim, robot.model.nv))
    T = rng.uniform(0.3, 2.0, nsim)
    M = np.array([d.M for d in datas])  # (nsim, nM) sparse
    bias = np.array([d.qfrc_bias for d in datas])
    return datas, qdot0, T, M, bias


@pytest.mark.parametrize("compiled", [True, False], ids=["kernel", "numpy"])
@pytest.mark.parametrize("formulas", ["corrected", "printed"])
def test_batched_law_matches_numpy_reference(robot, formulas, compiled):
    m = robot.model
    nsim = 25
    datas, qdot0, T, M, bias = _batch_inputs(robot, np.random.default_rng(10), nsim)
    law = BatchedStopToRest(m, qdot0, T, formulas=formulas, compiled=compiled)
    out = np.zeros((nsim, m.nv))
    for t in (0.0, 0.4, 1.1, 2.5):
        law(np.full(nsim, t), M, bias, out)
        for e, d in enumerate(datas):
            tau = reference_torque(full_mass_matrix(m, d), d.qfrc_bias, qdot0[e], T[e], t,
                                   formulas=formulas)
            np.testing.assert_allclose(out[e], tau, rtol=0, atol=1e-9)


@pytest.mark.parametrize("formulas", ["corrected", "printed"])
def test_batched_kernel_agrees_with_its_numpy_form(robot, formulas):
    """The compiled fast path against numpy_tau, its reference, to 1e-12 (in fact bit for
    bit: the same operations in the same order), at per-episode and shared times, before,
    at and after T, and with a NaN state (it must stay NaN, not become the bias)."""
    m = robot.model
    rng = np.random.default_rng(11)
    nsim = 17
    _, qdot0, T, M, bias = _batch_inputs(robot, rng, nsim)
    fast = BatchedStopToRest(m, qdot0, T, formulas=formulas)
    ref = BatchedStopToRest(m, qdot0, T, formulas=formulas, compiled=False)
    M[3, 0] = np.nan  # one diverged episode
    times = [rng.uniform(0, 2.5, nsim), T.copy(), T + 1e-9, 0.0, 0.7, 3.0]
    for t in times:
        a, b = np.full((nsim, m.nv), 7.0), np.full((nsim, m.nv), -7.0)
        fast(t, M, bias, a)
        ref(t, M, bias, b)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        assert np.isnan(a[3]).any() == np.isnan(b[3]).any()
        assert np.isfinite(np.delete(a, 3, axis=0)).all()


def test_law_refuses_a_model_whose_ctrl_is_not_tau():
    robot = build("pr_segment")  # a guide dof without a motor
    law = StopToRest(T=1.0)
    d = mujoco.MjData(robot.model)
    with pytest.raises(ValueError, match="one joint motor of gear 1 per dof"):
        law.reset(robot.model, d)
    with pytest.raises(ValueError, match="T must be positive"):
        StopToRest(T=0.0)


def test_scaled_time_is_T_prime_of_the_worst_joint_and_needs_a_bound_per_joint():
    v, A = [1.0, -0.2, 0.6], [1.0, 0.1, 2.0]  # |v| / A = 1, 2, 0.3: joint 1 is i*
    assert scaled_time(v, A) == pytest.approx(2 * 0.2 / 0.1, abs=1e-15)
    assert scaled_time(v, A, formulas="printed") == pytest.approx((2 * 0.2 / 0.1) ** 0.5, abs=1e-15)
    assert scaled_time(v, A) == pytest.approx(s.time_scale(np.array(v), 1.3, np.array(A)) * 1.3)
    with pytest.raises(ValueError):  # a missing bound is not a joint without one
        scaled_time(v, A[:2])


def test_the_law_module_is_a_file_a_student_could_submit():
    """controllers/stop_to_rest.py imports only the standard library, numpy and MuJoCo at
    module level: testbed bench grades a copy of it as a submission, in a sandbox whose
    import path holds no project package. The batched kernel is imported on first use."""
    import ast
    import sys

    import controllers.stop_to_rest as module

    tree = ast.parse(open(module.__file__, encoding="utf-8").read())
    tops = {(n.module if isinstance(n, ast.ImportFrom) else a.name).split(".")[0]
            for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))
            for a in (n.names if isinstance(n, ast.Import) else [n])}
    tops -= {"__future__", "mutmut"}  # mutmut's copy of the file imports its trampolines
    assert tops <= {"numpy", "mujoco"} | set(sys.stdlib_module_names), tops
