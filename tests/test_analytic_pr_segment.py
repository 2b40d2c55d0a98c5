"""Exercise 3's closed forms against MuJoCo, finite differences and the printed numbers.

MuJoCo side: the free PR (the connect equality disabled), whose robot block must be the
exam's (17) exactly: mj_fullM, mj_jacSite, mj_rne at zero velocity, c by difference.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.analytic.pr_segment import PathCubic, PRSegment, Q2Cubic, cubic
from sim.model import build

N_STATES = 60
ATOL = 1e-9
OTHER = {"L": 1.3, "d2": 0.45, "m1": 7.0, "m2": 3.5, "I2": 0.4, "g0": 3.7,
         "A": [0.9, 1.6], "B": [-0.2, 0.7]}
PARAMS = [pytest.param({}, id="exam"), pytest.param(OTHER, id="other")]


def free_pr(params):
    """The compiled robot with the constraint off, and its analytic model."""
    robot = build("pr_segment", params)
    m = robot.model
    m.eq_active0[:] = 0
    return robot, m, PRSegment.from_params(robot.params)


def states(seed, n=N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (np.array([rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)]),
               rng.normal(0, 2, 2))


@pytest.mark.parametrize("params", PARAMS)
def test_M_J_fk_g_c_match_mujoco_at_random_states(params):
    robot, m, an = free_pr(params)
    d = mujoco.MjData(m)
    assert not d.eq_active.any()
    sid = m.site("ee").id
    M = np.zeros((m.nv, m.nv))
    jacp = np.zeros((3, m.nv))
    g = np.zeros(m.nv)
    for q, qdot in states(1):
        d.qpos[:2], d.qvel[:2] = q, qdot
        d.qpos[2] = d.qvel[2] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(M[:2, :2], an.inertia(q), rtol=0, atol=ATOL)
        np.testing.assert_array_equal(M[:2, 2], 0.0)  # the guide is its own tree
        mujoco.mj_jacSite(m, d, jacp, None, sid)
        np.testing.assert_allclose(jacp[[0, 2]][:, :2], an.jacobian(q), rtol=0, atol=ATOL)
        np.testing.assert_array_equal(jacp[1], 0.0)  # planar in world x-z
        np.testing.assert_allclose(d.site_xpos[sid][[0, 2]], an.fk(q), rtol=0, atol=ATOL)
        bias = d.qfrc_bias[:2].copy()
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)  # mj_rne reads the velocities of mj_comVel
        mujoco.mj_rne(m, d, 0, g)  # qvel = 0: gravity only
        np.testing.assert_allclose(g[:2], an.gravity(q), rtol=0, atol=ATOL)
        np.testing.assert_allclose(bias - g[:2], an.coriolis(q, qdot), rtol=0, atol=ATOL)


def test_g_E10_uses_d2_in_the_potential_energy():
    """With d2 != 1, MuJoCo's g2 is g0 m2 d2 c2: the printed U2 = m2 g0 (q1 + s2) is not."""
    _, m, an = free_pr({"d2": 0.35})
    d = mujoco.MjData(m)
    q = np.array([0.4, 0.3])
    d.qpos[:2] = q
    mujoco.mj_forward(m, d)
    g = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 0, g)
    assert g[1] == pytest.approx(an.g0 * an.m2 * 0.35 * math.cos(q[1]), abs=ATOL)
    printed_g2 = an.g0 * an.m2 * math.cos(q[1])  # d/dq2 of m2 g0 (q1 + sin q2)
    assert abs(g[1] - printed_g2) > 10.0


def central(fun, x, eps=1e-6):
    """Central differences of fun at x along each coordinate: (len(fun), len(x))."""
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = eps
        cols.append((np.atleast_1d(fun(x + e)) - np.atleast_1d(fun(x - e))) / (2 * eps))
    return np.array(cols).T


