"""The derived forms (sim.symbolic) against MuJoCo, sim/analytic, the KKT system and the cache."""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace

import mujoco
import numpy as np
import pytest
import sympy as sp

from sim import symbolic
from sim.analytic import planar3r, rpr
from sim.analytic.pr_segment import PathCubic, PRSegment, Q2Cubic
from sim.errors import ScenarioError
from sim.model import build, full_mass_matrix
from sim.params import Planar3RParams, PRSegmentParams, RPRParams
from sim.symbolic import cache
from sim.symbolic.description import DESCRIPTIONS, Body, Joint, Param, Point, RobotDescription
from tests.conftest import forward

ROBOTS = list(DESCRIPTIONS)
N_MUJOCO = 25
N_ANALYTIC = 200


def random_params(name, rng):
    """A parameter set with every symbol drawn at random (A, B on a reachable segment)."""
    if name == "rpr":
        return RPRParams(**{k: float(rng.uniform(0.2, 1.5)) for k in
                            ("l1", "l2", "l3", "m1", "m2", "m3", "mp", "Ip")})
    if name == "planar3r":
        return Planar3RParams(l=tuple(rng.uniform(0.2, 1.0, 3)), m=tuple(rng.uniform(0.5, 5, 3)),
                              g0=float(rng.uniform(1, 12)))
    L = float(rng.uniform(0.6, 1.6))
    xa, xb = rng.uniform(-0.8, 0.8, 2) * L
    ya, yb = rng.uniform(-1, 2), rng.uniform(-1, 2)
    return PRSegmentParams(L=L, d2=float(rng.uniform(0.1, 1) * L), m1=float(rng.uniform(1, 20)),
                           m2=float(rng.uniform(1, 10)), I2=float(rng.uniform(0.1, 2)),
                           g0=float(rng.uniform(1, 12)), A=(float(xa), float(ya)),
                           B=(float(xb), float(yb)))


def random_state(robot, rng):
    n = robot.n
    lo = np.array([(r or (-math.pi, math.pi))[0] for r in map(robot.joint_range, range(n))])
    hi = np.array([(r or (-math.pi, math.pi))[1] for r in map(robot.joint_range, range(n))])
    lo, hi = np.maximum(lo, -math.pi), np.minimum(hi, math.pi)
    return rng.uniform(lo, hi), rng.normal(0, 2, n)


def mujoco_side(robot, q, qdot):
    """p (plane coords), J, M, g, c of MuJoCo for the robot's own joints."""
    m = robot.model
    if robot.name == "pr_segment":
        m.eq_active0[:] = 0  # the free robot
    qf = np.zeros(m.nq)
    vf = np.zeros(m.nv)
    qf[: robot.n], vf[: robot.n] = q, qdot
    m, d = forward(robot, qf, vf)
    n = robot.n
    plane = [0, 1] if robot.name == "rpr" else [0, 2]
    ee = m.site("ee").id
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, None, ee)
    M = full_mass_matrix(m, d)[:n, :n]
    d0 = mujoco.MjData(m)
    d0.qpos[:] = qf
    mujoco.mj_forward(m, d0)
    g = np.zeros(m.nv)
    mujoco.mj_rne(m, d0, 0, g)
    return {"p": d.site_xpos[ee][plane], "J": jacp[plane][:, :n], "M": M, "g": g[:n],
            "c": d.qfrc_bias[:n] - g[:n]}


@pytest.mark.parametrize("name", ROBOTS)
def test_description_matches_the_mjcf_the_project_builds(name):
    desc = DESCRIPTIONS[name]
    m = build(name).model
    types = {"revolute": mujoco.mjtJoint.mjJNT_HINGE, "prismatic": mujoco.mjtJoint.mjJNT_SLIDE}
    for joint in desc.joints:
        j = m.joint(joint.name)
        assert j.type[0] == types[joint.type]
        np.testing.assert_array_equal(j.qposadr, [desc.joints.index(joint)])
        np.testing.assert_allclose(m.jnt_axis[j.id], joint.axis, atol=1e-12)
    for prev, body in zip(("world", *(b.name for b in desc.bodies)), desc.bodies, strict=False):
        assert m.body(m.body(body.name).parentid[0]).name == prev
        assert (body.joint is None) == (m.body(body.name).jntnum[0] == 0)


