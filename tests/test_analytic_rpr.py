"""The RPR closed forms (sim.analytic.rpr) against MuJoCo, finite differences and the exam."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.analytic import rpr
from sim.model import build, full_mass_matrix
from sim.params import RPRParams
from tests.conftest import forward

QBAR = np.array([math.pi / 4, 0.25, -math.pi / 4])
N_STATES = 60


def random_states(seed: int, p: RPRParams, n: int = N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform([-math.pi, 0.0, -math.pi], [math.pi, p.l2, math.pi])
        qdot = rng.normal(scale=2.0, size=3)
        yield q, qdot


PARAM_SETS = [
    RPRParams(),
    RPRParams(l1=0.6, l2=0.5, l3=0.25, m1=3.0, m2=7.0, m3=1.5, mp=0.5, Ip=0.02),
    RPRParams(mp=0.0, Ip=0.0),
]


@pytest.mark.parametrize("p", PARAM_SETS, ids=["exam", "other", "no_payload"])
def test_fk_J_M_c_g_match_mujoco_at_random_states(p):
    robot = build("rpr", p)
    ee = robot.model.site("ee").id
    for q, qdot in random_states(1, p):
        m, d = forward(robot, q, qdot)
        np.testing.assert_allclose(rpr.fk(p, q), d.site_xpos[ee, :2], rtol=0, atol=1e-12)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, None, ee)
        np.testing.assert_allclose(rpr.jacobian(p, q), jacp[:2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(rpr.mass_matrix(p, q), full_mass_matrix(m, d), rtol=0,
                                   atol=1e-9)
        # g from mj_rne at zero velocity, c = qfrc_bias - g.
        d0 = mujoco.MjData(m)
        d0.qpos[:] = q
        mujoco.mj_forward(m, d0)
        g = np.zeros(m.nv)
        mujoco.mj_rne(m, d0, 0, g)
        np.testing.assert_allclose(rpr.gravity(p, q), g, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rpr.coriolis(p, q, qdot), d.qfrc_bias - g, rtol=0, atol=1e-9)


def test_kinetic_energy_matches_mujoco():
    # T = 1/2 q'^T M q', the cost of eq. (2), against MuJoCo's own kinetic energy.
    p = PARAM_SETS[1]
    robot = build("rpr", p)
    for q, qdot in random_states(2, p, 12):
        m, d = forward(robot, q, qdot)
        mujoco.mj_energyVel(m, d)
        assert rpr.kinetic_energy(p, q, qdot) == pytest.approx(d.energy[1], rel=1e-12, abs=1e-12)


def test_jacobian_matches_central_differences():
    p = RPRParams()
    h = 1e-6
    for q, _ in random_states(2, p):
        fd = np.column_stack([(rpr.fk(p, q + h * e) - rpr.fk(p, q - h * e)) / (2 * h)
                              for e in np.eye(3)])
        np.testing.assert_allclose(rpr.jacobian(p, q), fd, rtol=0, atol=1e-9)


def test_mass_matrix_derivatives_match_central_differences():
    p = RPRParams()
    h = 1e-6
    for q, _ in random_states(3, p, n=20):
        fd = np.stack([(rpr.mass_matrix(p, q + h * e) - rpr.mass_matrix(p, q - h * e)) / (2 * h)
                       for e in np.eye(3)], axis=-1)
        np.testing.assert_allclose(rpr.mass_matrix_derivatives(p, q), fd, rtol=0, atol=1e-7)


def test_coriolis_satisfies_passivity():
    # qdot^T (Mdot - 2 C) qdot = 0 with c = C qdot: the Christoffel form is energy consistent.
    p = RPRParams()
    for q, qdot in random_states(4, p, n=20):
        mdot = rpr.mass_matrix_derivatives(p, q) @ qdot
        assert abs(qdot @ mdot @ qdot - 2 * qdot @ rpr.coriolis(p, q, qdot)) < 1e-10


def test_link_points_and_point_jacobians_match_mujoco():
    p = RPRParams()
    robot = build("rpr", p)
    for q, _ in random_states(5, p, n=20):
        m, d = forward(robot, q, np.zeros(3))
        pts = rpr.link_points(p, q)
        np.testing.assert_allclose(pts[1], d.xpos[m.body("link2").id, :2]
                                   - q[1] * np.array([-math.sin(q[0]), math.cos(q[0])]),
                                   atol=1e-12)
        np.testing.assert_allclose(pts[3], d.xpos[m.body("link3").id, :2], atol=1e-12)
        for link, body in enumerate(("link1", "link2", "link3")):
            for u in (0.0, 0.3, 1.0):
                s = rpr.link_segments(p, q)[link]
                a = s[0] + u * (s[1] - s[0])
                jacp = np.zeros((3, m.nv))
                mujoco.mj_jac(m, d, jacp, None, np.array([a[0], a[1], 0.0]), m.body(body).id)
                np.testing.assert_allclose(rpr.point_jacobian(p, q, link, u), jacp[:2],
                                           rtol=0, atol=1e-12)


def test_link_points_batch_equals_single():
    p = RPRParams()
    qs = np.array([q for q, _ in random_states(6, p, n=10)])
    batch = rpr.link_points(p, qs)
    for k, q in enumerate(qs):
        np.testing.assert_array_equal(batch[k], rpr.link_points(p, q))


# --- the printed numbers -----------------------------------------------------------------


def test_J_qbar_printed_E1():
    # Printed J(q-bar) = [[-0.495, -0.7071, 0], [0.4914, 0.7071, 0.35]]; its -0.7071 is -s1.
    J = rpr.jacobian(RPRParams(), QBAR)
    printed = np.array([[-0.495, -0.7071, 0.0], [0.4914, 0.7071, 0.35]])
    half_digit = np.array([[5e-4, 5e-5, 5e-5], [5e-5, 5e-5, 5e-3]])
    assert (np.abs(J - printed) <= half_digit).all()


def test_J_entry_E1_printed_minus_s2_is_wrong():
    # Eq. (3) prints J[0, 1] = -s2; finite differences and the printed number say -s1.
    p = RPRParams()
    h = 1e-6
    e2 = np.array([0.0, 1.0, 0.0])
    fd = (rpr.fk(p, QBAR + h * e2) - rpr.fk(p, QBAR - h * e2)) / (2 * h)
    assert abs(fd[0] - (-math.sin(QBAR[0]))) < 1e-9
    assert abs(fd[0] - (-math.sin(QBAR[1]))) > 0.4


def test_M_qbar_printed():
    M = rpr.mass_matrix(RPRParams(), QBAR)
    printed = np.array([[5.6126, 8.1899, 0.6163], [8.1899, 16.0, 0.9899],
                        [0.6163, 0.9899, 0.4183]])
    np.testing.assert_allclose(M, printed, rtol=0, atol=5e-5)


def test_M13_E2_printed_velocity_cross_term_disagrees_with_mujoco():
    # ||v_p||^2 as printed has 2 l3 (l3 + l2 c3 + q3 s3) q1' q3'; MuJoCo (and eq. (4)'s m13)
    # have 2 l3 (l3 + l1 c3 + q2 s3).
    p = RPRParams()
    robot = build("rpr", p)
    for q, _ in random_states(7, p, n=10):
        m, d = forward(robot, q, np.zeros(3))
        m13 = full_mass_matrix(m, d)[0, 2]
        _, q2, q3 = q
        links = p.m3 * p.l3**2 / 3 + p.m3 * p.l3 / 2 * (p.l1 * math.cos(q3) + q2 * math.sin(q3))
        correct = links + p.Ip + p.mp * p.l3 * (p.l3 + p.l1 * math.cos(q3) + q2 * math.sin(q3))
        printed = links + p.Ip + p.mp * p.l3 * (p.l3 + p.l2 * math.cos(q3) + q3 * math.sin(q3))
        assert abs(m13 - correct) < 1e-9
        assert abs(rpr.mass_matrix(p, q)[0, 2] - correct) < 1e-12
        assert abs(m13 - printed) > 1e-3


@pytest.mark.parametrize("override", [{"l1": 0.6}, {"m3": 7.0}])
def test_changing_l1_or_m3_changes_mujoco_M_and_analytic_M_alike(override):
    base, changed = RPRParams(), RPRParams(**override)
    rb, rc = build("rpr", base), build("rpr", changed)
    for q, _ in random_states(8, base, n=10):
        Mb = full_mass_matrix(*forward(rb, q, np.zeros(3)))
        Mc = full_mass_matrix(*forward(rc, q, np.zeros(3)))
        assert np.abs(Mc - Mb).max() > 1e-2
        np.testing.assert_allclose(Mc, rpr.mass_matrix(changed, q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(Mc - Mb, rpr.mass_matrix(changed, q)
                                   - rpr.mass_matrix(base, q), rtol=0, atol=1e-9)
