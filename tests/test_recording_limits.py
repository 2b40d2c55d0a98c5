"""Recordings of long runs are decimated by the stated rule; no part is silently left out."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim import recording, runner
from sim.loop import Trajectory
from sim.scenario import load
from tests.conftest import SCENARIOS
from tests.test_recording import chunks, column


def test_series_rows_keep_everything_up_to_the_cap_then_every_kth_and_the_last():
    assert recording.series_rows(100_000) == slice(None)
    rows = recording.series_rows(250_001)
    assert isinstance(rows, np.ndarray)
    # k = ceil(250001 / 100000) = 3: rows 0, 3, ..., 249999, then the last, 250000.
    np.testing.assert_array_equal(rows[:3], [0, 3, 6])
    assert rows[-2:].tolist() == [249_999, 250_000]
    assert len(rows) == 83_335 <= recording.SERIES_MAX_ROWS


@pytest.fixture(scope="module")
def ex3_result():
    sc = load(SCENARIOS / "ex3.yaml")
    sc = sc.model_copy(update={"duration": 0.05,
                               "controller": sc.controller.model_copy(update={"T": 0.05})})
    return runner.run(sc)


def test_a_long_series_is_recorded_decimated_with_its_exact_values(ex3_result, tmp_path):
    r = ex3_result
    n = 250_000  # a long run's arrays, without stepping it: the rows are labelled by index
    m = r.robot.model
    rng = np.random.default_rng(0)
    traj = Trajectory(timestep=r.trajectory.timestep,
                      t=r.trajectory.timestep * np.arange(n + 1),
                      q=np.tile(r.trajectory.q[:1], (n + 1, 1)) + 1e-6 * rng.standard_normal((n + 1, m.nq)),
                      qdot=rng.standard_normal((n + 1, m.nv)), ctrl=rng.standard_normal((n, m.nu)),
                      qacc=rng.standard_normal((n, m.nv)), signals={})
    long = dataclasses.replace(r, trajectory=traj)
    path = recording.record(long, tmp_path / "long.rrd")
    temporal, _ = chunks(path)
    keep_states = recording.series_rows(n + 1)
    keep_steps = recording.series_rows(n)
    t, q = column(temporal["/timeseries/q"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(q), traj.q[keep_states])
    np.testing.assert_allclose(t * 1e-9, traj.t[keep_states], rtol=0, atol=1e-9)
    assert t[-1] * 1e-9 == pytest.approx(traj.t[-1], abs=1e-9)  # the final state is kept
    _, ctrl = column(temporal["/timeseries/ctrl"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(ctrl), traj.ctrl[keep_steps])
    assert len(ctrl) == len(recording.scene_rows(n, 3))


def test_segment_ab_comes_from_the_simulated_robot_not_a_swallowed_error(ex3_result, tmp_path):
    """A scenario whose parameters no longer validate used to drop the segment silently."""
    r = ex3_result
    # model_construct: a copy that skips validation on purpose (model_copy validates).
    broken = type(r.scenario).model_construct(**{**dict(r.scenario),
                                                 "params": {"no_such_symbol": 1.0}})
    with pytest.raises(ValueError):
        broken.robot_params  # noqa: B018 (the property raises)
    path = recording.record(dataclasses.replace(r, scenario=broken), tmp_path / "ab.rrd")
    _, static = chunks(path)
    assert "/scene/segment_AB" in static
    ends = static["/scene/segment_AB/ends"][0].to_record_batch().column("Points3D:positions")
    a, b = np.array(ends.to_pylist()[0])
    # Exam (x, y) of A and B in the world's x-z plane.
    np.testing.assert_allclose(a[[0, 2]], r.robot.params.A, rtol=0, atol=1e-7)  # float32
    np.testing.assert_allclose(b[[0, 2]], r.robot.params.B, rtol=0, atol=1e-7)
