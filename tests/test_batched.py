"""The batched path (sim.batched) against the one-at-a-time loop, to 1e-9.

Each exercise's scenarios, at seeded perturbations of their initial state, parameters,
obstacle and timing, run together in one batch; every recorded field of every episode
(t, q, qdot, ctrl, qacc, command, each signal) matches sim.runner.run of the same
scenario, and the exercise's checks give the same verdicts and errors. Wrong batched
laws (a flipped null-space term, a flipped F) make the same comparison fail.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from sim import batched, runner
from sim.errors import SimulationError
from sim.loop import Trajectory
from sim.scenario import Scenario, load, parse
from tests.conftest import ROOT, SCENARIOS

FIELDS = ("t", "q", "qdot", "ctrl", "qacc", "command")
ATOL = 1e-9


def _switching() -> Scenario:
    """Law [ii] near joint 1, which links 1 and 2 pass in turn: finite differences."""
    doc = yaml.safe_load((SCENARIOS / "ex1_avoid_ii.yaml").read_text())
    doc["obstacle"] = {"center": [0.1, 0.4], "radius": 0.05}
    doc["task"].pop("max_tracking_error")
    doc["duration"] = 1.0
    return parse(doc, source="switch.yaml")


def _perturbed(sc: Scenario, seed: int, n: int = 3) -> list[Scenario]:
    """The scenario and n seeded variants of it (initial state, masses, obstacle, T, AB)."""
    rng = np.random.default_rng(seed)
    out = [sc]
    for _ in range(n):
        ov: dict = {}
        if sc.model == "rpr":
            ov["initial.q"] = (np.array(sc.initial.q) + rng.uniform(-0.03, 0.03, 3)).tolist()
            ov["params.m3"] = float(rng.uniform(4.0, 6.0))
            ov["params.l3"] = float(rng.uniform(0.45, 0.55))
            ov["task.pdot_d"] = (np.array(sc.task.pdot_d) * rng.uniform(0.9, 1.1)).tolist()
            ov["controller.kp"] = float(sc.controller.kp + rng.uniform(0.0, 5.0))
            if sc.obstacle is not None and sc.obstacle.outcome is None:
                ov["obstacle.center"] = (np.array(sc.obstacle.center)
                                         + rng.uniform(-0.01, 0.01, 2)).tolist()
        elif sc.model == "pr_segment":
            ov["params.A"] = (np.array(sc.params["A"]) + rng.uniform(-0.05, 0.05, 2)).tolist()
            ov["params.m2"] = float(rng.uniform(7.0, 9.0))
            ov["params.L"] = float(rng.uniform(0.98, 1.05))
            ov["controller.T"] = T = round(float(sc.controller.T * rng.uniform(0.8, 1.0)), 2)
            # Another duration: the batch steps each episode to its own end.
            ov["duration"] = round(T + float(rng.uniform(0.0, 0.3)), 2)
        else:  # planar3r
            ov["initial.qdot"] = (np.array(sc.initial.qdot) * rng.uniform(0.7, 1.0)).tolist()
            ov["params.m"] = (np.array(sc.params.get("m", [3.0, 2.0, 1.0]))
                              * rng.uniform(0.8, 1.2, 3)).tolist()
        out.append(sc.with_overrides(ov))
    return out


def assert_same(got: Trajectory, want: Trajectory, *, atol: float = ATOL) -> None:
    """Every recorded field of two trajectories, to ``atol``."""
    assert got.timestep == want.timestep
    for f in FIELDS:
        a, b = getattr(got, f), getattr(want, f)
        assert a.shape == b.shape, f
        np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=f)
    assert list(got.signals) == list(want.signals)
    for k, v in want.signals.items():
        assert got.signals[k].shape == v.shape, k
        np.testing.assert_allclose(got.signals[k], v, rtol=0, atol=atol, err_msg=k)


def _check_against_loop(scenarios: list[Scenario]) -> list[Trajectory]:
    trajs = batched.trajectories(scenarios, nthread=2)
    assert len(trajs) == len(scenarios)
    for sc, tr in zip(scenarios, trajs, strict=True):
        ref = runner.run(sc)
        assert_same(tr, ref.trajectory)
        checks = runner.prepare(sc).experiment.checks(tr)
        assert [c.name for c in checks] == [c.name for c in ref.checks]
        assert [c.passed for c in checks] == [c.passed for c in ref.checks]
        for a, b in zip(checks, ref.checks, strict=True):
            assert a.error == pytest.approx(b.error, abs=ATOL, nan_ok=True), a.name
    return trajs


@pytest.mark.parametrize("name", ["ex1_i", "ex1_ii", "ex1_avoid_i", "ex1_avoid_ii"])
def test_exercise_1_matches_the_loop(name):
    scs = _perturbed(load(SCENARIOS / f"{name}.yaml"), seed=3)
    _check_against_loop(scs)


def test_exercise_1_at_switches_of_the_closest_link_matches_the_loop():
    # The footnote-2 fallback (central differences) runs for the episodes that switch.
    trajs = _check_against_loop(_perturbed(_switching(), seed=4, n=2))
    assert all(tr.signals["fd_fallback"].sum() > 0 for tr in trajs)


@pytest.mark.parametrize("name", ["ex3", "ex3_q2_cubic", "ex3_as_printed"])
def test_exercise_3_matches_the_loop(name):
    _check_against_loop(_perturbed(load(SCENARIOS / f"{name}.yaml"), seed=5))


def test_exercise_3_recorder_writes_the_rows_of_the_generic_copies(monkeypatch):
    # Episodes.recorder (two kernels a step) in place of sim.batched's copies and the
    # signals' reads: the same trajectories, every field and signal to 1e-12.
    from sim.exercises.ex3.batched import Episodes

    scs = [sc.with_overrides({"duration": round(sc.duration / 8, 3),
                              "controller.T": round(sc.controller.T / 8, 3)})
           for sc in _perturbed(load(SCENARIOS / "ex3.yaml"), seed=8)]
    made = []
    real = Episodes.recorder
    monkeypatch.setattr(Episodes, "recorder", lambda self, *a: made.append(1) or real(self, *a))
    fast = batched.trajectories(scs, nthread=1)
    assert made  # the engine took the recorder
    monkeypatch.delattr(Episodes, "recorder")
    for got, want in zip(fast, batched.trajectories(scs, nthread=1), strict=True):
        assert_same(got, want, atol=1e-12)


def test_exercise_2_matches_the_loop():
    sc = load(SCENARIOS / "ex2_planar3r.yaml")
    sc = sc.model_copy(update={"duration": 0.15,
                               "controller": sc.controller.model_copy(update={"T": 0.1})})
    _check_against_loop(_perturbed(sc, seed=6))


def test_a_coarser_control_period_holds_the_command_as_the_loop_does():
    sc = load(SCENARIOS / "ex1_avoid_ii.yaml").with_overrides({"control_period": 0.002,
                                                              "duration": 0.3})
    _check_against_loop(_perturbed(sc, seed=7, n=1))


def test_mixed_exercises_come_back_in_order():
    ex1 = load(SCENARIOS / "ex1_avoid_ii.yaml").with_overrides({"duration": 0.05})
    ex3 = load(SCENARIOS / "ex3.yaml").with_overrides({"duration": 0.5, "controller.T": 0.5})
    ex1_i = load(SCENARIOS / "ex1_avoid_i.yaml").with_overrides({"duration": 0.05})
    _check_against_loop([ex1, ex3, ex1_i, ex3.with_overrides({"params.m1": 12.0})])


def _first_rows(scenarios: list[Scenario]) -> list[tuple[np.ndarray, ...]]:
    """(batched - loop) of the first step's command, torques and signals, per episode."""
    out = []
    for sc, tr in zip(scenarios, batched.trajectories(scenarios, nthread=1), strict=True):
        ref = runner.run(sc).trajectory
        out.append((tr.command[0] - ref.command[0], (tr.ctrl[0] - ref.ctrl[0]) / ref.ctrl[0],
                    *(tr.signals[k][0] - v[0] for k, v in ref.signals.items())))
    return out