@pytest.mark.parametrize("params", PARAMS)
def test_jacobians_match_central_differences(params):
    _, _, an = free_pr(params)
    for q, qdot in states(2):
        np.testing.assert_allclose(an.jacobian(q), central(an.fk, q), rtol=0, atol=1e-8)
        np.testing.assert_allclose(an.A_of(q), central(an.h, q)[0], rtol=0, atol=1e-8)
        eps = 1e-6
        adot_fd = (an.A_of(q + eps * qdot) - an.A_of(q - eps * qdot)) / (2 * eps)
        np.testing.assert_allclose(an.A_dot(q, qdot), adot_fd, rtol=0, atol=1e-7)
        # A(q) = grad_k^T J(q): the constraint is the line function at P.
        np.testing.assert_allclose(an.A_of(q), an.grad_k @ an.jacobian(q), rtol=0, atol=1e-12)


@pytest.mark.parametrize("params", PARAMS)
def test_E_F_invert_A_D(params):
    _, _, an = free_pr(params)
    for q, _ in states(3, 20):
        AD = np.vstack([an.A_of(q), an.D])
        assert np.linalg.det(AD) == pytest.approx(1.0, abs=1e-12)
        EF = np.column_stack([an.E, an.F(q)])
        np.testing.assert_allclose(AD @ EF, np.eye(2), rtol=0, atol=1e-12)


def constrained_kkt(an, q, qdot, tau):
    """Hard-constraint dynamics by the KKT system, independent of (23)-(24).

    [M  -A^T] [qddot ]   [tau - c - g]
    [A    0 ] [lambda] = [-Adot qdot ]
    """
    M, A = an.inertia(q), an.A_of(q)
    K = np.zeros((3, 3))
    K[:2, :2], K[:2, 2], K[2, :2] = M, -A, A
    rhs = np.concatenate([tau - an.coriolis(q, qdot) - an.gravity(q),
                          [-an.A_dot(q, qdot) @ qdot]])
    sol = np.linalg.solve(K, rhs)
    return sol[:2], sol[2]


@pytest.mark.parametrize("params", PARAMS)
def test_reduced_dynamics_23_and_multiplier_24_match_the_kkt_solution(params):
    _, _, an = free_pr(params)
    rng = np.random.default_rng(4)
    for _ in range(N_STATES):
        q = an.q_on_line(rng.uniform(0.2, 2.9))
        assert an.h(q) == pytest.approx(0.0, abs=1e-12)
        qdot = an.F(q) * rng.normal(0, 1.0)  # tangent to the constraint
        tau = rng.normal(0, 50, 2)
        qddot, lam = constrained_kkt(an, q, qdot, tau)
        vdot = an.reduced_vdot(q, qdot, tau)
        assert vdot == pytest.approx(an.D @ qddot, abs=ATOL)
        np.testing.assert_allclose(an.qddot(q, qdot, vdot), qddot, rtol=0, atol=ATOL)
        assert an.multiplier(q, qdot, tau) == pytest.approx(lam, abs=ATOL)
        assert an.multiplier(q, qdot, tau, vdot) == pytest.approx(lam, abs=ATOL)
        # The generalized force A^T lambda is the force grad_k lambda at P, normal to AB.
        f_p = an.normal * an.normal_force(lam)
        np.testing.assert_allclose(an.jacobian(q).T @ f_p, an.A_of(q) * lam, rtol=0, atol=ATOL)
        assert an.direction @ an.normal == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("params", PARAMS)
def test_law_25_asks_for_zero_multiplier(params):
    _, _, an = free_pr(params)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = an.q_on_line(rng.uniform(0.2, 2.9))
        qdot = an.F(q) * rng.normal(0, 1.0)
        vdot_d = rng.normal(0, 2.0)
        tau = an.tau(q, qdot, vdot_d)
        qddot, lam = constrained_kkt(an, q, qdot, tau)
        assert lam == pytest.approx(0.0, abs=ATOL)
        assert an.D @ qddot == pytest.approx(vdot_d, abs=ATOL)


