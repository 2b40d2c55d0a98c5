"""Helpers of exercise 1's laws that the closed loop reaches only one way.

ObstacleAvoidance.clearance() (the RPRVelocity environment's H_obs) has two forms: the
three rods unrolled, for the RPR's geoms in link order, and the loop over the rows of
``clearance_of`` for any other order; WeightedPseudoinverse.apply is J_M# v from the
update's rows. Each against the closed forms of sim.analytic at seeded random states.
The numpy references of (2) and (6) damp only with a damping given, and only strictly
below sigma_min.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from mujoco import batch as mjbatch

from controllers.min_energy_velocity import min_energy_velocity
from controllers.obstacle_avoidance import (
    BatchedObstacleAvoidance,
    ObstacleAvoidance,
    obstacle_avoidance,
)
from controllers.weighted_pseudoinverse import (
    BatchedWeightedPseudoinverse,
    WeightedPseudoinverse,
    weighted_pseudoinverse,
)
from sim.analytic import clearance as cl
from sim.analytic import rpr
from sim.model import build
from sim.robots.rpr import LINK_GEOMS


def _states(robot, seed: int, n: int = 12):
    rng = np.random.default_rng(seed)
    m = robot.model
    for _ in range(n):
        q = rng.uniform([-math.pi, 0.02, -math.pi], [math.pi, robot.params.l2 - 0.02, math.pi])
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        yield q, d, rng.uniform(-1, 1, 2)


@pytest.mark.parametrize("geoms", [LINK_GEOMS, LINK_GEOMS[::-1], LINK_GEOMS[1:] + LINK_GEOMS[:1]])
def test_clearance_is_H_obs_in_either_form(geoms):
    robot = build("rpr")
    m = robot.model
    for q, d, center in _states(robot, 31):
        law = ObstacleAvoidance(m, pdot_d=(0.1, 0.0), center=center, radius=0.05, alpha=1.0,
                                link_geoms=geoms)
        assert law._unrolled == (geoms == LINK_GEOMS)
        law.reset(m, d)
        want = cl.rpr_clearance(robot.params, q, center, 0.05).value
        assert law.clearance() == pytest.approx(want, abs=1e-9)
        assert law.clearance() == law.clearance_of(d)[0]


def test_apply_is_the_weighted_pseudoinverse_times_v():
    robot = build("rpr")
    m = robot.model
    w = WeightedPseudoinverse(m, sigma_min=0.0, damping=0.0)
    rng = np.random.default_rng(41)
    for q, d, _ in _states(robot, 41, 10):
        w.update(m, d)
        v = rng.normal(0, 1, 2)
        J, M = rpr.jacobian(robot.params, q), rpr.mass_matrix(robot.params, q)
        want = np.linalg.solve(M, J.T) @ np.linalg.solve(J @ np.linalg.solve(M, J.T), v)
        np.testing.assert_allclose(w.apply(float(v[0]), float(v[1])), want, rtol=0, atol=1e-9)
        np.testing.assert_allclose(w.apply(float(v[0]), float(v[1])), w.matrix() @ v,
                                   rtol=0, atol=1e-12)


def test_the_numpy_references_damp_only_with_a_damping_and_strictly_below_sigma_min():
    robot = build("rpr")
    rng = np.random.default_rng(43)
    for q, _, v in _states(robot, 43, 6):
        J, M = rpr.jacobian(robot.params, q), rpr.mass_matrix(robot.params, q)
        X = np.linalg.solve(M, J.T)
        exact = X @ np.linalg.inv(J @ X)  # J_M#, undamped
        grad = rng.normal(0, 1, 3)
        assert weighted_pseudoinverse(M, J)[1] is False
        # Every state is below sigma_min = 1e6: flagged, but no damping is added by default.
        JM, damped = weighted_pseudoinverse(M, J, sigma_min=1e6)
        assert damped is True
        np.testing.assert_allclose(JM, exact, rtol=0, atol=1e-12)
        np.testing.assert_allclose(min_energy_velocity(M, J, v, sigma_min=1e6), exact @ v,
                                   rtol=0, atol=1e-12)
        want = exact @ v + 0.7 * (np.eye(3) - exact @ J) @ grad
        np.testing.assert_allclose(obstacle_avoidance(M, J, v, grad, alpha=0.7, sigma_min=1e6),
                                   want, rtol=0, atol=1e-12)
        # Given a damping, it is added on the diagonal of J M^-1 J^T.
        JM, _ = weighted_pseudoinverse(M, J, sigma_min=1e6, damping=0.25)
        np.testing.assert_allclose(JM, X @ np.linalg.inv(J @ X + 0.25 * np.eye(2)),
                                   rtol=0, atol=1e-12)
        # At sigma_min equal to the smallest singular value (the same bits), no damping.
        sigma = np.linalg.svd(J @ X, compute_uv=False).min()
        assert weighted_pseudoinverse(M, J, sigma_min=sigma, damping=0.25)[1] is False
        assert weighted_pseudoinverse(M, J, sigma_min=np.nextafter(sigma, 1.0),
                                      damping=0.25)[1] is True


def _nearest_rods(m, d, geoms, center, radius):
    """clearance_of's tuple from the capsules' axes in plain numpy: (H, link, a, gap, b).

    The rods in the model's geom order, as the law reads them: of two at the same
    distance (a joint shared by two links), the first is the nearest.
    """
    ids = [m.geom(name).id for name in geoms]
    order = sorted(range(len(ids)), key=ids.__getitem__)
    dist, points = [], []
    for g in sorted(ids):
        p, z, h = d.geom_xpos[g, :2], d.geom_xmat[g].reshape(3, 3)[:2, 2], m.geom_size[g, 1]
        a = p + np.clip((center - p) @ z, -h, h) * z
        dist.append(np.linalg.norm(a - center))
        points.append(a)
    first, second = np.argsort(dist, kind="stable")[:2]
    return (dist[first] - radius, order[first], *points[first], dist[second] - dist[first],
            *points[second])


@pytest.mark.parametrize("geoms", [LINK_GEOMS, LINK_GEOMS[::-1], LINK_GEOMS[1:] + LINK_GEOMS[:1],
                                   (LINK_GEOMS[0], LINK_GEOMS[2])])
def test_clearance_of_is_the_nearest_rod_and_the_gap_to_the_next(geoms):
    # The last case leaves link2_geom out: its row of the slice is no rod and is skipped.
    robot = build("rpr")
    m = robot.model
    for _, d, center in _states(robot, 37, 16):
        law = ObstacleAvoidance(m, pdot_d=(0.1, 0.0), center=center, radius=0.05, alpha=1.0,
                                link_geoms=geoms)
        law.reset(m, d)
        got = law.clearance_of(d)
        want = _nearest_rods(m, d, geoms, center, 0.05)
        assert got[1] == want[1]
        np.testing.assert_allclose(np.delete(got, 1), np.delete(want, 1), rtol=0, atol=1e-12)


@pytest.mark.parametrize("geoms", [LINK_GEOMS, LINK_GEOMS[::-1], (LINK_GEOMS[0], LINK_GEOMS[2])])
def test_the_batched_law_is_the_one_episode_law_for_rods_in_any_rows(geoms):
    # link1_geom and link3_geom alone are not consecutive geoms: the batched law gathers
    # their rows each step instead of reading them through a view made once.
    robot = build("rpr")
    m = robot.model
    states = list(_states(robot, 53, 8))
    first, second = states[:4], states[4:]
    laws = [ObstacleAvoidance(m, pdot_d=(0.1, -0.05), center=c, radius=0.05, alpha=0.8,
                              link_geoms=geoms) for _, _, c in first]
    b = mjbatch.Batch(m, nsim=len(laws), nthread=1, persistent=True)
    b.bind("qpos")[:] = [q for q, _, _ in first]
    b.forward()
    batched = BatchedObstacleAvoidance(m, b, laws, [m] * len(laws))
    assert isinstance(batched._rows, slice) == (len(geoms) == 3)
    batched.reset()
    datas = [b.get_data(e) for e in range(len(laws))]
    for e, law in enumerate(laws):
        law.reset(m, datas[e])
    # A second state far from the first: the closest point jumps, central differences.
    for step, states_now in enumerate((first, second)):
        if step:
            b.bind("qpos")[:] = [q for q, _, _ in states_now]
            b.forward()
            datas = [b.get_data(e) for e in range(len(laws))]
        qdot_r = batched().T.copy()
        for e, law in enumerate(laws):
            np.testing.assert_allclose(qdot_r[e], law(m, datas[e]), rtol=0, atol=1e-12)
            assert (batched.H[e], batched.link[e], batched.used_fd[e]) == (
                pytest.approx(law.H, abs=1e-12), law.link, law.used_fd)
            np.testing.assert_allclose(batched.closest[e], law.closest, rtol=0, atol=1e-12)
            np.testing.assert_allclose(batched.grad[e], law.grad, rtol=0, atol=1e-12)
        assert (batched.used_fd == bool(step)).all()


def _with_sites_on_links():
    """The RPR with sites "low" on link1 and "mid" on link2: Jacobians over 1 and 2 dofs."""
    robot = build("rpr")
    spec = robot.definition.spec(robot.params)
    spec.body("link1").add_site(name="low", pos=[0.1, 0.0, 0.0])
    spec.body("link2").add_site(name="mid", pos=[0.1, 0.0, 0.0])
    return spec.compile()


@pytest.mark.parametrize("site", ["ee", "mid", "low"])
def test_the_batched_weighted_pseudoinverse_damps_as_the_one_episode_form(site):
    # Half of the episodes below a sigma_min above every state's smallest singular value
    # (damped), half with sigma_min 0; each damping its own. "ee" is on the payload, a
    # body without dofs (its parent's chain, all three dofs); "mid" has two, "low" one.
    robot = build("rpr")
    m = robot.model if site == "ee" else _with_sites_on_links()
    states = [q for q, _, _ in _states(robot, 59, 6)]
    # With one dof J M^-1 J^T is singular: every episode of "low" is damped.
    sigma = np.array([10.0, 0.0, 10.0, 0.0, 10.0, 0.0]) if site != "low" else np.full(6, 10.0)
    damping = np.array([1e-2, 1e-2, 0.3, 0.3, 2.0, 2.0])
    b = mjbatch.Batch(m, nsim=len(states), nthread=1, persistent=True)
    b.bind("qpos")[:] = states
    b.forward()
    batched = BatchedWeightedPseudoinverse(m, b, m.site(site).id, sigma_min=sigma, damping=damping)
    batched.update()
    assert list(batched.damped) == list(sigma > 0)
    for e in range(len(states)):
        one = WeightedPseudoinverse(m, site, sigma_min=sigma[e], damping=damping[e])
        one.update(m, b.get_data(e))
        assert batched.damped[e] == one.damped
        np.testing.assert_allclose(batched.J[e], one.J, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batched.X[e], one.X.T, rtol=0, atol=1e-12)
        inv = batched.inv[e]
        JM = batched.X[e] @ np.array([[inv[0], inv[1]], [inv[1], inv[2]]])
        np.testing.assert_allclose(JM, one.matrix(), rtol=0, atol=1e-10)
