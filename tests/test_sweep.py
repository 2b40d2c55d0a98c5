"""The batched sweep against the one-at-a-time loop, its draws, and ``testbed sweep``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim import batched, runner, sweep
from sim.errors import ScenarioError
from sim.exercises.ex2.sweep import draw_episodes, episode_scenario
from sim.model import build
from sim.scenario import load
from tests.conftest import SCENARIOS


def _short(name: str, *, T: float, duration: float):
    sc = load(SCENARIOS / name)
    return sc.model_copy(update={"duration": duration,
                                 "controller": sc.controller.model_copy(update={"T": T})})


def _robot(sc):
    return build(sc.model, sc.robot_params, timestep=sc.timestep, integrator=sc.integrator)


@pytest.mark.parametrize(
    ("name", "T", "duration"),
    [("ex2_planar3r.yaml", 0.1, 0.15),  # gravity, same T for every episode
     ("ex2_rpr_scaled.yaml", 0.05, 0.4)],  # A_max: T' = k T differs per episode
)
def test_batched_trajectories_match_the_reference_loop(name, T, duration):
    sc = _short(name, T=T, duration=duration)
    robot = _robot(sc)
    q0, qdot0, exps, _ = draw_episodes(sc, robot, 4, seed=5)
    trajectories = batched.run_experiments(exps, nthread=2)
    summaries = batched.summaries(exps, nthread=2)  # the summaries-only mode
    for e in range(4):
        ref = runner.run(episode_scenario(sc, q0[e], qdot0[e]))
        tr, run = ref.trajectory, trajectories[e]
        np.testing.assert_allclose(run.q, tr.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(run.qdot, tr.qdot, rtol=0, atol=1e-9)
        np.testing.assert_allclose(run.qacc, tr.qacc, rtol=0, atol=1e-9)
        np.testing.assert_allclose(run.ctrl, tr.ctrl, rtol=0, atol=1e-9)
        # The summaries, hence the checks, are those of the reference run.
        want, got = exps[e].summarize(tr), summaries[e]
        np.testing.assert_allclose(got.q_T, want.q_T, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.qdot_T, want.qdot_T, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.qacc_0, want.qacc_0, rtol=0, atol=1e-9)
        assert got.drift == pytest.approx(want.drift, abs=1e-9)
        assert got.coordination == pytest.approx(want.coordination, abs=1e-9)
        assert got.tau_jump == pytest.approx(want.tau_jump, abs=1e-9)
        assert got.tau_peak == pytest.approx(want.tau_peak, abs=1e-9)
        if exps[e].A_max is not None:
            assert got.peak_ratio == pytest.approx(want.peak_ratio, abs=1e-9)
            assert got.peak_joint == want.peak_joint
        for a, b in zip(exps[e].checks_from(got), ref.checks, strict=True):
            assert a.name == b.name
            assert a.error == pytest.approx(b.error, abs=1e-9)
            assert a.passed == b.passed


def test_draws_are_seeded_and_within_the_bounds():
    sc = load(SCENARIOS / "ex2_rpr.yaml")
    robot = _robot(sc)
    q0, qdot0, exps, _ = draw_episodes(sc, robot, 200, seed=11)
    q0b, qdot0b, _, _ = draw_episodes(sc, robot, 200, seed=11)
    np.testing.assert_array_equal(q0, q0b)
    np.testing.assert_array_equal(qdot0, qdot0b)
    q0c, _, _, _ = draw_episodes(sc, robot, 200, seed=12)
    assert np.abs(q0 - q0c).max() > 0.1
    vmax = np.array(sc.sweep.qdot_max)
    assert (np.abs(qdot0) <= vmax).all()
    for i in range(robot.n):
        lo, hi = robot.joint_range(i) or (-np.pi, np.pi)  # unlimited hinges: one turn
        assert (q0[:, i] >= lo).all() and (q0[:, i] <= hi).all()
    # Every accepted draw keeps its whole motion inside the prismatic joint's range.
    for e, exp in enumerate(exps):
        path = exp.predicted_path(np.linspace(0, exp.duration, 50))
        assert path[:, 1].min() >= 0.0 and path[:, 1].max() <= robot.params.l2
        np.testing.assert_array_equal(exp.q0, q0[e])


def _q0_qdot0(row, n):
    return (np.array([row.values[f"initial.q.{i}"] for i in range(n)]),
            np.array([row.values[f"initial.qdot.{i}"] for i in range(n)]))


def test_sweep_reports_worst_errors_and_is_deterministic():
    sc = _short("ex2_rpr.yaml", T=0.3, duration=0.4)  # qdot_T misses by h qdot0 / T
    a = sweep.sweep(sc, n=30, seed=3)
    b = sweep.sweep(sc, n=30, seed=3)
    assert a.backend == "batched"
    assert [w.name for w in a.worst] == ["q_f", "qddot_0", "qdot_T", "rest_drift", "coordinated",
                                       "tau_jump", "k"]
    assert [w.error for w in a.worst] == [w.error for w in b.worst]
    assert a.passed and len(a.rows) == 30
    worst = {w.name: w for w in a.worst}
    assert worst["qddot_0"].error < 1e-9 and worst["k"].error < 1e-9
    assert 0 < worst["q_f"].error < 1e-3
    # The worst episode's error is that episode's own check, run one at a time.
    e = worst["q_f"].episode
    q0, qdot0 = _q0_qdot0(a.rows[e], 3)
    ref = runner.run(episode_scenario(sc, q0, qdot0))
    assert {c.name: c for c in ref.checks}["q_f"].error == pytest.approx(worst["q_f"].error,
                                                                        abs=1e-12)
    # One at a time (--no-batch), the same rows' checks to 1e-9.
    c = sweep.sweep(sc, n=4, seed=3, batch=False, workers=1)
    assert c.backend == "serial"
    for r, s_ in zip(a.rows[:4], c.rows, strict=True):
        assert r.values == s_.values
        for x, y in zip(r.checks, s_.checks, strict=True):
            assert x[0] == y[0] and x[3] == y[3] and x[1] == pytest.approx(y[1], abs=1e-9)


def test_sweep_of_the_printed_law_finds_its_failures():
    sc = _short("ex2_as_printed.yaml", T=0.3, duration=1.0)
    sc = sc.model_copy(update={"sweep": load(SCENARIOS / "ex2_rpr.yaml").sweep})
    res = sweep.sweep(sc, n=10, seed=0)
    failed = {w.name for w in res.worst if not w.passed}
    assert {"q_f", "qdot_T", "rest_drift", "plan_qdot_0"} <= failed
    assert not res.passed


def test_sweep_rejects_a_qdot_bound_of_the_wrong_length():
    sc = load(SCENARIOS / "ex2_planar3r.yaml")
    sc = sc.model_copy(update={"sweep": sc.sweep.model_copy(update={"qdot_max": (1.0, 2.0)})})
    with pytest.raises(ScenarioError, match="sweep.qdot_max: expected 3 numbers, got 2"):
        sweep.sweep(sc, n=2)


def test_cli_sweep_json(cli, write_scenario):
    text = (SCENARIOS / "ex2_planar3r.yaml").read_text()
    text = text.replace("T: 1.5 ", "T: 0.3 ").replace("duration: 2.5 ", "duration: 0.35 ")
    path = write_scenario(text, name="short.yaml")
    res = cli("sweep", path, "--n", "8", "--seed", "2", "--json", "--no-log")
    assert res.code == 0, res.err
    obj = json.loads(res.out)
    assert obj["episodes"] == 8 and obj["seed"] == 2 and obj["passed"] is True
    assert [c["name"] for c in obj["checks"]] == ["q_f", "qddot_0", "qdot_T", "rest_drift",
                                              "coordinated", "tau_jump"]
    res = cli("sweep", path, "--n", "4", "--no-log")
    assert res.code == 0
    assert "sweep of 4 episodes (seed 0) passed" in res.out and res.err == ""


def test_batch_check_reads_the_warning_counter_not_lastinfo():
    # BADCTRL on actuator 0 has lastinfo 0: only the counter shows it.
    import mujoco
    from mujoco import batch as mjbatch

    from sim.errors import SimulationError
    from sim.model import build

    m = build("planar3r").model
    b = mjbatch.Batch(m, nsim=3, nthread=1, persistent=True)
    ctrl, qpos, qvel = b.bind("ctrl"), b.bind("qpos"), b.bind("qvel")
    b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    b.forward()
    ctrl[1, 0] = np.nan
    b.step(stage=mujoco.mjtStage.mjSTAGE_VEL.value)
    rows = np.zeros((1, 3, m.nu))  # one step's commands, accelerations, controls (step-major): all sane
    ends = np.array([1, 1, 1])
    with pytest.raises(SimulationError, match="episode 1: warning") as info:
        batched._check_chunk(b, qpos, qvel, rows, rows, rows, ends, 0, 1, m.opt.timestep,
                             first_row=0)
    assert info.value.warning == "BADCTRL"


def test_summaries_only_mode_keeps_memory_bounded_in_the_number_of_steps():
    # 1000 x 25,000 steps scaled down: 40 episodes, 500 and then 1,250 steps (a 1 ms
    # timestep, which the byte counts below assume; the scenario's own 0.1 ms made ten
    # times the steps, and the run ten times as long, for the same comparison). The
    # summaries-only mode keeps CHECK_EVERY steps of commands, not the trajectories
    # (which would take 40 x 1,251 x 15 floats = 6 MB here). One untraced run first makes
    # the one-time allocations (about 150 kB more at the first run than at the later
    # ones), so that the peaks compare the runs alone.
    import tracemalloc

    def episodes(duration):
        sc = _short("ex2_planar3r.yaml", T=0.3, duration=duration).with_overrides(
            {"timestep": 1e-3})
        assert sc.n_steps == round(duration / 1e-3)
        return draw_episodes(sc, _robot(sc), 40, seed=1)[2]

    batched.summaries(episodes(0.5), nthread=2)  # untraced: the one-time allocations
    peaks = {}
    for duration in (0.5, 1.25):
        exps = episodes(duration)
        tracemalloc.start()
        try:
            got = batched.summaries(exps, nthread=2)
            peaks[duration] = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert len(got) == 40 and all(np.isfinite(s.q_T).all() for s in got)
    trajectories = 40 * (int(1.25 / 1e-3) + 1) * 15 * 8  # [bytes] q, qdot, ctrl, qacc, command
    assert peaks[1.25] < trajectories / 10, peaks
    # [bytes] 2.5 times the steps, no more memory (one float a step and an episode more
    # would be 240 kB)
    assert peaks[1.25] - peaks[0.5] < 64 * 1024, peaks


class _Fields:
    """What Summaries binds from a mujoco.batch.Batch: arrays the test writes."""

    def __init__(self, nsim, nv):
        self.arrays = {k: np.zeros((nsim, nv)) for k in ("qpos", "qvel", "qacc")}

    def bind(self, name):
        return self.arrays[name]


@pytest.mark.parametrize("with_A", [True, False], ids=["A_max", "no_A_max"])
def test_summaries_kernel_agrees_with_its_numpy_form(with_A):
    """The compiled Summaries.step against numpy_step, its reference, to 1e-12: random
    states step by step, episodes arriving at rest on different steps, ties and a NaN."""
    from types import SimpleNamespace

    from sim.exercises.ex2.batched import Summaries

    rng = np.random.default_rng(3)
    nsim, nv, n_steps = 9, 3, 40
    exps = [SimpleNamespace(q0=rng.uniform(-1, 1, nv), qdot0=rng.uniform(-2, 2, nv),
                            i_T=int(rng.integers(5, 30)),
                            A_max=rng.uniform(0.5, 3, nv) if with_A else None)
            for _ in range(nsim)]
    if with_A:
        exps[2].A_max[1] = exps[2].A_max[0]
    fields = [_Fields(nsim, nv), _Fields(nsim, nv)]
    tau = rng.uniform(-5, 5, (nsim, nv))
    model = SimpleNamespace(nv=nv)
    fast = Summaries(exps, fields[0], model)
    ref = Summaries(exps, fields[1], model, compiled=False)
    for j in range(n_steps):
        state = {k: rng.uniform(-3, 3, (nsim, nv)) for k in ("qpos", "qvel", "qacc")}
        state["qacc"][2, :2] = 50.0  # a tie for the largest ratio (equal A_max below)
        if j == 20:
            state["qacc"][4, 2] = np.nan  # a diverged episode
            state["qpos"][5, 0] = np.nan
        tau = tau + rng.uniform(-0.1, 0.1, (nsim, nv))  # small jumps but at step 1
        if j == 1:
            tau[0, 1] += 3.0  # episode 0's largest jump is its first
        for f in fields:
            for k, v in state.items():
                f.arrays[k][:] = v
        fast.step(j, tau)
        ref.step(j, tau)
    a, b = fast.result(), ref.result()
    for x, y in zip(a, b, strict=True):
        for name in ("q_T", "qdot_T", "qacc_0", "drift", "peak_ratio", "coordination",
                     "tau_jump", "tau_peak"):
            np.testing.assert_allclose(getattr(x, name), getattr(y, name), rtol=0, atol=1e-12,
                                       err_msg=name)
        assert x.peak_joint == y.peak_joint
    assert a[0].tau_jump > 2.5  # the 3 of step 1, not the 0.2 of the others
    if with_A:
        assert a[2].peak_joint == 0  # the first of equals
    assert np.isnan(a[5].drift) and np.isnan(a[5].coordination)  # NaN stays NaN