@pytest.mark.parametrize("params", PARAMS)
def test_inverse_kinematics_on_the_plus_branch(params):
    _, _, an = free_pr(params)
    rng = np.random.default_rng(6)
    for _ in range(30):
        p = np.array([rng.uniform(-0.99, 0.99) * an.L, rng.uniform(-2, 2)])
        q = an.ik(p)
        assert 0.0 <= q[1] <= math.pi
        np.testing.assert_allclose(an.fk(q), p, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="expected"):
        an.ik(np.array([1.01 * an.L, 0.0]))


# --- timing laws ---------------------------------------------------------------------


def test_cubic_is_rest_to_rest():
    T = 1.7
    assert cubic(0.0, T) == (0.0, 0.0, pytest.approx(6 / T**2))
    s, v, _ = cubic(T, T)
    assert (s, v) == (pytest.approx(1.0), pytest.approx(0.0, abs=1e-15))
    assert cubic(-1.0, T) == (0.0, 0.0, 0.0)
    assert cubic(T + 1.0, T) == (1.0, 0.0, 0.0)


def fd_t(fun, t, eps=1e-6):
    return (fun(t + eps) - fun(t - eps)) / (2 * eps)


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("law", [PathCubic, Q2Cubic])
def test_timing_law_derivatives_and_end_points(params, law):
    _, _, an = free_pr(params)
    T = 1.9
    plan = law(an, T)
    q2_a, q2_b = an.ik(np.array(an.A))[1], an.ik(np.array(an.B))[1]
    assert plan.q2(0.0)[0] == pytest.approx(q2_a, abs=1e-12)
    assert plan.q2(T)[0] == pytest.approx(q2_b, abs=1e-12)
    assert plan.q2(0.0)[1] == 0.0 and plan.q2(T)[1] == pytest.approx(0.0, abs=1e-12)
    for t in np.linspace(0.05, T - 0.05, 15):
        q2, q2dot, q2ddot = plan.q2(t)
        assert q2dot == pytest.approx(fd_t(lambda s: plan.q2(s)[0], t), abs=1e-7)
        assert q2ddot == pytest.approx(fd_t(lambda s: plan.q2(s)[1], t), abs=1e-7)
        assert plan.v_d(t) == pytest.approx(an.dy * q2dot, abs=1e-12)  # v = D qdot
        assert plan.vdot_d(t) == pytest.approx(an.dy * q2ddot, abs=1e-12)


@pytest.mark.parametrize("law", [PathCubic, Q2Cubic])
def test_timing_laws_hold_rest_before_0_and_after_T(law):
    # Rest-to-rest: a law asked for t outside [0, T] (a run longer than T) keeps P at rest.
    _, _, an = free_pr({})
    T = 1.9
    plan = law(an, T)
    q2_a, q2_b = an.ik(np.array(an.A))[1], an.ik(np.array(an.B))[1]
    for t, q2_end in ((-0.3, q2_a), (T + 0.01, q2_b), (T + 0.7, q2_b)):
        assert plan.q2(t) == (pytest.approx(q2_end, abs=1e-12), 0.0, 0.0)
        assert (plan.v_d(t), plan.vdot_d(t)) == (0.0, 0.0)


@pytest.mark.parametrize("params", PARAMS)
def test_path_cubic_traces_the_segment_at_arc_length_s(params):
    _, _, an = free_pr(params)
    plan = PathCubic(an, 2.0)
    for t in np.linspace(0.0, 2.0, 21):
        s = plan.s(t)[0]
        p_d = np.array(an.A) + s * an.direction
        q = an.q_on_line(plan.q2(t)[0])
        np.testing.assert_allclose(an.fk(q), p_d, rtol=0, atol=1e-12)


# --- the printed numbers ---------------------------------------------------------------


@pytest.fixture
def exam():
    return PRSegment.from_params(build("pr_segment").params)