@pytest.mark.parametrize("name", ["ex1_ii", "ex1_avoid_ii"])
def test_the_batched_law_and_loop_give_the_one_episode_values_at_the_same_state(name):
    # At the first step both paths see the same state: the batched law's commands and
    # signals are the one-episode law's to rounding, its torques (up to 3000 N) to
    # 1e-14 of themselves. Later steps drift apart by rounding (the 1e-9 tests above).
    scs = [sc.with_overrides({"duration": 0.003})
           for sc in _perturbed(load(SCENARIOS / f"{name}.yaml"), seed=3)]
    for command, torque, *signals in _first_rows(scs):
        np.testing.assert_allclose(command, 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(torque, 0.0, rtol=0, atol=1e-14)
        for s in signals:
            np.testing.assert_allclose(s, 0.0, rtol=0, atol=1e-12)


def test_a_wrong_torque_of_the_batched_loop_is_caught_at_the_first_step(monkeypatch):
    from sim.actuation import BatchedVelocityLoop

    class Slower(BatchedVelocityLoop):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.kv = self.kv * (1.0 + 1e-12)  # a bandwidth off in its 12th digit

    sc = load(SCENARIOS / "ex1_avoid_ii.yaml").with_overrides({"duration": 0.003})
    monkeypatch.setattr("sim.exercises.ex1.batched.BatchedVelocityLoop", Slower)
    (_, torque, *_), = _first_rows([sc])
    assert np.abs(torque).max() > 1e-14


# --- the comparison fails for a wrong batched law ------------------------------------


def test_a_flipped_null_space_term_is_caught(monkeypatch):
    from controllers.obstacle_avoidance import BatchedObstacleAvoidance

    class Flipped(BatchedObstacleAvoidance):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.alpha = -self.alpha  # - alpha (I - J_M# J) grad H

    sc = load(SCENARIOS / "ex1_avoid_ii.yaml").with_overrides({"duration": 0.05})
    ref = runner.run(sc).trajectory
    assert_same(batched.trajectories([sc])[0], ref)
    monkeypatch.setattr("sim.exercises.ex1.batched.BatchedObstacleAvoidance", Flipped)
    with pytest.raises(AssertionError, match="Mismatched elements"):
        assert_same(batched.trajectories([sc])[0], ref)


def test_a_flipped_F_is_caught(monkeypatch):
    from controllers.constrained_inverse_dynamics import BatchedConstrainedInverseDynamics

    class Flipped(BatchedConstrainedInverseDynamics):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.printed = not self.printed  # F = (+a2, 1/dy): the printed sign (E11)

    sc = load(SCENARIOS / "ex3.yaml").with_overrides({"duration": 0.02, "controller.T": 0.02})
    ref = runner.run(sc).trajectory
    monkeypatch.setattr("sim.exercises.ex3.batched.BatchedConstrainedInverseDynamics", Flipped)
    with pytest.raises(AssertionError, match="Mismatched elements"):
        assert_same(batched.trajectories([sc])[0], ref)


def test_a_wrong_normal_force_is_caught(monkeypatch):
    from sim.exercises.ex3 import batched as ex3

    sc = load(SCENARIOS / "ex3.yaml").with_overrides({"duration": 0.02, "controller.T": 0.02})
    ref = runner.run(sc).trajectory
    real = ex3.lambda_weights
    # The guide's column with the sign of P's (the connect's two sides confused).
    monkeypatch.setattr(ex3, "lambda_weights",
                        lambda *a, **kw: real(*a, **kw)._replace(w_s=-real(*a, **kw).w_s))
    with pytest.raises(AssertionError, match="normal_force"):
        assert_same(batched.trajectories([sc])[0], ref)


# --- what has a batched form ------------------------------------------------------------


def test_supports_the_exam_laws_only():
    sc = load(SCENARIOS / "ex1_avoid_ii.yaml")
    assert batched.supports(sc)
    assert batched.supports(sc, "controllers.obstacle_avoidance:ObstacleAvoidance")
    from controllers.obstacle_avoidance import ObstacleAvoidance

    assert batched.supports(sc, ObstacleAvoidance)
    user = str(ROOT / "tests" / "laws" / "ex1.py") + ":Law"
    assert not batched.supports(sc, user)
    assert not batched.supports(sc, "controllers.min_energy_velocity:MinEnergyVelocity")
    named = sc.model_copy(update={"controller": sc.controller.model_copy(
        update={"law": "controllers.obstacle_avoidance:ObstacleAvoidance"})})
    assert batched.supports(named)
    for name in ("ex1_i", "ex2_planar3r", "ex3", "ex3_q2_cubic"):
        assert batched.supports(load(SCENARIOS / f"{name}.yaml"))
    # Joint-limit forces would mix with the line's in qfrc_constraint.
    ranged = load(SCENARIOS / "ex3.yaml").with_overrides(
        {"params.joint_range": {"q1": [-5.0, 5.0]}})
    assert not batched.supports(ranged)
    with pytest.raises(ValueError, match="no batched form"):
        batched.trajectories([sc, ranged])
    with pytest.raises(ValueError, match="no batched form"):
        batched.trajectories([sc], law=user)


def test_a_diverging_episode_is_named():
    good = load(SCENARIOS / "ex1_avoid_i.yaml").with_overrides({"duration": 0.3})
    bad = load(ROOT / "tests" / "data" / "diverge.yaml")
    with pytest.raises(SimulationError, match="episode 1:") as info:
        batched.trajectories([good, bad, good])
    assert info.value.warning
    with pytest.raises(SimulationError) as loop:
        runner.run(bad)
    # Within the chunk of steps the batch checks at once, at the loop's failing step.
    assert info.value.step == loop.value.step
