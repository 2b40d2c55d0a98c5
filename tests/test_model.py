"""Model build: every robot compiles from its MJCF file, and every exam symbol reaches MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim import robots
from sim.errors import ScenarioError
from sim.exercises.ex1.exercise import Obstacle
from sim.model import MJCF_DIR, build, full_mass_matrix
from sim.robots.rpr import LINK_GEOMS

ROBOTS = sorted(robots.names())


@pytest.mark.parametrize("name", ROBOTS)
def test_every_element_is_named_and_home_keyframe_exists(name):
    m = build(name).model
    for objtype, count in [(mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
                           (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom), (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
                           (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)]:
        for i in range(1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0, count):
            assert mujoco.mj_id2name(m, objtype, i), f"{name}: unnamed {objtype.name} {i}"
    assert m.key("home").id == 0


@pytest.mark.parametrize("name", ROBOTS)
def test_no_damping_armature_or_friction(name):
    m = build(name).model
    assert not m.dof_damping.any() and not m.dof_armature.any() and not m.dof_frictionloss.any()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET


@pytest.mark.parametrize("name", ROBOTS)
def test_model_steps_under_bounded_random_torques_without_warnings(name):
    """As in menagerie's model test: 2 s under bounded random control, no MuJoCo warning."""
    robot = build(name)
    m = robot.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        d.ctrl[:] = rng.uniform(-1.0, 1.0, m.nu)
        mujoco.mj_step(m, d)
    assert not d.warning.number.any()
    assert np.isfinite(d.qpos).all()


def test_defaults_are_the_exam_data():
    p = build("rpr").params
    assert (p.l1, p.l2, p.l3, p.m1, p.m2, p.m3, p.mp, p.Ip) == (0.45, 0.7, 0.35, 10, 10, 4, 2, 0.01)
    p = build("pr_segment").params
    assert (p.L, p.d2, p.m1, p.m2, p.I2, p.A, p.B) == (1, 0.6, 15, 8, 1.2, (0.7, 2), (0.5, 1))


def _mass_matrix(robot, q):
    d = mujoco.MjData(robot.model)
    d.qpos[: len(q)] = q
    mujoco.mj_forward(robot.model, d)
    return full_mass_matrix(robot.model, d)


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("rpr", {"l1": 0.6}), ("rpr", {"l2": 0.9}), ("rpr", {"l3": 0.2}), ("rpr", {"m1": 3}),
        ("rpr", {"m2": 7}), ("rpr", {"m3": 5}), ("rpr", {"mp": 1}), ("rpr", {"Ip": 0.2}),
        ("pr_segment", {"d2": 0.4}), ("pr_segment", {"m1": 5}), ("pr_segment", {"m2": 3}),
        ("pr_segment", {"I2": 0.5}),
        ("planar3r", {"l": [0.6, 0.4, 0.3]}), ("planar3r", {"m": [4, 3, 5]}),
    ],
)
def test_each_mass_symbol_changes_mujocos_inertia(name, params):
    q = [0.3, 0.25, -0.4][: build(name).n]
    before = _mass_matrix(build(name), q)
    after = _mass_matrix(build(name, params), q)
    assert np.abs(after - before).max() > 1e-3


def test_kinematic_symbols_move_the_end_effector():
    def ee(name, params, q):
        robot = build(name, params)
        d = mujoco.MjData(robot.model)
        d.qpos[: len(q)] = q
        mujoco.mj_kinematics(robot.model, d)
        return d.site("ee").xpos.copy()

    expected = [1.3 * np.cos(0.5), 0, 0.2 + 1.3 * np.sin(0.5)]
    assert np.allclose(ee("pr_segment", {"L": 1.3}, [0.2, 0.5]), expected)
    l = [0.6, 0.5, 0.2]  # noqa: E741
    q = [0.3, -0.2, 0.4]
    c = np.cumsum(q)
    expected = [np.dot(l, np.cos(c)), 0, np.dot(l, np.sin(c))]
    assert np.allclose(ee("planar3r", {"l": l}, q), expected)


def test_gravity_symbol_reaches_mujoco():
    assert build("pr_segment", {"g0": 3.7}).model.opt.gravity[2] == -3.7
    assert build("planar3r", {"g0": 0}).model.opt.gravity[2] == 0


def test_segment_rail_follows_A_and_B():
    m = build("pr_segment", {"A": [0.6, 1.5], "B": [0.2, 0.9]}).model
    assert np.allclose(m.body("guide").pos, [0.6, 0, 1.5])
    u = np.array([-0.4, 0, -0.6]) / np.hypot(0.4, 0.6)
    assert np.allclose(m.joint("s").axis, u)


def test_obstacle_is_placed_from_the_scenario():
    m = build("rpr", obstacle=Obstacle(center=(0.7, -0.1), radius=0.05)).model
    g = m.geom("obstacle")
    assert np.allclose(g.pos[:2], [0.7, -0.1]) and np.isclose(g.size[0], 0.05)
    assert g.contype[0] == 0 and g.conaffinity[0] == 0


def test_actuator_limits_are_parameters():
    m = build("rpr", {"tau_max": [10, 20, 5]}).model
    assert m.actuator_ctrllimited.all()
    assert np.allclose(m.actuator_ctrlrange[:, 1], [10, 20, 5])
    assert not build("rpr").model.actuator_ctrllimited.any()


def test_unknown_model_is_bad_input():
    with pytest.raises(ScenarioError, match="unknown model 'scara'"):
        build("scara")


def test_missing_mjcf_file_names_the_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"no such MJCF file: .*rpr\.xml"):
        robots.from_mjcf(tmp_path / "rpr.xml", plane="xy")


def test_malformed_mjcf_reports_mujocos_message(tmp_path):
    (tmp_path / "pr.xml").write_text((MJCF_DIR / "pr_segment.xml").read_text().replace("</worldbody>", ""))
    with pytest.raises(ScenarioError) as info:
        robots.from_mjcf(tmp_path / "pr.xml", plane="xz")
    assert "pr.xml: " in str(info.value) and "cannot load MJCF" in str(info.value)
    assert "XML" in str(info.value)


def test_same_params_same_model_bits():
    a = build("rpr", {"l1": 0.5}).model
    b = build("rpr", {"l1": 0.5}).model
    assert np.array_equal(a.body_inertia, b.body_inertia) and np.array_equal(a.body_pos, b.body_pos)


def test_the_rprs_rods_are_its_documented_link_capsules():
    # The law (controllers.obstacle_avoidance) and the judge (exercise 1's clearance)
    # both read the rods from the robot's definition; a user's law names them as the
    # docs do, so the names are fixed.
    assert LINK_GEOMS == ("link1_geom", "link2_geom", "link3_geom")
    m = build("rpr").model
    for name, body in zip(LINK_GEOMS, ("link1", "link2", "link3"), strict=True):
        g = m.geom(name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
        assert m.body(int(g.bodyid[0])).name == body