def test_printed_q0_M_g_Delta_sddot(exam):
    q0 = exam.ik(np.array(exam.A))
    np.testing.assert_allclose(q0, [1.2859, 0.7954], atol=5e-5)
    np.testing.assert_allclose(exam.inertia(q0), [[23, 3.36], [3.36, 4.08]], atol=5e-3)
    np.testing.assert_allclose(exam.gravity(q0), [225.63, 32.96], atol=5e-3)
    assert exam.delta == pytest.approx(1.0198, abs=5e-5)
    assert PathCubic(exam, 2.0).sddot(0.0) == pytest.approx(1.5297, abs=5e-5)


def test_printed_q0_M_g_match_mujoco(exam):
    _, m, _ = free_pr({})
    d = mujoco.MjData(m)
    d.qpos[:2] = exam.ik(np.array(exam.A))
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site_xpos[m.site("ee").id][[0, 2]], [0.7, 2.0], atol=1e-12)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_allclose(M[:2, :2], [[23, 3.36], [3.36, 4.08]], atol=5e-3)
    np.testing.assert_allclose(d.qfrc_bias[:2], [225.63, 32.96], atol=5e-3)


def test_F_q0_E11_has_the_minus_sign(exam):
    q0 = exam.ik(np.array(exam.A))
    np.testing.assert_allclose(exam.F(q0), [-4.2707, 1.0], atol=5e-5)
    assert exam.A_of(q0) @ exam.F(q0) == pytest.approx(0.0, abs=1e-12)
    printed = exam.F_as_printed(q0)
    np.testing.assert_allclose(printed, [4.27, 1.0], atol=5e-3)
    assert abs(exam.A_of(q0) @ printed) > 1.0  # not tangent to the constraint


def test_MF_E12_printed_bracket_is_not_M_times_F(exam):
    q0 = exam.ik(np.array(exam.A))
    c2, s2 = math.cos(q0[1]), math.sin(q0[1])
    L, dx, dy = exam.L, exam.dx, exam.dy
    adot_bracket = L * c2 / dx - L * s2 / dy
    printed = np.array([-(exam.m1 + exam.m2) * adot_bracket + exam.m2 * exam.d2 * c2 / dy,
                        -exam.m2 * exam.d2 * c2 * adot_bracket
                        + (exam.I2 + exam.m2 * exam.d2**2) / dy])
    correct = exam.inertia(q0) @ exam.F(q0)
    np.testing.assert_allclose(correct, [-94.8664, -10.2698], atol=5e-4)
    assert np.abs(printed - correct).max() > 30.0


def test_vdot_d_0_E13_is_not_the_path_acceleration(exam):
    plan = PathCubic(exam, 2.0)
    assert plan.vdot_d(0.0) == pytest.approx(0.4201, abs=5e-5)
    assert plan.sddot(0.0) == pytest.approx(1.5297, abs=5e-5)


def test_tau_0_E14_path_cubic_and_q2_cubic(exam):
    q0 = exam.ik(np.array(exam.A))
    zero = np.zeros(2)
    np.testing.assert_allclose(exam.tau(q0, zero, PathCubic(exam, 2.0).vdot_d(0.0)),
                               [185.78, 28.65], atol=5e-3)
    np.testing.assert_allclose(exam.tau(q0, zero, Q2Cubic(exam, 2.0).vdot_d(0.0)),
                               [189.80, 29.08], atol=5e-3)


def test_tau_0_E11_E13_printed_law_numbers(exam):
    """errata.md's reference numbers of the printed law (F as printed / F sign fixed)."""
    q0 = exam.ik(np.array(exam.A))
    M, g, sdd = exam.inertia(q0), exam.gravity(q0), PathCubic(exam, 2.0).sddot(0.0)
    np.testing.assert_allclose(M @ exam.F_as_printed(q0) * sdd + g, [381.03, 61.15], atol=5e-3)
    np.testing.assert_allclose(M @ exam.F(q0) * sdd + g, [80.51, 17.25], atol=5e-3)


