"""The one stepping loop against a bare mj_step: a law's step, a run's realtime factor, recording."""

from __future__ import annotations

import tempfile
from pathlib import Path

import mujoco

from sim import runner
from sim.bench.timing import Figure, interleaved
from sim.scenario import load


def closed_loop_ratio(scenario_file: Path, *, n_steps: int, rounds: int, name: str,
                      target: float = 4.0) -> Figure:
    """(controller + physics step) over a bare mj_step, on the scenario's model and state.

    At most the scenario's own number of steps: past its duration a law may meet states
    the scenario never reaches (exercise 1 [ii] then switches to finite differences).
    """
    scenario = load(scenario_file)
    n_steps = min(n_steps, scenario.n_steps)
    prepared = runner.prepare(scenario)
    sim, controller = prepared.simulation, prepared.experiment.controller
    m, d = sim.model, sim.data
    q0, v0 = prepared.experiment.q0, prepared.experiment.qdot0
    step, step1, step2 = mujoco.mj_step, mujoco.mj_step1, mujoco.mj_step2

    def bare() -> None:
        sim.reset(q0, v0)
        for _ in range(n_steps):
            step(m, d)

    def controlled() -> None:
        sim.reset(q0, v0)
        controller.reset(m, d)
        for _ in range(n_steps):
            controller(m, d)
            step2(m, d)
            step1(m, d)

    t = interleaved({"bare": bare, "controlled": controlled}, rounds)
    per = {k: v / n_steps * 1e6 for k, v in t.items()}
    return Figure(name, t["controlled"] / t["bare"], target, "x", floor=1.0,
                  detail=f"controlled {per['controlled']:.2f} us/step, "
                         f"bare mj_step {per['bare']:.2f} us/step")


def realtime_factor(scenario_file: Path, *, rounds: int) -> Figure:
    """Simulated time over wall time of ``testbed run`` (without recording)."""
    scenario = load(scenario_file)
    t = interleaved({"run": lambda: runner.run(scenario)}, rounds)["run"]
    return Figure(f"realtime_factor_{scenario.name}", scenario.duration / t, 1.0, "x", better="higher",
                  detail=f"{scenario.duration:g} s simulated in {t * 1e3:.1f} ms")


def logging_overhead(scenario_file: Path, *, rounds: int, target: float = 0.5) -> Figure:
    """(logged run - unlogged run) / unlogged run: the cost of the rerun recording."""
    from sim import recording  # rerun, for this figure alone

    scenario = load(scenario_file)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        t = interleaved({"unlogged": lambda: runner.run(scenario),
                         "logged": lambda: recording.record(runner.run(scenario), path)}, rounds)
    return Figure(f"logging_overhead_{scenario.name}", (t["logged"] - t["unlogged"]) / t["unlogged"],
                  target, "x", detail=f"run {t['unlogged'] * 1e3:.1f} ms, run + recording "
                                      f"{t['logged'] * 1e3:.1f} ms ({scenario.n_steps} steps)")
