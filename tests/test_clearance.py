"""Clearance H_obs (7), its gradient (8) (E3), the exam's values (E4), MuJoCo's side."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from controllers.obstacle_avoidance import ObstacleAvoidance
from sim.analytic import clearance as cl
from sim.analytic import rpr
from sim.exercises.ex1.exercise import Obstacle
from sim.model import build
from sim.params import RPRParams

QBAR = np.array([math.pi / 4, 0.25, -math.pi / 4])
P = RPRParams()
P_OBS_EXACT = np.array([0.1 + P.l1 * math.sqrt(2), -0.1])
P_OBS_ROUNDED = np.array([0.736, -0.1])
R = 0.05


def random_cases(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform([-math.pi, 0.0, -math.pi], [math.pi, P.l2, math.pi])
        center = rng.uniform(-1.0, 1.0, size=2)
        radius = rng.uniform(0.02, 0.2)
        yield q, center, radius


def brute_force(q, center, radius, samples=20001):
    u = np.linspace(0.0, 1.0, samples)[:, None]
    best = math.inf
    for s0, s1 in rpr.link_segments(P, q):
        pts = s0 + u * (s1 - s0)
        best = min(best, float(np.linalg.norm(pts - center, axis=1).min()))
    return best - radius


def test_H_obs_matches_brute_force_sampling():
    for q, center, radius in random_cases(10, 50):
        c = cl.rpr_clearance(P, q, center, radius)
        # Sampling resolution: the longest rod / 20000 = 3.5e-5 m.
        assert c.value <= brute_force(q, center, radius) + 1e-12
        assert brute_force(q, center, radius) - c.value < 4e-5


def test_closest_pair_is_consistent():
    for q, center, radius in random_cases(11, 50):
        c = cl.rpr_clearance(P, q, center, radius)
        s0, s1 = rpr.link_segments(P, q)[c.link]
        np.testing.assert_allclose(c.a, s0 + c.u * (s1 - s0), atol=1e-15)
        assert abs(np.linalg.norm(c.b - center) - radius) < 1e-12
        if c.value > 0:
            assert abs(np.linalg.norm(c.a - c.b) - c.value) < 1e-12
        assert c.feature == ("start" if c.u == 0 else "end" if c.u == 1 else "interior")


def test_gradient_matches_central_differences_away_from_switches():
    h = 1e-6
    tested = 0
    for q, center, radius in random_cases(12, 200):
        c = cl.rpr_clearance(P, q, center, radius)
        if c.gap < 1e-2 or c.value + radius < 1e-2:
            continue
        grad, _, used_fd = cl.rpr_gradient(P, q, center, radius)
        assert not used_fd
        fd = cl.gradient_fd(lambda x, c=center, r=radius: cl.rpr_clearance(P, x, c, r).value, q, h)
        np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-6)
        tested += 1
    assert tested > 100


def test_grad_E3_printed_half_factor_fails_central_differences():
    grad, _, _ = cl.rpr_gradient(P, QBAR, P_OBS_EXACT, R)
    fd = cl.gradient_fd(lambda x: cl.rpr_clearance(P, x, P_OBS_EXACT, R).value, QBAR, 1e-6)
    np.testing.assert_allclose(grad, fd, atol=1e-8)
    assert np.abs(0.5 * grad - fd).max() > 0.2  # eq. (8) as printed, with its 1/2


def test_qbar_closest_point_is_A_lower_end_of_link_2():
    c = cl.rpr_clearance(P, QBAR, P_OBS_EXACT, R)
    assert (c.link, c.feature) == (1, "start")
    np.testing.assert_allclose(c.a, rpr.link_points(P, QBAR)[2], atol=1e-15)
    np.testing.assert_allclose(c.a, [0.6364, 0.0], atol=5e-5)  # printed a(q-bar)


def test_H_obs_b_grad_qbar_E4_exact_P_obs():
    grad, c, _ = cl.rpr_gradient(P, QBAR, P_OBS_EXACT, R)
    assert round(c.value, 5) == 0.09142
    np.testing.assert_allclose(c.b, [0.70104, -0.06464], atol=5e-6)
    np.testing.assert_allclose(grad, [0.4500, 1.0, 0.0], atol=5e-5)


def test_H_obs_b_grad_qbar_E4_printed_digits_come_from_rounded_P_obs():
    grad, c, _ = cl.rpr_gradient(P, QBAR, P_OBS_ROUNDED, R)
    assert round(c.value, 4) == 0.0911  # printed H_obs
    np.testing.assert_allclose(c.b, [0.7007, -0.0646], atol=5e-5)  # printed b
    np.testing.assert_allclose(grad, [0.4509, 1.0, 0.0], atol=5e-5)  # printed grad
    exact = cl.rpr_clearance(P, QBAR, P_OBS_EXACT, R)
    assert abs(exact.value - 0.0911) > 2e-4  # the exact P_obs does not give the print


def test_switch_uses_finite_differences_and_stays_bounded():
    # Link 3 folded back parallel to link 1, 0.6 m above it; the centre halfway between,
    # 0.35 m from link 2: links 1 and 3 tie at points 0.6 m apart.
    q = np.array([0.0, 0.6, math.pi])
    center = np.array([0.1, 0.3])
    c = cl.rpr_clearance(P, q, center, R)
    assert c.gap < 1e-12 and abs(c.separation - 0.6) < 1e-12
    grad, _, used_fd = cl.rpr_gradient(P, q, center, R)
    assert used_fd
    lipschitz = max(np.abs(rpr.point_jacobian(P, q, k, u)).sum(axis=0).max()
                    for k in range(3) for u in (0.0, 1.0))
    assert np.all(np.isfinite(grad)) and np.abs(grad).max() <= lipschitz
    # And a jump of the closest point since the previous evaluation is a switch too.
    _, c0, _ = cl.rpr_gradient(P, QBAR, P_OBS_EXACT, R)
    _, _, used = cl.rpr_gradient(P, QBAR, P_OBS_EXACT, R, previous_a=c0.a + [0.0, 0.01])
    assert used
    _, _, used = cl.rpr_gradient(P, QBAR, P_OBS_EXACT, R, previous_a=c0.a + [0.0, 1e-4])
    assert not used


def test_links_meeting_at_the_closest_point_are_no_switch():
    # Obstacle beyond joint 3 on the bisector of links 2 and 3: both closest at Q3.
    q = np.array([0.3, 0.4, -1.0])
    segs = rpr.link_segments(P, q)
    q3pt = segs[2, 0]
    u2 = (segs[1, 0] - segs[1, 1]) / np.linalg.norm(segs[1, 0] - segs[1, 1])  # Q3 -> A
    u3 = (segs[2, 1] - segs[2, 0]) / np.linalg.norm(segs[2, 1] - segs[2, 0])  # Q3 -> P
    center = q3pt - 0.2 * (u2 + u3) / np.linalg.norm(u2 + u3)
    c = cl.rpr_clearance(P, q, center, R)
    assert c.gap < 1e-12 and c.separation < 1e-12
    grad, _, used_fd = cl.rpr_gradient(P, q, center, R)
    assert not used_fd
    fd = cl.gradient_fd(lambda x: cl.rpr_clearance(P, x, center, R).value, q, 1e-7)
    np.testing.assert_allclose(grad, fd, atol=1e-6)


def test_mujoco_capsules_are_the_analytic_segments():
    robot = build("rpr", P, obstacle=Obstacle(center=(0.5, 0.5), radius=R))
    m = robot.model
    d = mujoco.MjData(m)
    geoms = [m.geom(f"link{i}_geom").id for i in (1, 2, 3)]
    for q, _, _ in random_cases(13, 20):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for k, g in enumerate(geoms):
            # A fromto capsule's local z axis points from "to" to "from".
            half = m.geom_size[g, 1] * d.geom_xmat[g].reshape(3, 3)[:2, 2]
            seg = rpr.link_segments(P, q)[k]
            np.testing.assert_allclose(d.geom_xpos[g, :2] + half, seg[0], atol=1e-12)
            np.testing.assert_allclose(d.geom_xpos[g, :2] - half, seg[1], atol=1e-12)


def _law_at(q, center, radius):
    """Law [ii] reset and called once at q; returns (law, model, data)."""
    robot = build("rpr", P, obstacle=Obstacle(center=tuple(center), radius=radius))
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    law = ObstacleAvoidance(m, pdot_d=(0.1, 0.0), center=center, radius=radius, alpha=1.0)
    law.reset(m, d)
    law(m, d)
    return law, m, d


def test_controller_clearance_and_gradient_match_analytic():
    # The fast path on MuJoCo's geometry vs the numpy closed forms, to 1e-9.
    checked = 0
    for q, center, radius in random_cases(14, 60):
        law, _, _ = _law_at(q, center, radius)
        grad, c, used_fd = cl.rpr_gradient(P, q, center, radius)
        assert abs(law.H - c.value) < 1e-9
        if c.gap > 1e-9:  # at a tie the two sides may name either link
            assert law.link == c.link
        np.testing.assert_allclose(law.closest, c.a, atol=1e-9)
        assert law.used_fd == used_fd
        np.testing.assert_allclose(law.grad, grad, rtol=0, atol=1e-9 if not used_fd else 1e-6)
        checked += 1
    assert checked == 60


def test_controller_switches_to_finite_differences_at_a_tie_and_after_a_jump():
    # Footnote 2 in the law itself: links 1 and 3 tie (the configuration of
    # test_switch_uses_finite_differences_and_stays_bounded). Eq. (8) of either link alone
    # is not the gradient there; the law must take central differences of H_obs.
    q = np.array([0.0, 0.6, math.pi])
    center, radius = (0.1, 0.3), R
    law, m, d = _law_at(q, center, radius)
    fd, _, used = cl.rpr_gradient(P, q, np.array(center), radius)
    assert used and law.used_fd and law.n_fd == 1
    np.testing.assert_allclose(law.grad, fd, rtol=0, atol=1e-6)
    one_link = [cl.gradient(rpr.point_jacobian(P, q, k, 0.5), cl.rpr_clearance(
        P, q, np.array(center), radius).a, np.array(center)) for k in (0, 2)]
    assert all(np.abs(g - fd).max() > 0.1 for g in one_link)
    # A jump of the closest point between two calls (the state moved 0.2 rad) is one too.
    d.qpos[:] = QBAR
    mujoco.mj_forward(m, d)
    law(m, d)
    d.qpos[0] += 0.2
    mujoco.mj_forward(m, d)
    law(m, d)
    assert law.used_fd
