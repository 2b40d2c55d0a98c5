"""The 3R arm's closed forms (sim.analytic.planar3r) against MuJoCo and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.analytic import planar3r as a
from sim.model import build, full_mass_matrix
from sim.params import Planar3RParams
from tests.conftest import forward

N_STATES = 60
ATOL = 1e-9

PARAM_SETS = [
    Planar3RParams(),
    Planar3RParams(l=(0.9, 0.25, 0.6), m=(1.5, 7.0, 0.8), g0=3.7),
]


def _states(seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(N_STATES):
        yield rng.uniform(-np.pi, np.pi, 3), rng.uniform(-3.0, 3.0, 3)


@pytest.fixture(params=range(len(PARAM_SETS)), ids=["exam_defaults", "other_params"])
def robot(request):
    return build("planar3r", PARAM_SETS[request.param])


def _xz(v: np.ndarray) -> np.ndarray:
    """The x-z components of a world vector (3,) or of a Jacobian's rows (3, n)."""
    return v[[0, 2]]


def test_fk_joints_and_ee_match_mujoco(robot):
    p = robot.params
    for q, qdot in _states(1):
        m, d = forward(robot, q, qdot)
        joints = a.joint_positions(p, q)
        for i, name in enumerate(("link1", "link2", "link3")):
            np.testing.assert_allclose(joints[i], _xz(d.body(name).xpos), rtol=0, atol=ATOL)
        np.testing.assert_allclose(a.fk(p, q), _xz(d.site("ee").xpos), rtol=0, atol=ATOL)
        # The arm stays in the x-z plane.
        assert abs(d.site("ee").xpos[1]) < ATOL


def test_com_positions_match_mujoco(robot):
    p = robot.params
    for q, qdot in _states(2):
        m, d = forward(robot, q, qdot)
        coms = a.com_positions(p, q)
        for i, name in enumerate(("link1", "link2", "link3")):
            np.testing.assert_allclose(coms[i], _xz(d.body(name).xipos), rtol=0, atol=ATOL)


def test_jacobian_matches_mj_jacsite(robot):
    p = robot.params
    jacp = np.zeros((3, 3))
    jacr = np.zeros((3, 3))
    for q, qdot in _states(3):
        m, d = forward(robot, q, qdot)
        mujoco.mj_jacSite(m, d, jacp, jacr, m.site("ee").id)
        np.testing.assert_allclose(a.jacobian(p, q), _xz(jacp), rtol=0, atol=ATOL)
        np.testing.assert_allclose(jacp[1], 0.0, rtol=0, atol=ATOL)


def test_jacobian_matches_central_differences(robot):
    p = robot.params
    eps = 1e-6
    for q, _ in _states(4):
        fd = np.empty((2, 3))
        for j in range(3):
            dq = np.zeros(3)
            dq[j] = eps
            fd[:, j] = (a.fk(p, q + dq) - a.fk(p, q - dq)) / (2 * eps)
        # Central differences are exact to O(eps^2) + rounding ~1e-10 here.
        np.testing.assert_allclose(a.jacobian(p, q), fd, rtol=0, atol=1e-8)


def test_inertia_matches_mj_fullM(robot):
    p = robot.params
    for q, qdot in _states(5):
        m, d = forward(robot, q, qdot)
        M = a.inertia(p, q)
        np.testing.assert_allclose(M, full_mass_matrix(m, d), rtol=0, atol=ATOL)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_inertia_derivatives_match_central_differences(robot):
    p = robot.params
    eps = 1e-6
    for q, _ in _states(6):
        dM = a.inertia_derivatives(p, q)
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = eps
            fd = (a.inertia(p, q + dq) - a.inertia(p, q - dq)) / (2 * eps)
            np.testing.assert_allclose(dM[k], fd, rtol=0, atol=1e-8)


def test_gravity_matches_mj_rne_at_zero_velocity(robot):
    p = robot.params
    out = np.zeros(3)
    for q, _ in _states(7):
        m, d = forward(robot, q, np.zeros(3))
        mujoco.mj_rne(m, d, 0, out)
        np.testing.assert_allclose(a.gravity(p, q), out, rtol=0, atol=ATOL)


def test_gravity_is_gradient_of_potential(robot):
    p = robot.params
    eps = 1e-6
    for q, _ in _states(8):
        fd = np.array([(a.potential_energy(p, q + e) - a.potential_energy(p, q - e)) / (2 * eps)
                       for e in np.eye(3) * eps])
        np.testing.assert_allclose(a.gravity(p, q), fd, rtol=0, atol=1e-7)


def test_coriolis_matches_bias_minus_gravity(robot):
    p = robot.params
    g = np.zeros(3)
    for q, qdot in _states(9):
        m, d = forward(robot, q, qdot)
        d0 = mujoco.MjData(m)
        d0.qpos[:] = q
        mujoco.mj_forward(m, d0)
        mujoco.mj_rne(m, d0, 0, g)
        c_mujoco = d.qfrc_bias - g
        np.testing.assert_allclose(a.coriolis(p, q, qdot), c_mujoco, rtol=0, atol=ATOL)
        np.testing.assert_allclose(a.coriolis(p, q, qdot) + a.gravity(p, q), d.qfrc_bias,
                                   rtol=0, atol=ATOL)


def test_coriolis_satisfies_energy_identity(robot):
    """qdot^T (Mdot - 2C) qdot = 0, i.e. qdot^T c = qdot^T Mdot qdot / 2."""
    p = robot.params
    for q, qdot in _states(10):
        Mdot = np.einsum("kij,k->ij", a.inertia_derivatives(p, q), qdot)
        np.testing.assert_allclose(qdot @ a.coriolis(p, q, qdot), 0.5 * qdot @ Mdot @ qdot,
                                   rtol=0, atol=ATOL)


def test_coriolis_quadratic_and_zero_at_rest(robot):
    p = robot.params
    for q, qdot in _states(11):
        np.testing.assert_allclose(a.coriolis(p, q, np.zeros(3)), 0.0, rtol=0, atol=0)
        np.testing.assert_allclose(a.coriolis(p, q, 2 * qdot), 4 * a.coriolis(p, q, qdot),
                                   rtol=1e-12, atol=1e-12)


def test_changing_a_length_changes_both_models_alike():
    base = build("planar3r")
    longer = build("planar3r", {"l": [0.7, 0.4, 0.3], "m": [4.0, 3.0, 5.0]})
    q = np.array([0.3, -0.7, 1.1])
    Ms = []
    for robot in (base, longer):
        m, d = forward(robot, q, np.zeros(3))
        np.testing.assert_allclose(a.inertia(robot.params, q), full_mass_matrix(m, d),
                                   rtol=0, atol=ATOL)
        Ms.append(full_mass_matrix(m, d))
    assert np.abs(Ms[0] - Ms[1]).max() > 0.1


def test_kinetic_energy_matches_mujoco(robot):
    p = robot.params
    for q, qdot in _states(12):
        m, d = forward(robot, q, qdot)
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        assert a.kinetic_energy(p, q, qdot) == pytest.approx(d.energy[1], abs=ATOL)