@pytest.mark.parametrize("name", ROBOTS)
def test_derived_forms_match_mujoco_at_random_states_and_params(name):
    rng = np.random.default_rng(15)
    fns = symbolic.functions(name)
    for k in range(N_MUJOCO):
        params = random_params(name, rng) if k else None  # the exam's data first
        robot = build(name, params)
        q, qdot = random_state(robot, rng)
        mj = mujoco_side(robot, q, qdot)
        for key in ("p", "J", "M", "g"):
            np.testing.assert_allclose(fns[key](q, robot.params), mj[key], rtol=0, atol=1e-9,
                                       err_msg=f"{name} {key}")
        np.testing.assert_allclose(fns.c(q, qdot, robot.params), mj["c"], rtol=0, atol=1e-9)


ANALYTIC = {
    "rpr": lambda p, q, qd: {"p": rpr.fk(p, q), "J": rpr.jacobian(p, q), "M": rpr.mass_matrix(p, q),
                             "c": rpr.coriolis(p, q, qd), "g": rpr.gravity(p, q)},
    "planar3r": lambda p, q, qd: {"p": planar3r.fk(p, q), "J": planar3r.jacobian(p, q),
                                  "M": planar3r.inertia(p, q), "c": planar3r.coriolis(p, q, qd),
                                  "g": planar3r.gravity(p, q)},
    "pr_segment": lambda p, q, qd: (lambda a: {
        "p": a.fk(q), "J": a.jacobian(q), "M": a.inertia(q), "c": a.coriolis(q, qd),
        "g": a.gravity(q), "h": a.h(q), "A": a.A_of(q), "Adot": a.A_dot(q, qd), "D": a.D,
        "E": a.E, "F": a.F(q)})(PRSegment.from_params(p)),
}


@pytest.mark.parametrize("name", ROBOTS)
def test_derived_forms_equal_the_hand_written_ones_at_200_points(name):
    rng = np.random.default_rng(150)
    fns = symbolic.functions(name)
    for _ in range(N_ANALYTIC):
        p = random_params(name, rng)
        q, qdot = rng.uniform(-math.pi, math.pi, DESCRIPTIONS[name].n), rng.normal(0, 2, DESCRIPTIONS[name].n)
        for key, value in ANALYTIC[name](p, q, qdot).items():
            f = fns[key]
            args = {"q": q, "qdot": qdot}
            got = f(*(args[k] for k in f.inputs), p)
            scale = max(1.0, float(np.max(np.abs(value))))
            np.testing.assert_allclose(got, value, rtol=0, atol=1e-12 * scale, err_msg=f"{name} {key}")


def test_pr_segment_M_and_g_equal_the_hand_written_forms_symbolically():
    d = symbolic.derive("pr_segment")
    s = d.symbols.table
    q2 = s["q2"]
    m12 = s["m2"] * s["d2"] * sp.cos(q2)
    hand_M = sp.Matrix([[s["m1"] + s["m2"], m12], [m12, s["I2"] + s["m2"] * s["d2"] ** 2]])
    hand_g = sp.Matrix([s["g0"] * (s["m1"] + s["m2"]), s["g0"] * s["m2"] * s["d2"] * sp.cos(q2)])
    assert sp.simplify(d["M"] - hand_M) == sp.zeros(2, 2)
    assert sp.simplify(d["g"] - hand_g) == sp.zeros(2, 1)


def kkt(an, q, qdot, tau):
    """[M -A^T; A 0][qddot; lambda] = [tau - c - g; -Adot qdot]: vdot = D qddot and lambda."""
    M, A = an.inertia(q), an.A_of(q)
    K = np.block([[M, -A[:, None]], [A[None, :], np.zeros((1, 1))]])
    rhs = np.concatenate([tau - an.coriolis(q, qdot) - an.gravity(q), [-an.A_dot(q, qdot) @ qdot]])
    x = np.linalg.solve(K, rhs)
    return float(an.D @ x[:2]), float(x[2])


