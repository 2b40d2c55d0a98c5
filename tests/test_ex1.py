"""Exercise 1: the laws (2) and (6) in closed loop on MuJoCo, their scenarios and checks."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
import yaml

from controllers.min_energy_velocity import MinEnergyVelocity, min_energy_velocity
from controllers.obstacle_avoidance import (
    ObstacleAvoidance,
    clearance_gradient_reference,
    obstacle_avoidance,
)
from controllers.weighted_pseudoinverse import WeightedPseudoinverse, weighted_pseudoinverse
from sim import runner
from sim.actuation import VelocityLoop, velocity_loop_torque
from sim.analytic import clearance as cl
from sim.analytic import min_energy, rpr
from sim.errors import ScenarioError
from sim.exercises.ex1.exercise import Obstacle
from sim.model import build, full_mass_matrix
from sim.params import RPRParams
from sim.scenario import load, parse
from tests.conftest import SCENARIOS

QBAR = [math.pi / 4, 0.25, -math.pi / 4]
P_OBS = (0.1 + 0.45 * math.sqrt(2), -0.1)
PRINTED_5 = np.array([-2.1371, 0.0818, -0.0217])
PRINTED_9 = np.array([-3.6742, 1.1577, -0.0373])
PRINTED_JM = np.array([[-2.0329, 0.1042], [0.0088, -0.0729], [2.8365, 2.8582]])


def scenario(**over):
    """The ex1_ii scenario as a dict, with overrides (one level deep)."""
    data = yaml.safe_load((SCENARIOS / "ex1_ii.yaml").read_text())
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    return data


def run(data):
    return runner.run(parse(data, source="test.yaml"))


def check(result, name):
    return next(c for c in result.checks if c.name == name)


def closed_form(p, q, pdot_d, center=None, radius=None, alpha=1.0):
    """q'_r^[i] and q'_r^[ii] from the closed forms, computed here independently."""
    J, M = rpr.jacobian(p, q), rpr.mass_matrix(p, q)
    Minv = np.linalg.inv(M)
    JM = Minv @ J.T @ np.linalg.inv(J @ Minv @ J.T)
    qi = JM @ pdot_d
    if center is None:
        return qi, None
    grad, _, _ = cl.rpr_gradient(p, np.asarray(q), np.asarray(center), radius)
    return qi, qi + alpha * (np.eye(3) - JM @ J) @ grad


def random_state(rng, robot):
    q = rng.uniform([-math.pi, 0.02, -math.pi], [math.pi, robot.params.l2 - 0.02, math.pi])
    return q, rng.normal(size=3)


# --- the exam's numbers ------------------------------------------------------------------


def test_ex1_i_reproduces_printed_5_and_weighted_pseudoinverse():
    r = runner.run(SCENARIOS / "ex1_i.yaml")
    assert r.passed
    np.testing.assert_allclose(r.trajectory.command[0], PRINTED_5, atol=5e-5)
    assert np.array_equal(np.round(r.trajectory.command[0], 4), PRINTED_5)
    m = r.robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = QBAR
    mujoco.mj_forward(m, d)
    w = WeightedPseudoinverse(m, sigma_min=1e-4, damping=1e-3)
    w.update(m, d)
    np.testing.assert_allclose(w.matrix(), PRINTED_JM, atol=5e-5)


def test_ex1_ii_json_reports_printed_9_and_passes(cli):
    res = cli("run", SCENARIOS / "ex1_ii.yaml", "--json")
    assert res.code == 0
    out = json.loads(res.out)
    assert out["passed"] is True
    c = next(c for c in out["checks"] if c["name"] == "qdot_r_ii")
    np.testing.assert_allclose(c["simulated"], PRINTED_9, atol=1e-4)
    assert np.array_equal(np.round(c["simulated"], 4), PRINTED_9)
    names = [c["name"] for c in out["checks"]]
    assert names[:2] == ["J", "M"] and "qdot_r_i" not in names
    assert {"H_obs", "grad_H_obs", "qdot_r_ii"} <= set(names)


def test_qdot_r_ii_E4_same_4_digits_with_rounded_P_obs():
    exact = run(scenario())
    rounded = run(scenario(obstacle={"center": [0.736, -0.1]}))
    assert abs(check(exact, "H_obs").simulated - 0.09142) < 5e-6
    assert round(check(rounded, "H_obs").simulated, 4) == 0.0911  # the printed digits
    for r in (exact, rounded):
        assert np.array_equal(np.round(check(r, "qdot_r_ii").simulated, 4), PRINTED_9)


def test_qdot_r_ii_E3_with_the_printed_half_gradient_misses_printed_9():
    p = RPRParams()
    J, M = rpr.jacobian(p, QBAR), rpr.mass_matrix(p, QBAR)
    grad, _, _ = cl.rpr_gradient(p, np.array(QBAR), np.array(P_OBS), 0.05)
    v = np.array([1.0, -1.0])
    np.testing.assert_allclose(obstacle_avoidance(M, J, v, grad, alpha=1.0), PRINTED_9, atol=5e-5)
    half = obstacle_avoidance(M, J, v, 0.5 * grad, alpha=1.0)  # eq. (8) as printed
    assert np.abs(half - PRINTED_9).max() > 0.1


# --- scenario values change per the closed form -------------------------------------------


@pytest.mark.parametrize("over", [
    {"params": {"l1": 0.55}},
    {"params": {"m3": 6.0, "mp": 1.0, "Ip": 0.05}},
    # Link 2 longer: move the obstacle so that the body starts outside it (exit 2 else).
    {"params": {"l2": 0.9, "l3": 0.3, "m1": 4.0, "m2": 12.0}, "obstacle": {"center": [0.9, -0.1]}},
    {"initial": {"q": [0.3, 0.5, 1.0]}},
    {"task": {"pdot_d": [-0.4, 0.7]}},
    {"obstacle": {"center": [0.2, 0.8], "radius": 0.1}},
    {"controller": {"alpha": 0.3}},
], ids=["l1", "m3_mp_Ip", "l2_l3_m1_m2", "q", "pdot_d", "obstacle", "alpha"])
def test_changing_the_scenario_changes_the_values_per_closed_form(over):
    data = scenario(**over)
    r = run(data)
    assert r.passed
    p = RPRParams(**data.get("params", {}))
    ob = data["obstacle"]
    qi, qii = closed_form(p, data["initial"]["q"], np.array(data["task"]["pdot_d"]),
                          ob["center"], ob["radius"], data["controller"]["alpha"])
    np.testing.assert_allclose(r.trajectory.signals["qdot_task"][0], qi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.trajectory.command[0], qii, rtol=0, atol=1e-9)
    assert np.abs(qii - PRINTED_9).max() > 1e-3  # not the exam's numbers any more
    np.testing.assert_allclose(check(r, "M").simulated, rpr.mass_matrix(p, data["initial"]["q"]),
                               atol=1e-9)


# --- the laws: fast path vs reference, task invariance, energy ----------------------------


def test_fast_path_matches_numpy_reference_at_random_states():
    rng = np.random.default_rng(20)
    center, radius = (0.3, -0.4), 0.08
    robot = build("rpr", obstacle=Obstacle(center=center, radius=radius))
    m = robot.model
    for _ in range(50):
        q, qdot = random_state(rng, robot)
        pdot_d = rng.normal(size=2)
        d = mujoco.MjData(m)
        d.qpos[:] = q
        d.qvel[:] = qdot
        mujoco.mj_forward(m, d)
        M = full_mass_matrix(m, d)
        jacp = np.zeros((3, 3))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        J = jacp[:2]
        for law in (MinEnergyVelocity(m, pdot_d=pdot_d, kp=5.0),
                    ObstacleAvoidance(m, pdot_d=pdot_d, kp=5.0, center=center, radius=radius,
                                      alpha=0.7)):
            loop = VelocityLoop(m, law, kv=150.0)
            loop.reset(m, d)
            d.time = 0.3  # p_d(t) = p(0) + pdot_d t is now 0.3 pdot_d away: kp acts
            loop(m, d)
            v = pdot_d + 5.0 * (0.3 * pdot_d)
            ref_i = min_energy_velocity(M, J, v, sigma_min=1e-4, damping=1e-3)
            np.testing.assert_allclose(law.qdot_task, ref_i, rtol=0, atol=1e-9)
            if isinstance(law, ObstacleAvoidance):
                ref = obstacle_avoidance(M, J, v, np.array(law.grad), alpha=0.7)
                grad, _, _ = cl.rpr_gradient(robot.params, q, np.array(center), radius)
                np.testing.assert_allclose(law.grad, grad, rtol=0, atol=1e-9)
            else:
                ref = ref_i
            np.testing.assert_allclose(law.qdot_r, ref, rtol=0, atol=1e-9)
            tau = velocity_loop_torque(M, d.qfrc_bias, law.qdot_r, qdot, 150.0)
            np.testing.assert_allclose(d.ctrl, tau, rtol=0, atol=1e-9)
            d.time = 0.0


def test_named_rows_are_J_and_J_M_sharp_of_the_reference():
    # Each field of Rows by name against numpy: J (mj_jacSite) and J_M# (the reference
    # weighted_pseudoinverse, a dense solve and inverse), so a swapped field fails.
    rng = np.random.default_rng(22)
    robot = build("rpr")
    m = robot.model
    w = WeightedPseudoinverse(m, sigma_min=1e-4, damping=1e-3)
    checked = 0
    for _ in range(30):
        q, _ = random_state(rng, robot)
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        r = w.update(m, d)
        assert r is w.rows
        M = full_mass_matrix(m, d)
        jacp = np.zeros((3, 3))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        J = jacp[:2]
        JM, damped = weighted_pseudoinverse(M, J, sigma_min=1e-4, damping=1e-3)
        assert damped == w.damped
        got = {"J": [[r.jx0, r.jx1, r.jx2], [r.jy0, r.jy1, r.jy2]],
               "J_M#": [[r.wx0, r.wy0], [r.wx1, r.wy1], [r.wx2, r.wy2]]}
        for name, ref in (("J", J), ("J_M#", JM)):
            scale = np.abs(ref).max()
            np.testing.assert_allclose(got[name], ref, rtol=0, atol=1e-12 * scale, err_msg=name)
        checked += not damped
    assert checked > 20


def test_null_space_term_leaves_the_task_velocity_J_qdot_r_ii_equal_pdot_d():
    rng = np.random.default_rng(21)
    robot = build("rpr")
    m = robot.model
    moved = 0
    for _ in range(50):
        q, _ = random_state(rng, robot)
        pdot_d = rng.normal(size=2)
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        law = ObstacleAvoidance(m, pdot_d=pdot_d, center=rng.uniform(-1, 1, 2), radius=0.05,
                                alpha=rng.uniform(0.1, 3.0))
        law.reset(m, d)
        law(m, d)
        if law.pinv.damped:
            continue
        J = law.pinv.J
        np.testing.assert_allclose(J @ np.array(law.qdot_r), pdot_d, rtol=0, atol=1e-9)
        # (the gradient is 0 when the closest point is the fixed base O)
        moved += np.abs(np.array(law.qdot_r) - np.array(law.qdot_task)).max() > 1e-3
    assert moved > 30


def test_weighted_command_has_least_kinetic_energy_among_task_solutions():
    rng = np.random.default_rng(22)
    p = RPRParams()
    for _ in range(30):
        q = rng.uniform([-3, 0.05, -3], [3, 0.65, 3])
        v = rng.normal(size=2)
        J, M = rpr.jacobian(p, q), rpr.mass_matrix(p, q)
        qi = min_energy_velocity(M, J, v)
        t_i = 0.5 * qi @ M @ qi
        null = np.linalg.svd(J)[2][2]  # J null = 0
        for s in rng.normal(size=5):
            other = qi + s * null
            assert 0.5 * other @ M @ other >= t_i - 1e-12
        plain = np.linalg.pinv(J) @ v
        assert 0.5 * plain @ M @ plain >= t_i - 1e-12


def test_kinetic_energy_excess_is_that_of_the_plain_pseudoinverse():
    # The exam's command has no excess; the plain J# pdot_d has T(J# v) - T(J_M# v).
    r = runner.run(SCENARIOS / "ex1_i.yaml")
    c = check(r, "kinetic_energy_excess")
    assert c.passed and c.simulated < 1e-20 and c.relation == "<=" and c.margin > 0
    p = RPRParams()
    J, M = rpr.jacobian(p, QBAR), rpr.mass_matrix(p, QBAR)
    v = np.array([1.0, -1.0])
    plain = np.linalg.pinv(J) @ v
    excess = min_energy.kinetic_energy_excess(M, J, plain)
    assert abs(excess - (0.5 * plain @ M @ plain - 0.5 * PRINTED_5 @ M @ PRINTED_5)) < 1e-3
    assert 2.0 < excess < 2.3  # 13.62 J - 11.47 J
    np.testing.assert_allclose(min_energy.least_energy_command(M, J, v), PRINTED_5, atol=5e-5)


def test_damped_solve_at_the_singularity_is_bounded_and_counted():
    # q2 = 0, q3 = 0: the columns of J are parallel, J M^-1 J^T is singular.
    robot = build("rpr")
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = [0.4, 0.0, 0.0]
    mujoco.mj_forward(m, d)
    w = WeightedPseudoinverse(m, sigma_min=1e-4, damping=1e-3)
    w.update(m, d)
    assert w.damped and w.n_damped == 1
    out = np.array(w.apply(0.3, -0.7))
    assert np.all(np.isfinite(out))
    M = full_mass_matrix(m, d)
    ref, damped = weighted_pseudoinverse(M, w.J.copy(), sigma_min=1e-4, damping=1e-3)
    assert damped
    np.testing.assert_allclose(out, ref @ [0.3, -0.7], rtol=0, atol=1e-9)
    d.qpos[:] = QBAR
    mujoco.mj_forward(m, d)
    w.update(m, d)
    assert not w.damped and w.n_damped == 1


def test_damped_solves_reach_the_metrics():
    data = scenario(initial={"q": [0.4, 0.0, 0.0]})
    data["controller"] = {"type": "min_energy_velocity", "kv": 200.0}
    r = run(data)
    assert r.metrics["damped_solves"] == 1  # the one step of the scenario
    assert np.all(np.isfinite(r.trajectory.command))


# --- the step path's shortcuts, each against MuJoCo's own call or the plain loop ----------


def forward_at(m, q, qdot=None):
    d = mujoco.MjData(m)
    d.qpos[:] = q
    if qdot is not None:
        d.qvel[:] = qdot
    mujoco.mj_forward(m, d)
    return d


def test_gradient_from_the_site_jacobian_equals_mj_jac_at_the_closest_point():
    # The step takes da/dq from J_P plus z x (a - P) per hinge; mj_jac at a is the reference.
    rng = np.random.default_rng(23)
    robot = build("rpr")
    m = robot.model
    links = []
    for _ in range(80):
        q, _ = random_state(rng, robot)
        d = forward_at(m, q)
        law = ObstacleAvoidance(m, pdot_d=(0.1, 0.0), center=rng.uniform(-1, 1, 2),
                                radius=0.05, alpha=1.0)
        law.reset(m, d)
        law(m, d)
        if law.used_fd:
            continue
        ref = clearance_gradient_reference(m, d, law.body_ids[law.link], law.closest,
                                           law.center)
        np.testing.assert_allclose(law.grad, ref, rtol=0, atol=1e-12)
        links.append(law.link)
    assert set(links) == {0, 1, 2}


def test_unrolled_clearance_of_the_step_is_the_loop_bit_for_bit():
    rng = np.random.default_rng(24)
    robot = build("rpr")
    m = robot.model
    for k in range(80):
        q, _ = random_state(rng, robot)
        d = forward_at(m, q)
        # Half the obstacles near the joint of links 1 and 2 (link 1's end lies on link 2).
        center = (rng.uniform(-1, 1, 2) if k % 2 else
                  d.xpos[m.body("link2").id, :2] + rng.normal(scale=0.05, size=2))
        law = ObstacleAvoidance(m, pdot_d=(0.1, 0.0), center=center, radius=0.05, alpha=1.0)
        assert law._unrolled  # the RPR's three rods are consecutive geoms, in link order
        law.reset(m, d)
        law(m, d)
        h, link, ax, ay, _, _, _ = law.clearance_of(d)  # the plain loop over the rods
        assert (law.H, law.link, law.closest) == (h, link, (ax, ay))
        assert law.clearance() == h  # the environment's measure, unrolled


def test_damped_switch_without_sqrt_is_the_singular_value_test():
    # sigma_min just above / below the smallest singular value of J M^-1 J^T.
    rng = np.random.default_rng(25)
    robot = build("rpr")
    m = robot.model
    for _ in range(30):
        q, _ = random_state(rng, robot)
        d = forward_at(m, q)
        M = full_mass_matrix(m, d)
        jacp = np.zeros((3, 3))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        J = jacp[:2]
        lam = np.linalg.svd(J @ np.linalg.solve(M, J.T), compute_uv=False).min()
        for sigma in (lam * (1 - 1e-6), lam * (1 + 1e-6), 0.3 * lam, 3.0 * lam):
            w = WeightedPseudoinverse(m, sigma_min=sigma, damping=1e-3)
            w.update(m, d)
            ref, damped = weighted_pseudoinverse(M, J, sigma_min=sigma, damping=1e-3)
            assert w.damped == damped == (sigma > lam)
            np.testing.assert_allclose(w.matrix(), ref, rtol=0, atol=1e-9)


def test_velocity_loop_scalar_torque_equals_its_mj_mulM_path():
    rng = np.random.default_rng(26)
    robot = build("rpr")
    m = robot.model
    for _ in range(20):
        q, qdot = random_state(rng, robot)
        pdot_d = rng.normal(size=2)
        out = []
        for scalar in (True, False):
            d = forward_at(m, q, qdot)
            loop = VelocityLoop(m, MinEnergyVelocity(m, pdot_d=pdot_d), kv=150.0)
            if not scalar:
                loop._madr = None  # the path of models whose M is not dense
            loop.reset(m, d)
            loop(m, d)
            out.append(d.ctrl.copy())
        np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9)


def test_a_law_called_with_another_MjData_reads_that_data():
    robot = build("rpr")
    m = robot.model
    d1, d2 = forward_at(m, QBAR), forward_at(m, [0.3, 0.5, 1.0], [0.1, -0.2, 0.3])
    law = ObstacleAvoidance(m, pdot_d=(0.2, -0.2), center=P_OBS, radius=0.05, alpha=0.5)
    loop = VelocityLoop(m, law, kv=150.0)
    loop.reset(m, d1)
    loop(m, d2)
    assert law.H == law.clearance_of(d2)[0]
    tau = velocity_loop_torque(full_mass_matrix(m, d2), d2.qfrc_bias, law.qdot_r, d2.qvel, 150.0)
    np.testing.assert_allclose(d2.ctrl, tau, rtol=0, atol=1e-9)
    assert not d1.ctrl.any()


def test_gradient_shortcut_rejects_a_robot_that_is_not_planar():
    m = build("rpr").model
    m.jnt_axis[0] = [1.0, 0.0, 0.0]  # joint 1 about x: z x (a - o) is no longer its column
    with pytest.raises(ValueError, match="hinge about z"):
        ObstacleAvoidance(m, pdot_d=(0.1, 0.0), center=(0.5, 0.0), radius=0.05, alpha=1.0)


def test_velocity_loop_is_a_first_order_response_of_bandwidth_kv():
    # qacc = kv (qdot_r - qdot) exactly: MuJoCo integrates M qacc = tau - c.
    r = run(scenario(duration=0.05, controller={"kv": 100.0}))
    traj = r.trajectory
    np.testing.assert_allclose(traj.qacc, 100.0 * (traj.command - traj.qdot[:-1]), rtol=0,
                               atol=1e-8)


# --- the avoidance pair --------------------------------------------------------------------


@pytest.fixture(scope="module")
def avoid_pair():
    return runner.run(SCENARIOS / "ex1_avoid_i.yaml"), runner.run(SCENARIOS / "ex1_avoid_ii.yaml")


def test_avoid_i_reports_the_collision(avoid_pair):
    ri, _ = avoid_pair
    assert ri.passed and ri.scenario.expect == "pass"
    assert ri.metrics["collided"] == 1 and ri.metrics["min_clearance"] < -0.04
    assert ri.metrics["min_clearance_link"] == 2
    assert ri.metrics["max_tracking_error"] < 5e-3


def test_avoid_ii_stays_clear_and_tracks(avoid_pair):
    _, rii = avoid_pair
    assert rii.passed
    assert rii.metrics["collided"] == 0 and rii.metrics["min_clearance"] > 0.03
    assert rii.metrics["max_tracking_error"] < 5e-3
    c = check(rii, "joint_range")  # closest approach to q2's limits: 0.133 m inside
    assert c.passed and c.margin == c.simulated and 0.1 < c.simulated < 0.2


def test_clear_needs_the_scenarios_margin_not_zero(avoid_pair):
    # The rods keep ~3 cm: "clear" with a stated margin of 10 cm must fail, by 7 cm.
    _, rii = avoid_pair
    h = rii.metrics["min_clearance"]
    data = yaml.safe_load((SCENARIOS / "ex1_avoid_ii.yaml").read_text())
    data["obstacle"]["min_clearance"] = 0.1
    r = run(data)
    c = check(r, "min_clearance")
    assert r.failed_checks == ["min_clearance"] and 0.0 < h < 0.1
    assert (c.analytic, c.simulated) == (0.1, pytest.approx(h, abs=1e-12))
    assert c.margin == pytest.approx(h - 0.1) and c.error == pytest.approx(0.1 - h)


def test_avoidance_costs_kinetic_energy(avoid_pair):
    ri, rii = avoid_pair
    assert rii.metrics["kinetic_energy_integral"] > ri.metrics["kinetic_energy_integral"]


def test_avoid_i_checks_fail_when_no_collision_happens():
    # The obstacle moved out of the way: "collision" is no longer shown, the run fails.
    data = yaml.safe_load((SCENARIOS / "ex1_avoid_i.yaml").read_text())
    data["obstacle"]["center"] = [-0.5, -0.5]
    data["duration"] = 0.2
    r = run(data)
    assert r.failed_checks == ["min_clearance"] and r.metrics["collided"] == 0


def test_clearance_metric_agrees_with_the_closed_form_along_the_run(avoid_pair):
    _, rii = avoid_pair
    exp = runner.prepare(rii.scenario).experiment
    s = exp.summarize(rii.trajectory)
    ob = rii.scenario.obstacle
    h_a, _ = cl.min_clearance(rpr.link_segments(rii.robot.params, rii.trajectory.q),
                              np.array(ob.center), ob.radius)
    np.testing.assert_allclose(s.clearance, h_a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rii.trajectory.signals["H_obs"][:, 0], s.clearance[:-1],
                               rtol=0, atol=1e-9)


def test_tracking_error_is_the_distance_from_the_line_started_at_p0(avoid_pair):
    # p_d(t) = p(0) + pdot_d t from the exam's fk on the recorded q: a line started one
    # step late (0.3 mm off) would still pass max_tracking_error's 5 mm.
    _, rii = avoid_pair
    tr = rii.trajectory
    s = runner.prepare(rii.scenario).experiment.summarize(tr)
    p = np.array([rpr.fk(rii.robot.params, q) for q in tr.q])
    p_d = p[0] + np.outer(tr.t, rii.scenario.task.pdot_d)
    np.testing.assert_allclose(s.tracking_error, np.linalg.norm(p_d - p, axis=1), rtol=0, atol=1e-12)
    assert s.tracking_error[0] == 0.0 and check(rii, "max_tracking_error").simulated == s.tracking_error.max()


def test_closed_loop_run_is_deterministic():
    data = yaml.safe_load((SCENARIOS / "ex1_avoid_ii.yaml").read_text())
    data["duration"] = 0.3
    a, b = run(data), run(data)
    for x, y in ((a.trajectory.q, b.trajectory.q), (a.trajectory.qdot, b.trajectory.qdot),
                 (a.trajectory.ctrl, b.trajectory.ctrl)):
        np.testing.assert_array_equal(x, y)
    for k in a.trajectory.signals:
        np.testing.assert_array_equal(a.trajectory.signals[k], b.trajectory.signals[k])


# --- bad input, before any stepping --------------------------------------------------------


@pytest.mark.parametrize("over, key", [
    ({"obstacle": None}, "obstacle"),
    ({"task": None}, "task"),
    ({"controller": {"kv": 2000.0}}, "controller.kv"),
    ({"initial": {"q": [0.0, 0.9, 0.0]}}, "initial.q"),
    ({"initial": {"q": [0.0, 0.2]}}, "initial.q"),
])
def test_bad_input_is_rejected_before_stepping(over, key):
    data = scenario(**over)
    data = {k: v for k, v in data.items() if v is not None}
    with pytest.raises(ScenarioError) as exc:
        runner.prepare(parse(data, source="bad.yaml"))
    assert exc.value.key == key and "bad.yaml" in str(exc.value)


def test_scenario_files_load():
    for name in ("ex1_i", "ex1_ii", "ex1_avoid_i", "ex1_avoid_ii"):
        s = load(SCENARIOS / f"{name}.yaml")
        assert s.name == name and s.expect == "pass"


def test_a_run_into_a_joint_limit_fails_joint_range():
    # alpha = 1 drives q2 into its limit l2 (why ex1_avoid_ii uses 0.2): MuJoCo's limit
    # stops it 1 mm past l2, and the check reports how far.
    data = yaml.safe_load((SCENARIOS / "ex1_avoid_ii.yaml").read_text())
    data["controller"]["alpha"] = 1.0
    r = run(data)
    c = check(r, "joint_range")
    assert r.failed_checks == ["joint_range"]
    assert -0.01 < c.simulated < 0.0 and c.margin == c.simulated and c.error == -c.simulated
    assert r.trajectory.q[:, 1].max() == pytest.approx(r.robot.params.l2 - c.simulated, abs=1e-12)
