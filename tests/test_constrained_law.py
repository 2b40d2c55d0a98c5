"""Law (25) of controllers.constrained_inverse_dynamics on its own: set-up, order, batch.

The one-episode law at seeded random states, on models whose actuators come in another
order or that it must refuse; the batched law on a mujoco.batch.Batch of robots with
different data, against the one-episode law of each at the same state; vdot_d of the
batched form against the timing laws of sim.analytic.pr_segment, inside and outside
[0, T]. No run: each test takes a few ms.
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from mujoco import batch as mjbatch

from controllers.constrained_inverse_dynamics import (
    BatchedConstrainedInverseDynamics,
    ConstrainedInverseDynamics,
    tau_reference,
)
from sim import robots
from sim.analytic.pr_segment import PathCubic, PRSegment, Q2Cubic
from sim.model import build

OTHER = {"L": 1.3, "d2": 0.5, "m1": 10.0, "m2": 5.0, "I2": 0.6, "A": [0.9, 1.6], "B": [0.2, 0.7]}


def random_state(m, d, rng, T=1.5):
    d.qpos[:] = [rng.uniform(-1, 3), rng.uniform(0.1, 3.0), rng.uniform(-0.5, 1.5)]
    d.qvel[:] = rng.normal(0, 1.5, 3)
    d.time = rng.uniform(-0.1, T + 0.1)
    mujoco.mj_forward(m, d)


def swapped_motors(params=None) -> mujoco.MjModel:
    """The PR with its motors in the other order: tau2 is actuator 0, f1 actuator 1."""
    definition = robots.get("pr_segment")
    spec = definition.spec(definition.validate_params(params))
    spec.delete(spec.actuator("f1"))
    spec.add_actuator(name="f1", target="q1", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    return spec.compile()


def test_the_command_comes_in_the_models_actuator_order():
    m = swapped_motors()
    assert [m.actuator(i).name for i in range(m.nu)] == ["tau2", "f1"]
    an = PRSegment.from_params(build("pr_segment").params)
    plan = PathCubic(an, 1.5)
    law = ConstrainedInverseDynamics(m, robot=an, plan=plan)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    for _ in range(10):
        random_state(m, d, rng)
        ref = tau_reference(an, plan, d.qpos[:2], d.qvel[:2], d.time)
        np.testing.assert_allclose(law(m, d), ref[::-1], rtol=0, atol=1e-9)


def test_a_new_mjdata_is_read_from_its_own_buffers():
    robot = build("pr_segment")
    m = robot.model
    an = PRSegment.from_params(robot.params)
    plan = PathCubic(an, 1.5)
    law = ConstrainedInverseDynamics(m, robot=an, plan=plan)
    rng = np.random.default_rng(11)
    for _ in range(3):
        d = mujoco.MjData(m)  # another run: the law reads this one, not the last
        random_state(m, d, rng)
        ref = tau_reference(an, plan, d.qpos[:2], d.qvel[:2], d.time)
        np.testing.assert_allclose(law(m, d), ref, rtol=0, atol=1e-9)


def test_the_setup_gives_the_robot_the_timing_law_and_the_formulas():
    params = build("pr_segment", OTHER).params.model_dump(mode="json")
    law = ConstrainedInverseDynamics(None, {"params": params, "controller": {
        "T": 1.25, "timing": "q2_cubic", "formulas": "corrected"}})
    assert isinstance(law.plan, Q2Cubic) and law.plan.T == 1.25 and law.formulas == "corrected"
    assert law.robot == PRSegment.from_params(SimpleNamespace(**params))
    # Left out: path_cubic over T = 2 s, corrected; a controller of None is none given.
    for controller in ({}, None):
        law = ConstrainedInverseDynamics(None, {"params": params, "controller": controller})
        assert isinstance(law.plan, PathCubic) and law.plan.T == 2.0
        assert law.formulas == "corrected" and not law._printed
    law = ConstrainedInverseDynamics(None, {"params": params, "controller": {
        "formulas": "printed"}})
    assert law._printed and law.formulas == "printed"


def test_set_up_errors_say_what_was_expected():
    with pytest.raises(ValueError, match="expected a setup or an analytic robot"):
        ConstrainedInverseDynamics(None, None)
    an = PRSegment.from_params(build("pr_segment").params)
    with pytest.raises(ValueError, match="expected formulas 'corrected' or 'printed', got 'exam'"):
        ConstrainedInverseDynamics(None, robot=an, plan=PathCubic(an, 1.0), formulas="exam")


@pytest.mark.parametrize("change", ["gear_f1", "gear_tau2", "f1_on_q2", "third_motor"])
def test_reset_refuses_motors_it_cannot_drive(change):
    definition = robots.get("pr_segment")
    spec = definition.spec(definition.validate_params(None))
    if change == "third_motor":
        spec.add_actuator(name="extra", target="q2", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    m = spec.compile()
    if change == "gear_f1":
        m.actuator_gear[m.actuator("f1").id, 0] = 2.0
    elif change == "gear_tau2":
        m.actuator_gear[m.actuator("tau2").id, 0] = -1.0
    elif change == "f1_on_q2":
        m.actuator_trnid[m.actuator("f1").id, 0] = m.joint("q2").id
    an = PRSegment.from_params(build("pr_segment").params)
    law = ConstrainedInverseDynamics(m, robot=an, plan=PathCubic(an, 1.0))
    words = {"gear_f1": "actuator f1 must drive joint q1 with gear 1",
             "gear_tau2": "actuator tau2 must drive joint q2 with gear 1",
             "f1_on_q2": "actuator f1 must drive joint q1 with gear 1",
             "third_motor": "expected the two motors to be the model's only actuators"}[change]
    with pytest.raises(ValueError, match=words):
        law.reset(m, mujoco.MjData(m))


# --- the batched law --------------------------------------------------------------------


def _batch(models, laws, rng, T):
    b = mjbatch.Batch(models[0], nsim=len(models), nthread=1, persistent=True)
    b.set_models(models)
    qpos, qvel, time = b.bind("qpos"), b.bind("qvel"), b.bind("time")
    qpos[:] = np.column_stack([rng.uniform(-1, 3, len(models)), rng.uniform(0.1, 3.0, len(models)),
                               rng.uniform(-0.5, 1.5, len(models))])
    qvel[:] = rng.normal(0, 1.5, (len(models), 3))
    time[:] = rng.uniform(-0.1, T + 0.1, len(models))
    b.forward()
    return b


@pytest.mark.parametrize(("timing", "formulas"), [("path_cubic", "corrected"),
                                                   ("q2_cubic", "corrected"),
                                                   ("path_cubic", "printed")])
@pytest.mark.parametrize("swapped", [False, True])
def test_batched_law_is_each_episodes_law_at_its_state(timing, formulas, swapped):
    params = [None, OTHER, {"A": [0.6, 2.2], "B": [-0.4, 1.1], "m2": 6.0}]
    robots_ = [build("pr_segment", p) for p in params]
    models = [swapped_motors(p) if swapped else r.model for p, r in zip(params, robots_, strict=True)]
    T = [1.5, 1.2, 2.1]
    plan = PathCubic if timing == "path_cubic" else Q2Cubic
    laws = [ConstrainedInverseDynamics(m, robot=PRSegment.from_params(r.params),
                                       plan=plan(PRSegment.from_params(r.params), t),
                                       formulas=formulas)
            for m, r, t in zip(models, robots_, T, strict=True)]
    rng = np.random.default_rng(13)
    b = _batch(models, laws, rng, max(T))
    batched = BatchedConstrainedInverseDynamics(models[0], b, laws)
    assert batched.printed == (formulas == "printed") and batched.timing == timing
    for _ in range(3):
        tau = batched().copy()
        for e, (m, law) in enumerate(zip(models, laws, strict=True)):
            d = b.get_data(e)
            np.testing.assert_allclose(tau[e], law(m, d), rtol=1e-13, atol=1e-9)
        b = _batch(models, laws, rng, max(T))
        batched = BatchedConstrainedInverseDynamics(models[0], b, laws)


@pytest.mark.parametrize(("timing", "formulas"), [("path_cubic", "corrected"),
                                                   ("q2_cubic", "corrected"),
                                                   ("path_cubic", "printed")])
def test_batched_vdot_d_is_the_timing_laws_inside_and_outside_0_T(timing, formulas):
    params = [None, OTHER, {"A": [0.6, 2.2], "B": [-0.4, 1.1]}]
    robots_ = [build("pr_segment", p) for p in params]
    T = np.array([1.5, 1.2, 2.1])
    plan = PathCubic if timing == "path_cubic" else Q2Cubic
    plans = [plan(PRSegment.from_params(r.params), t) for r, t in zip(robots_, T, strict=True)]
    laws = [ConstrainedInverseDynamics(r.model, robot=PRSegment.from_params(r.params), plan=p,
                                       formulas=formulas)
            for r, p in zip(robots_, plans, strict=True)]
    b = mjbatch.Batch(robots_[0].model, nsim=3, nthread=1, persistent=True)
    b.set_models([r.model for r in robots_])
    batched = BatchedConstrainedInverseDynamics(robots_[0].model, b, laws)
    rng = np.random.default_rng(17)
    times = [np.zeros(3), T.copy(), -0.05 + 0 * T, T + 0.05, *rng.uniform(0, 1, (20, 3)) * T]
    for t in times:
        got = batched.vdot_d(t)
        want = [p.sddot(float(tk)) if formulas == "printed" else p.vdot_d(float(tk))
                for p, tk in zip(plans, t, strict=True)]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert np.abs(batched.vdot_d(np.zeros(3))).min() > 0.1  # at t = 0 the plan accelerates


def test_batched_law_refuses_mixed_episodes():
    robot = build("pr_segment")
    an = PRSegment.from_params(robot.params)
    m = robot.model
    b = mjbatch.Batch(m, nsim=2, nthread=1, persistent=True)
    one = ConstrainedInverseDynamics(m, robot=an, plan=PathCubic(an, 1.0))
    with pytest.raises(ValueError, match=r"expected one law per episode \(2\), got 1"):
        BatchedConstrainedInverseDynamics(m, b, [one])
    other = ConstrainedInverseDynamics(m, robot=an, plan=Q2Cubic(an, 1.0))
    with pytest.raises(ValueError, match="expected the same timing law"):
        BatchedConstrainedInverseDynamics(m, b, [one, other])
    printed = ConstrainedInverseDynamics(m, robot=an, plan=PathCubic(an, 1.0), formulas="printed")
    with pytest.raises(ValueError, match="expected the same timing law"):
        BatchedConstrainedInverseDynamics(m, b, [one, printed])
    same = ConstrainedInverseDynamics(m, robot=an, plan=PathCubic(an, 2.0))
    assert BatchedConstrainedInverseDynamics(m, b, [one, same]).tau.shape == (2, 2)


# The carriage and the arm on separate chains: M21 = 0 is not in MuJoCo's sparse M.
SEPARATE = """<mujoco><option gravity="0 0 -9.81"/><worldbody>
  <body name="carriage"><joint name="q1" type="slide" axis="0 0 1"/>
    <geom type="box" size=".1 .1 .1" mass="3"/></body>
  <body name="arm" pos="1 0 0"><joint name="q2" type="hinge" axis="0 -1 0"/>
    <geom type="capsule" fromto="0 0 0 .5 0 0" size=".05" mass="2"/></body>