def test_reduced_dynamics_multiplier_and_law_match_the_kkt_system_and_analytic():
    rng = np.random.default_rng(23)
    fns = symbolic.functions("pr_segment")
    for _ in range(N_ANALYTIC):
        p = random_params("pr_segment", rng)
        an = PRSegment.from_params(p)
        q = an.q_on_line(float(rng.uniform(0.2, 2.5)))
        qdot = an.F(q) * rng.normal(0, 1)  # on the constraint: A qdot = 0
        tau = rng.normal(0, 30, 2)
        vdot, lam = kkt(an, q, qdot, tau)
        scale = max(1.0, abs(vdot), abs(lam))
        assert fns.h(q, p) == pytest.approx(0.0, abs=1e-12)
        assert fns.vdot(q, qdot, tau, p) == pytest.approx(vdot, abs=1e-9 * scale)
        assert fns["lambda"](q, qdot, tau, p) == pytest.approx(lam, abs=1e-9 * scale)
        assert fns.vdot(q, qdot, tau, p) == pytest.approx(an.reduced_vdot(q, qdot, tau), abs=1e-12 * scale)
        assert fns["lambda"](q, qdot, tau, p) == pytest.approx(an.multiplier(q, qdot, tau), abs=1e-12 * scale)
        vd = float(rng.normal(0, 2))
        np.testing.assert_allclose(fns.tau(q, qdot, vd, p), an.tau(q, qdot, vd), rtol=0,
                                   atol=1e-12 * max(1.0, float(np.max(np.abs(an.tau(q, qdot, vd))))))


@pytest.mark.parametrize("timing", ["path_cubic", "q2_cubic"])
def test_vdot_d_of_both_timing_laws_match_analytic(timing):
    rng = np.random.default_rng(7)
    fns = symbolic.functions("pr_segment")
    law = {"path_cubic": PathCubic, "q2_cubic": Q2Cubic}[timing]
    for _ in range(50):
        p = random_params("pr_segment", rng)
        an = PRSegment.from_params(p)
        T = float(rng.uniform(0.5, 4))
        plan = law(an, T)
        np.testing.assert_allclose(fns.q0(p), an.ik(np.asarray(an.A)), rtol=0, atol=1e-12)
        for t in (0.0, *rng.uniform(0, T, 4), T, T + 0.5):
            for key, value in ((f"vdot_d_{timing}", plan.vdot_d(t)), (f"v_d_{timing}", plan.v_d(t)),
                               (f"q2_d_{timing}", plan.q2(min(t, T))[0])):
                assert fns[key](t, T, p) == pytest.approx(value, abs=1e-9 * max(1.0, abs(value))), key


def test_tau_0_and_vdot_d_at_the_exams_data():
    fns = symbolic.functions("pr_segment")
    p = PRSegmentParams()
    np.testing.assert_allclose(fns.tau_0_path_cubic(2.0, p), [185.78, 28.65], atol=0.005)  # E14
    np.testing.assert_allclose(fns.tau_0_q2_cubic(2.0, p), [189.80, 29.08], atol=0.005)
    assert fns.vdot_d_path_cubic(0.0, 2.0, p) == pytest.approx(0.4201, abs=5e-5)  # E13
    np.testing.assert_allclose(fns.F(fns.q0(p), p), [-4.2707, 1.0], atol=5e-5)  # E11