def test_other_data_change_mujoco_and_analytic_alike():
    """A scenario's params reach both sides: M, g and F move with them."""
    _, m, an = free_pr(OTHER)
    _, _, exam = free_pr({})
    d = mujoco.MjData(m)
    q = np.array([0.3, 1.1])
    d.qpos[:2] = q
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_allclose(M[:2, :2], an.inertia(q), atol=ATOL)
    assert np.abs(an.inertia(q) - exam.inertia(q)).max() > 1.0
    assert np.abs(an.F(q) - exam.F(q)).max() > 0.1


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("law", [PathCubic, Q2Cubic])
def test_path_length_s_of_either_law_is_the_arc_length_of_P(params, law):
    _, _, an = free_pr(params)
    plan = law(an, 1.3)
    for t in np.linspace(0.0, 1.3, 14):
        s, sdot, sddot = plan.s(t)
        p = an.fk(an.q_on_line(plan.q2(t)[0]))
        assert np.linalg.norm(p - np.array(an.A)) == pytest.approx(s, abs=1e-12)
        if 0.02 < t < 1.28:
            assert sdot == pytest.approx(fd_t(lambda x: plan.s(x)[0], t), abs=1e-7)
            assert sddot == pytest.approx(fd_t(lambda x: plan.s(x)[1], t), abs=1e-7)
        assert plan.sddot(t) == sddot
    assert plan.s(1.3)[0] == pytest.approx(an.delta, abs=1e-12)


# --- Slips of the printed solution that errata.md does not list (T1, T2) -------------


def test_q0_T1_printed_formula_drops_a_factor_L():
    """Printed q0 = (y_A - sqrt(1 - (x_A/L)^2), arccos(x_A/L)) puts P at A only for L = 1.

    The inverse kinematics is q1 = y_A - L sin q2 = y_A - sqrt(L^2 - x_A^2).
    """
    for L, at_A in ((1.0, True), (1.3, False), (0.8, False)):
        robot = PRSegment.from_params(build("pr_segment", {"L": L}).params)
        xa, ya = robot.A
        printed = np.array([ya - math.sqrt(1.0 - (xa / L) ** 2), math.acos(xa / L)])
        miss = np.abs(robot.fk(printed) - np.asarray(robot.A)).max()
        assert (miss < 1e-12) == at_A
        assert np.abs(robot.fk(robot.ik(np.asarray(robot.A))) - np.asarray(robot.A)).max() < 1e-12


def test_FT_M_E_Adot_F_T2_printed_scalar_squares_the_Adot_bracket():
    """The printed F^T M E Adot F uses (L c2/dx - L s2/dy)^2 where F's bracket belongs.

    From the matrices: F^T M E (Adot F) = a qdot2 (F1 (m1 + m2) + F2 m2 d2 c2), with
    a = L c2/dx - L s2/dy and F1 = -(L c2/dy + L s2/dx): the printed first term is
    -(m1 + m2) a^2 qdot2 instead of -(m1 + m2) a (L c2/dy + L s2/dx) qdot2.
    """
    robot = PRSegment.from_params(build("pr_segment").params)
    dx, dy, L = robot.dx, robot.dy, robot.L
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(20):
        q = np.array([rng.uniform(-1, 1), rng.uniform(0.2, 1.4)])
        qdot = rng.normal(size=2)
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        F, M, E = robot.F(q), robot.inertia(q), robot.E
        exact = float(F @ M @ E) * float(robot.A_dot(q, qdot) @ F)
        a = L * c2 / dx - L * s2 / dy
        beta = L * c2 / dy + L * s2 / dx
        from_matrices = a * qdot[1] * (-(robot.m1 + robot.m2) * beta + robot.m2 * robot.d2 * c2 / dy)
        printed = (-(robot.m1 + robot.m2) * a**2 + robot.m2 * robot.d2 * c2 / dy * a) * qdot[1]
        assert exact == pytest.approx(from_matrices, rel=1e-12, abs=1e-12)
        worst = max(worst, abs(printed - exact))
    assert worst > 1.0  # [N m s^2 / rad ...] far from rounding: a different formula
