"""The compiled kernel of law [ii]'s batched form against its numpy reference, to 1e-12.

controllers.kernels.obstacle_avoidance (numba) and BatchedObstacleAvoidance.reference
(numpy, the documented form) on the same batch, at seeded random states, parameters and
obstacles: every result the law exposes (q'_r, J_M# v, grad, H, the closest point and
link, the flags, the error, the pseudoinverse's J, M^-1 J^T and inverse). The states
include singular ones (the damped solve) and a second step at which some closest
points jump (footnote 2's central differences, redone by the kernel's finish).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mujoco import batch as mjbatch

from controllers.obstacle_avoidance import BatchedObstacleAvoidance, ObstacleAvoidance
from sim.buffers import main_buffer_view
from sim.model import build

NSIM = 64


def _results(law: BatchedObstacleAvoidance) -> dict[str, np.ndarray]:
    p = law.pinv
    return {"qdot_r": law.qdot_r, "qdot_task": law.qdot_task, "grad": law.grad, "H": law.H,
            "closest": law.closest, "link": law.link, "used_fd": law.used_fd,
            "damped": p.damped, "error": law.error, "J": p.J, "X": p.X, "inv": p.inv}


def _assert_agree(fast: BatchedObstacleAvoidance, ref: BatchedObstacleAvoidance) -> None:
    got, want = _results(fast), _results(ref)
    for name, w in want.items():
        g = got[name]
        assert g.shape == w.shape, name
        scale = max(1.0, float(np.abs(w).max()))
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-12 * scale, err_msg=name)


def _states(rng: np.random.Generator, l2: float) -> np.ndarray:
    q = rng.uniform([-math.pi, 0.02, -math.pi], [math.pi, l2 - 0.02, math.pi], (NSIM, 3))
    q[:6, 1:] = [0.0, 0.0]  # J M^-1 J^T singular: the damped solve
    return q


@pytest.mark.parametrize("seed", [0, 1])
def test_kernel_equals_the_numpy_reference_to_1e_12(seed):
    rng = np.random.default_rng(seed)
    robot = build("rpr")
    m = robot.model
    b = mjbatch.Batch(m, nsim=NSIM, nthread=1, persistent=True)
    laws = [ObstacleAvoidance(m, pdot_d=rng.normal(size=2), center=rng.uniform(-0.6, 0.6, 2),
                              radius=float(rng.uniform(0.02, 0.1)),
                              alpha=float(rng.uniform(0.1, 3.0)), kp=float(rng.uniform(0, 20)),
                              sigma_min=1e-4, damping=float(rng.uniform(1e-4, 1e-2)))
            for _ in range(NSIM)]
    fast = BatchedObstacleAvoidance(m, b, laws, [m] * NSIM, kernel=True)
    ref = BatchedObstacleAvoidance(m, b, laws, [m] * NSIM, kernel=False)
    qpos, qvel, time = b.bind("qpos"), b.bind("qvel"), b.bind("time")
    q = _states(rng, robot.params.l2)
    qpos[:] = q
    qvel[:] = rng.normal(size=(NSIM, 3))
    b.forward()
    fast.reset()
    ref.reset()
    time[:] = rng.uniform(0.0, 2.0, NSIM)
    b.forward()
    fast()
    ref()
    _assert_agree(fast, ref)
    assert ref.pinv.damped[:6].all() and not ref.pinv.damped[6:].all()
    # A second step: half the episodes move a little, half jump (a switch of footnote 2).
    step = np.where(np.arange(NSIM)[:, None] % 2 == 0, 1e-4, 0.5) * rng.normal(size=(NSIM, 3))
    q2 = q + step
    q2[:, 1] = np.clip(q2[:, 1], 0.02, robot.params.l2 - 0.02)
    qpos[:] = q2
    b.forward()
    fast()
    ref()
    _assert_agree(fast, ref)
    assert 0 < ref.used_fd.sum() < NSIM


def test_kernel_reads_the_parameters_at_reset():
    # A law's alpha flipped before reset: the kernel's command follows it, as the reference.
    rng = np.random.default_rng(5)
    m = build("rpr").model
    b = mjbatch.Batch(m, nsim=4, nthread=1, persistent=True)
    laws = [ObstacleAvoidance(m, pdot_d=[0.3, -0.2], center=[0.3, 0.3], radius=0.05,
                              alpha=1.5) for _ in range(4)]
    fast = BatchedObstacleAvoidance(m, b, laws, [m] * 4, kernel=True)
    ref = BatchedObstacleAvoidance(m, b, laws, [m] * 4, kernel=False)
    b.bind("qpos")[:] = rng.uniform([-1, 0.2, -1], [1, 0.4, 1], (4, 3))
    b.forward()
    fast.alpha = -fast.alpha
    ref.alpha = -ref.alpha
    fast.reset()
    ref.reset()
    fast()
    ref()
    _assert_agree(fast, ref)
    assert np.abs(ref.qdot_r - ref.qdot_task).max() > 1e-3  # the null-space term acts


def test_kernel_compiles_in_memory_where_numba_has_no_writable_cache():
    # A read-only install under a sandbox with no home: numba finds no cache locator and
    # refuses cache=True when decorating. The only locator left here is IPython's, which
    # declines a file outside IPython: the module must still import and its kernels run.
    code = ("import numpy as np\n"
            "from controllers.kernels import obstacle_avoidance as k\n"
            "out = np.zeros((k.OUT_ROWS, 2)); out[k.OUT_GRAD] = 1.0\n"
            "par = np.zeros((k.PAR_HALF + 3, 2)); par[k.PAR_ALPHA] = 2.0\n"
            "k.avoidance_finish(np.array([1], dtype=np.int64), par, out)\n"
            "assert out[k.OUT_QDOT, 1] == 2.0 and out[k.OUT_QDOT, 0] == 0.0\n")
    env = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "IPythonCacheLocator"}
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0, done.stderr[-2000:]


def _one(law: ObstacleAvoidance) -> dict[str, np.ndarray]:
    return {name: np.asarray(getattr(law, name), dtype=float)
            for name in ("qdot_r", "qdot_task", "grad", "H", "closest", "link", "used_fd",
                         "error", "n_fd")} | {
        "damped": np.asarray(law.pinv.damped, dtype=float), "J": np.asarray(law.pinv.J),
        "X": np.asarray(law.pinv.X), "n_damped": np.asarray(law.pinv.n_damped, dtype=float)}


@pytest.mark.parametrize("seed", [0, 1])
def test_one_episode_kernel_equals_the_python_reference_to_1e_12(seed):
    # ObstacleAvoidance's step through the compiled kernel (one episode) and through its
    # Python floats (reference), on the same MjData: random states, parameters and
    # obstacles, singular states, and second steps at which the closest point jumps.
    rng = np.random.default_rng(10 + seed)
    robot = build("rpr")
    m = robot.model
    d = mujoco.MjData(m)
    n_fd = damped = 0
    for i in range(40):
        kw = dict(pdot_d=rng.normal(size=2), center=rng.uniform(-0.6, 0.6, 2),
                  radius=float(rng.uniform(0.02, 0.1)), alpha=float(rng.uniform(0.1, 3.0)),
                  kp=float(rng.uniform(0, 20)), sigma_min=1e-4,
                  damping=float(rng.uniform(1e-4, 1e-2)))
        fast, ref = ObstacleAvoidance(m, **kw), ObstacleAvoidance(m, **kw, kernel=False)
        q = rng.uniform([-math.pi, 0.02, -math.pi], [math.pi, robot.params.l2 - 0.02, math.pi])
        if i < 4:
            q[1:] = 0.0  # J M^-1 J^T singular: the damped solve
        d.qpos[:], d.qvel[:], d.time = q, rng.normal(size=3), 0.0
        mujoco.mj_forward(m, d)
        fast.reset(m, d)
        ref.reset(m, d)
        for step in (1e-4, 0.5, 1e-4):  # a small move, a jump (footnote 2), a small move
            d.time += float(rng.uniform(0.0, 0.5))
            got, want = fast(m, d), ref(m, d)
            assert isinstance(got, tuple) and len(got) == 3
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, max(map(abs, want))))
            for name, w in _one(ref).items():
                g = _one(fast)[name]
                scale = max(1.0, float(np.abs(w).max()))
                np.testing.assert_allclose(g, w, rtol=0, atol=1e-12 * scale, err_msg=name)
            d.qpos[:] += step * rng.normal(size=3)
            d.qpos[1] = np.clip(d.qpos[1], 0.02, robot.params.l2 - 0.02)
            mujoco.mj_forward(m, d)
        n_fd += ref.n_fd
        damped += ref.pinv.n_damped
    assert n_fd > 0 and damped > 0


def test_main_buffer_view_reads_the_fields_and_refuses_others():
    # The one-episode kernel's fields as offsets into one view of the MjData's main
    # buffer: each offset gives the field's values; fields of another MjData (a span
    # larger than the buffer) or a strided field are refused.
    m = build("rpr").model
    d = mujoco.MjData(m)
    d.qpos[:] = [0.3, 0.2, -0.4]
    mujoco.mj_forward(m, d)
    fields = (d.cdof, d.geom_xmat, d.qLD, d.site_xpos)
    buf, offsets = main_buffer_view(d, fields)
    assert not buf.flags.writeable
    for f, o in zip(fields, offsets, strict=True):
        np.testing.assert_array_equal(buf[o:o + f.size], f.reshape(-1))
    with pytest.raises(ValueError, match="main buffer"):
        main_buffer_view(d, (d.qpos, mujoco.MjData(m).qpos))
    with pytest.raises(ValueError, match="C-contiguous"):
        main_buffer_view(d, (d.cdof, d.geom_xmat[:, 2]))