# A robot with no hand-written closed form: an RP arm in a vertical plane, its MJCF here.
RP_MJCF = """
<mujoco model="rp">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -{g0}"/>
  <worldbody>
    <body name="arm">
      <joint name="q1" type="hinge" axis="0 -1 0"/>
      <inertial pos="{c1} 0 0" mass="{m1}" diaginertia="1e-6 {i1} {i1}"/>
      <body name="slider" pos="{l1} 0 0">
        <joint name="q2" type="slide" axis="1 0 0"/>
        <inertial pos="0 0 {c2}" mass="{m2}" diaginertia="{i2} {i2} 1e-6"/>
        <site name="ee" pos="0 0 {l2}"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
RP = RobotDescription(
    name="rp_test", plane=("x", "z"), gravity="g0",
    params=tuple(Param(n, n) for n in ("l1", "l2", "c1", "c2", "m1", "m2", "i1", "i2", "g0")),
    bodies=(Body("arm", ("0", "0", "0"), Joint("q1", "revolute", (0.0, -1.0, 0.0)), "m1",
                 ("c1", "0", "0"), "i1"),
            Body("slider", ("l1", "0", "0"), Joint("q2", "prismatic", (1.0, 0.0, 0.0)), "m2",
                 ("0", "0", "c2"), "i2")),
    points=(Point("P", "slider", ("0", "0", "l2")),),
)


def test_a_new_robot_gets_M_J_g_c_from_its_description_alone():
    rng = np.random.default_rng(3)
    fns = symbolic.functions(RP)
    for _ in range(20):
        v = {n: float(rng.uniform(0.2, 2)) for n in ("l1", "l2", "c1", "c2", "m1", "m2", "i1", "i2", "g0")}
        m = mujoco.MjModel.from_xml_string(RP_MJCF.format(**v))
        d = mujoco.MjData(m)
        q, qdot = rng.uniform(-2, 2, 2), rng.normal(0, 2, 2)
        d.qpos[:], d.qvel[:] = q, qdot
        mujoco.mj_forward(m, d)
        jacp = np.zeros((3, 2))
        mujoco.mj_jacSite(m, d, jacp, None, 0)
        M = np.zeros((2, 2))
        mujoco.mj_fullM(m, d, M)
        g = np.zeros(2)
        d0 = mujoco.MjData(m)
        d0.qpos[:] = q
        mujoco.mj_forward(m, d0)
        mujoco.mj_rne(m, d0, 0, g)
        np.testing.assert_allclose(fns.p(q, v), d.site_xpos[0][[0, 2]], rtol=0, atol=1e-9)
        np.testing.assert_allclose(fns.J(q, v), jacp[[0, 2]], rtol=0, atol=1e-9)
        np.testing.assert_allclose(fns.M(q, v), M, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fns.g(q, v), g, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fns.c(q, qdot, v), d.qfrc_bias - g, rtol=0, atol=1e-9)


# --- the cache ---------------------------------------------------------------------------


def test_cache_round_trip_gives_the_same_expressions(symbolic_cache):
    fresh = symbolic.derive("pr_segment", use_cache=False)
    loaded = cache.from_json(json.loads(json.dumps(cache.to_json(fresh))), DESCRIPTIONS["pr_segment"])
    assert loaded.quantities.keys() == fresh.quantities.keys()
    for key, value in fresh.quantities.items():
        same = loaded[key] == value or sp.simplify(sp.expand(loaded[key] - value)) == 0 * value
        assert same, key
    assert cache.path_of(DESCRIPTIONS["pr_segment"]).is_file()  # the session's derive wrote it
    assert cache.path_of(DESCRIPTIONS["pr_segment"]).parent.parent == symbolic_cache


def test_cache_key_follows_the_description(tmp_path, monkeypatch):
    monkeypatch.setenv("TESTBED_CACHE_DIR", str(tmp_path))
    desc = DESCRIPTIONS["pr_segment"]
    heavier = replace(desc, bodies=(replace(desc.bodies[0], mass="2*m1"), desc.bodies[1]))
    assert cache.key(heavier) != cache.key(desc)
    d1, d2 = symbolic.derive(desc), symbolic.derive(heavier)
    assert not d1.cached and not d2.cached
    assert sp.simplify(d2["M"][0, 0] - d1["M"][0, 0]) == d1.symbols.table["m1"]
    assert len(list((tmp_path / "symbolic").glob("*.json"))) == 2
    symbolic._MEMO.clear()
    again = symbolic.derive(desc)
    assert again.cached and again["M"] == d1["M"]


def test_an_unwritable_cache_folder_still_derives(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("TESTBED_CACHE_DIR", str(blocker))  # a file, not a folder
    d = symbolic.derive("pr_segment")
    assert not d.cached and d["D"][1] == d.symbols.table["yA"] - d.symbols.table["yB"]


def test_default_cache_folder_is_under_xdg_cache_home(monkeypatch, tmp_path):
    monkeypatch.delenv("TESTBED_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / "testbed" / "symbolic"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache.cache_dir() == type(tmp_path).home() / ".cache" / "testbed" / "symbolic"
    assert os.environ.get("TESTBED_CACHE_DIR") is None


def test_unknown_robot_is_bad_input():
    with pytest.raises(ScenarioError, match="model: unknown model 'xyz'"):
        symbolic.derive("xyz")
