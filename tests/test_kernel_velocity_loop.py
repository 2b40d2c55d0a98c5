"""The compiled velocity loop of the batched runs against its numpy reference, to 1e-12.

sim.kernels.velocity_loop and BatchedVelocityLoop.reference on the same batch, at seeded
random states, commands and bandwidths: the torques they write into ctrl.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from sim.actuation import BatchedVelocityLoop, VelocityLoop, velocity_loop_torque
from sim.model import build, full_mass_matrix

NSIM = 32


def test_kernel_equals_the_numpy_reference_to_1e_12():
    rng = np.random.default_rng(0)
    robot = build("rpr")
    m = robot.model
    b = mjbatch.Batch(m, nsim=NSIM, nthread=1, persistent=True)
    kv = rng.uniform(5.0, 200.0, NSIM)
    fast = BatchedVelocityLoop(m, b, kv, kernel=True)
    ref = BatchedVelocityLoop(m, b, kv, kernel=False)
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    qpos[:] = rng.uniform([-3, 0.02, -3], [3, robot.params.l2 - 0.02, 3], (NSIM, 3))
    qvel[:] = rng.normal(size=(NSIM, 3))
    b.forward()
    qdot_r = rng.normal(size=(3, NSIM))
    ref(qdot_r)
    want = ctrl.copy()
    ctrl[:] = np.nan
    fast(qdot_r)
    got = ctrl.copy()
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
    # Both are the loop's torque: M kv (q'_r - q') + c + g with MuJoCo's dense M.
    d = mujoco.MjData(m)
    for e in (0, NSIM - 1):
        d.qpos[:], d.qvel[:] = qpos[e], qvel[e]
        mujoco.mj_forward(m, d)
        want_e = velocity_loop_torque(full_mass_matrix(m, d), d.qfrc_bias, qdot_r[:, e],
                                      qvel[e], kv[e])
        np.testing.assert_allclose(got[e], want_e, rtol=0, atol=1e-9 * scale)


def test_kernel_reads_the_bandwidth_at_each_call():
    robot = build("rpr")
    m = robot.model
    b = mjbatch.Batch(m, nsim=2, nthread=1, persistent=True)
    b.bind("qpos")[:] = [[0.3, 0.2, -0.4], [1.0, 0.3, 0.5]]
    b.forward()
    loop = BatchedVelocityLoop(m, b, np.array([10.0, 10.0]))
    qdot_r = np.ones((3, 2))
    loop(qdot_r)
    before = b.bind("ctrl").copy()
    loop.kv = loop.kv * 2.0
    loop(qdot_r)
    bias = b.bind("qfrc_bias")
    np.testing.assert_allclose(b.bind("ctrl") - bias, 2.0 * (before - bias), rtol=1e-12, atol=1e-12)


class _Command:
    """A velocity law returning a fixed q'_r, for the one-episode loop."""

    def __init__(self, r: tuple[float, ...]):
        self.r = r

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        pass

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        return self.r


def test_one_episode_kernel_equals_the_python_step_to_1e_12():
    # VelocityLoop's torque through velocity_loop_one (a command of Python floats) and
    # through its Python floats (kernel=False), on the same MjData at random states,
    # commands and bandwidths; a command of numpy floats takes the Python step.
    rng = np.random.default_rng(3)
    robot = build("rpr")
    m = robot.model
    d = mujoco.MjData(m)
    for _ in range(30):
        r = tuple(float(x) for x in rng.normal(size=3) * 3.0)
        kv = float(rng.uniform(5.0, 200.0))
        fast = VelocityLoop(m, _Command(r), kv=kv)
        ref = VelocityLoop(m, _Command(r), kv=kv, kernel=False)
        assert fast._kernel is not None and ref._kernel is None
        d.qpos[:] = rng.uniform([-3, 0.02, -3], [3, robot.params.l2 - 0.02, 3])
        d.qvel[:] = rng.normal(size=3)
        mujoco.mj_forward(m, d)
        fast.reset(m, d)
        ref.reset(m, d)
        assert ref(m, d) == r
        want = d.ctrl.copy()
        d.ctrl[:] = np.nan
        assert fast(m, d) == r
        got = d.ctrl.copy()
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
        # The loop's torque: M kv (q'_r - q') + c + g with MuJoCo's dense M.
        np.testing.assert_allclose(got, velocity_loop_torque(full_mass_matrix(m, d), d.qfrc_bias,
                                                             r, d.qvel, kv),
                                   rtol=0, atol=1e-9 * scale)
    d.ctrl[:] = np.nan
    VelocityLoop(m, _Command(tuple(np.float64(x) for x in r)), kv=kv)(m, d)
    np.testing.assert_allclose(d.ctrl, got, rtol=0, atol=1e-12 * scale)