</worldbody><actuator><motor name="f1" joint="q1"/><motor name="tau2" joint="q2"/></actuator>
</mujoco>"""


def test_without_M21_in_data_M_the_law_is_the_plants_inverse_dynamics():
    m = mujoco.MjModel.from_xml_string(SEPARATE)
    an = PRSegment.from_params(build("pr_segment").params)
    plan = PathCubic(an, 1.5)
    law = ConstrainedInverseDynamics(m, robot=an, plan=plan)
    d = mujoco.MjData(m)
    law.reset(m, d)
    assert law._m21 is None and law._m11 is not None and law._m22 is not None
    rng = np.random.default_rng(19)
    M = np.zeros((2, 2))
    for _ in range(10):
        d.qpos[:] = [rng.uniform(-1, 1), rng.uniform(0.1, 3.0)]
        d.qvel[:] = rng.normal(0, 1.5, 2)
        d.time = rng.uniform(0, 1.5)
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        assert M[1, 0] == 0.0
        qdd = an.qddot(d.qpos, d.qvel, plan.vdot_d(d.time))  # (25)'s qddot_d
        np.testing.assert_allclose(law(m, d), M @ qdd + d.qfrc_bias, rtol=1e-12, atol=1e-9)
    b = mjbatch.Batch(m, nsim=2, nthread=1, persistent=True)
    laws = [law, ConstrainedInverseDynamics(m, robot=an, plan=PathCubic(an, 1.5))]
    b.bind("qpos")[:] = [[0.2, 0.7], [-0.3, 2.1]]
    b.bind("qvel")[:] = [[0.5, -1.0], [0.1, 0.8]]
    b.bind("time")[:] = [0.3, 1.1]
    b.forward()
    batched = BatchedConstrainedInverseDynamics(m, b, laws)
    tau = batched().copy()
    for e in range(2):
        np.testing.assert_allclose(tau[e], laws[e](m, b.get_data(e)), rtol=1e-13, atol=1e-9)
