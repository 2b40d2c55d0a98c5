"""The stepping loop: ordering, recording, control period, and failure detection."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.errors import SimulationError
from sim.law import LawError
from sim.loop import Simulation, diverged_joint, warning_names
from sim.model import build


class GravityHold:
    """tau = qfrc_bias: holds the arm where it is (c + g compensated)."""

    def __init__(self):
        self.calls = 0

    def reset(self, m, d):
        self.calls = 0

    def __call__(self, m, d):
        self.calls += 1
        d.ctrl[:] = d.qfrc_bias
        return d.ctrl


class Scripted:
    """Writes a fixed command from t0 on (to make the physics fail on purpose)."""

    def __init__(self, command, t0=0.0):
        self.command, self.t0 = np.asarray(command, float), t0

    def reset(self, m, d):
        pass

    def __call__(self, m, d):
        d.ctrl[:] = self.command if d.time >= self.t0 - 1e-12 else 0.0
        return d.ctrl


def arm():
    return build("planar3r")


def test_controller_sees_state_after_step1_and_hold_is_exact():
    sim = Simulation(arm().model)
    q0 = [0.3, -0.5, 0.8]
    sim.reset(q0)
    traj = sim.run(GravityHold(), 500)
    assert np.abs(traj.q - q0).max() < 1e-12
    assert np.abs(traj.qacc).max() < 1e-9


def test_recorded_rows_are_aligned():
    """Row k of qacc belongs to the step from state k: qdot[k+1] = qdot[k] + h qacc[k]."""
    robot = arm()
    sim = Simulation(robot.model)
    sim.reset([0.1, 0.2, 0.3], [1.0, -0.5, 0.2])
    traj = sim.run(Scripted([1.0, 0.5, -0.2]), 300)
    h = robot.model.opt.timestep
    assert np.allclose(traj.qdot[1:], traj.qdot[:-1] + h * traj.qacc, atol=1e-12, rtol=0)
    assert np.allclose(traj.q[1:], traj.q[:-1] + h * traj.qdot[1:], atol=1e-12, rtol=0)
    assert traj.t[0] == 0 and np.isclose(traj.t[-1], 0.3)
    assert traj.ctrl.shape == (300, 3) and traj.q.shape == (301, 3)


def test_control_period_holds_the_command():
    sim = Simulation(arm().model, steps_per_control=5)
    sim.reset([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    ctl = GravityHold()
    traj = sim.run(ctl, 100)
    assert ctl.calls == 20
    blocks = traj.ctrl.reshape(20, 5, 3)
    assert np.array_equal(blocks, np.repeat(blocks[:, :1], 5, axis=1))


def test_step_advances_one_control_period():
    sim = Simulation(arm().model, steps_per_control=4)
    sim.reset([0.0, 0.0, 0.0])
    sim.step(GravityHold())
    assert np.isclose(sim.time, 4 * arm().model.opt.timestep)


def test_refuses_bad_control_period_and_autoreset():
    with pytest.raises(ValueError, match="steps_per_control"):
        Simulation(arm().model, steps_per_control=0)
    m = arm().model
    m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    with pytest.raises(ValueError, match="autoreset"):
        Simulation(m)


def test_same_run_twice_same_bits():
    def once():
        sim = Simulation(arm().model)
        sim.reset([0.1, 0.2, 0.3], [0.4, 0.5, 0.6])
        return sim.run(Scripted([0.3, -0.1, 0.05]), 400)

    a, b = once(), once()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qdot, b.qdot)


def test_huge_command_stops_at_its_step_naming_joint():
    sim = Simulation(arm().model)
    sim.reset([0.0, 0.0, 0.0])
    with pytest.raises(SimulationError) as info:
        sim.run(Scripted([0.0, 0.0, 1e30], t0=0.25), 1000)
    err = info.value
    assert (err.step, err.joint) == (250, "q3") and not isinstance(err, LawError)
    assert "BADCTRL" in err.warning and "step 250" in str(err) and "joint q3" in str(err)
    assert err.exit_code == 3


def test_non_finite_command_is_the_laws_failure_at_its_step():
    # MuJoCo flags BADCTRL too, but the NaN came from the law: the law is named.
    sim = Simulation(arm().model)
    sim.reset([0.0, 0.0, 0.0])
    with pytest.raises(LawError) as info:
        sim.run(Scripted([0.0, np.nan, 0.0], t0=0.25), 1000)
    err = info.value
    assert err.step == 250 and err.exit_code == 3
    assert "non-finite value at item 1" in str(err) and "[0.0, nan, 0.0]" in str(err)
    assert err.where.startswith(__file__) and err.trajectory.n_steps == 250


def test_divergence_of_a_tiny_mass_is_caught_not_reset():
    """A huge torque on a light link: MuJoCo would silently reset; the loop stops."""
    robot = build("planar3r", {"m": [1.0, 1.0, 1e-6]})
    sim = Simulation(robot.model)
    sim.reset([0.0, 0.0, 0.0])
    with pytest.raises(SimulationError) as info:
        sim.run(Scripted([0.0, 0.0, 1e9], t0=0.1), 1000)
    assert info.value.step == 100 and info.value.joint is not None
    assert "BADQACC" in info.value.warning or "BADQVEL" in info.value.warning


def test_interrupt_keeps_what_was_run():
    class Interrupting(GravityHold):
        def __call__(self, m, d):
            super().__call__(m, d)
            if self.calls == 250:
                raise KeyboardInterrupt
            return d.ctrl

    sim = Simulation(arm().model)
    sim.reset([0.0, 0.0, 0.0])
    traj = sim.run(Interrupting(), 1000)
    assert sim.interrupted
    assert traj.n_steps == 200 and len(traj.q) == 201
    assert np.isfinite(traj.q).all()


def test_stepping_one_period_at_a_time_gives_the_run_bits():
    """What the gymnasium environments do (step()) is what run() does, bit for bit."""
    q0, v0 = [0.1, -0.2, 0.3], [0.7, 0.1, -0.4]
    sim = Simulation(arm().model, steps_per_control=2)
    sim.reset(q0, v0)
    traj = sim.run(GravityHold(), 200)
    sim.reset(q0, v0)
    ctl = GravityHold()
    qs = [sim.data.qpos.copy()]
    for _ in range(100):
        sim.step(ctl)
        qs.append(sim.data.qpos.copy())
    assert np.array_equal(np.array(qs), traj.q[::2])


# --- MuJoCo's warning handler: the loop's only while it steps, the text per Simulation --


@pytest.fixture
def user_handler():
    """A handler of the embedding program's own, installed before the testbed runs."""
    seen: list[str] = []

    def handler(message):
        seen.append(message)

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(handler)
    yield handler, seen
    mujoco.set_mju_user_warning(previous)


def test_a_users_warning_handler_survives_reset_step_and_failing_runs(user_handler):
    handler, seen = user_handler
    sim = Simulation(arm().model)
    assert mujoco.get_mju_user_warning() is handler
    sim.reset([0.0, 0.0, 0.0])
    sim.step(GravityHold())
    sim.run(GravityHold(), 10)
    assert mujoco.get_mju_user_warning() is handler
    with pytest.raises(SimulationError, match="step 5.*Nan, Inf or huge value in CTRL"):
        sim.run(Scripted([0.0, 1e30, 0.0], t0=sim.time + 0.005), 20)
    assert mujoco.get_mju_user_warning() is handler, "the loop left its handler installed"
    assert seen == [], "the loop's own warning reached the user's handler"
    assert "CTRL" in sim.last_warning
    # Stepping outside the testbed warns through the user's handler again.
    m = arm().model
    d = mujoco.MjData(m)
    d.ctrl[0] = np.nan
    mujoco.mj_step(m, d)
    assert len(seen) == 1 and "CTRL" in seen[0]


def test_one_step_at_a_time_names_the_warning_and_restores_the_handler(user_handler):
    handler, seen = user_handler
    sim = Simulation(arm().model)
    sim.reset([0.0, 0.0, 0.0])
    with pytest.raises(SimulationError, match="Nan, Inf or huge value in CTRL"):
        sim.step(Scripted([1e30, 0.0, 0.0]))
    assert mujoco.get_mju_user_warning() is handler and seen == []


def test_the_last_warning_is_kept_per_simulation():
    bad, good = Simulation(arm().model), Simulation(arm().model)
    bad.reset([0.0, 0.0, 0.0])
    good.reset([0.0, 0.0, 0.0])
    with pytest.raises(SimulationError):
        bad.run(Scripted([0.0, 0.0, 1e30]), 10)
    good.run(GravityHold(), 10)
    assert "CTRL" in bad.last_warning and good.last_warning == ""
    # A new run of the failed Simulation starts without the old text.
    bad.reset([0.0, 0.0, 0.0])
    assert bad.last_warning == ""
    bad.run(GravityHold(), 10)
    assert bad.last_warning == ""


def test_the_diverged_joint_is_mujocos_index_else_the_largest_acceleration():
    """The one locator the loop and the batched engines share (sim.loop.diverged_joint)."""
    m = arm().model
    W = mujoco.mjtWarning
    n = int(W.mjNWARNING)
    counts, infos = np.zeros(n, int), np.zeros(n, int)
    qacc = np.array([1.0, -5.0, 2.0])
    assert warning_names(counts) is None
    assert diverged_joint(m, counts, infos, qacc) == "q2"  # the largest |qacc|
    assert diverged_joint(m, counts, infos, np.array([1.0, 9.0, np.nan])) == "q3"  # NaN first
    counts[W.mjWARN_BADQACC], infos[W.mjWARN_BADQACC] = 1, 0  # MuJoCo names dof 0
    assert diverged_joint(m, counts, infos, qacc) == "q1"
    assert warning_names(counts) == "BADQACC"
    counts[W.mjWARN_BADCTRL], infos[W.mjWARN_BADCTRL] = 2, 2  # actuator 2 drives q3
    assert diverged_joint(m, counts, infos, qacc) == "q3"
    assert warning_names(counts) == "BADQACC, BADCTRL"
    counts[:], counts[W.mjWARN_BADQVEL], infos[W.mjWARN_BADQVEL] = 0, 1, 99  # out of range
    assert diverged_joint(m, counts, infos, qacc) == "q2"
