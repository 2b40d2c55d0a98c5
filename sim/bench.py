"""Benchmarks: each figure a ratio against a bare ``mj_step`` loop measured in the same run.

Timings are interleaved (bare, measured, bare, measured, ...) and repeated; each figure is
the median over rounds. It is a measurement, not a test: ``testbed bench`` exits 0
whether or not a target is met, and prints each figure beside its target.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from sim import runner
from sim.scenario import load

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


@dataclass(frozen=True)
class Figure:
    """One measured figure and its target.

    Attributes:
        name: identifier (``closed_loop_ratio_ex1``...).
        value: the measurement.
        target: the bound it should meet.
        unit: what value is in ("x" for ratios).
        better: "lower" or "higher".
        detail: how it was measured (the two timings).
    """

    name: str
    value: float
    target: float
    unit: str
    better: str = "lower"
    detail: str = ""

    @property
    def met(self) -> bool:
        """Whether the target is met."""
        return self.value <= self.target if self.better == "lower" else self.value >= self.target

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "value": self.value, "target": self.target, "unit": self.unit,
                "better": self.better, "met": self.met, "detail": self.detail}


def interleaved(fns: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Median wall time [s] of each callable over ``rounds`` interleaved rounds."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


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
    return Figure(name, t["controlled"] / t["bare"], target, "x",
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
    import tempfile

    from sim import recording

    scenario = load(scenario_file)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        t = interleaved({"unlogged": lambda: runner.run(scenario),
                         "logged": lambda: recording.record(runner.run(scenario), path)}, rounds)
    return Figure(f"logging_overhead_{scenario.name}", (t["logged"] - t["unlogged"]) / t["unlogged"],
                  target, "x", detail=f"run {t['unlogged'] * 1e3:.1f} ms, run + recording "
                                      f"{t['logged'] * 1e3:.1f} ms ({scenario.n_steps} steps)")


def gym_overhead(env_id: str, *, n_steps: int, rounds: int, target: float = 2.0) -> Figure:
    """env.step minus the bare controlled step with the same command, in microseconds.

    The bare step is the environment's own controller on the same action, then mj_step2
    and mj_step1, as Simulation.step does, without the gymnasium API around it.
    """
    import gymnasium

    import sim  # noqa: F401 (registers the environments)
    from sim.envs.base import TestbedEnv

    env = gymnasium.make(env_id)
    raw = env.unwrapped
    assert isinstance(raw, TestbedEnv)
    action = np.zeros(raw.action_space.shape)
    m, d = raw.model, raw.data
    raw.reset(seed=0)
    raw._apply_action(action)
    command = raw.command  # the env's own controller (e.g. the velocity loop) on that action
    step1, step2 = mujoco.mj_step1, mujoco.mj_step2

    def bare() -> None:
        env.reset(seed=0)
        for _ in range(n_steps):
            command(m, d)
            step2(m, d)
            step1(m, d)

    def stepped() -> None:
        env.reset(seed=0)
        for _ in range(n_steps):
            env.step(action)

    t = interleaved({"bare": bare, "env": stepped}, rounds)
    extra = (t["env"] - t["bare"]) / n_steps * 1e6
    return Figure(f"gym_overhead_us_{env_id.split('/')[-1]}", extra, target, "us",
                  detail=f"env.step {t['env'] / n_steps * 1e6:.2f} us, controlled step "
                         f"{t['bare'] / n_steps * 1e6:.2f} us")


def sweep_rate(scenario_file: Path, *, n: int, target_s_per_1000: float = 60.0) -> list[Figure]:
    """Episodes per second of ``testbed sweep``, and the open-loop batched floor."""
    from mujoco import batch as mjbatch

    from sim import sweep
    from sim.model import build

    scenario = load(scenario_file)
    result = sweep.sweep(scenario, n=n, seed=0)
    robot = build(scenario.model, scenario.robot_params, timestep=scenario.timestep,
                  integrator=scenario.integrator)
    b = mjbatch.Batch(robot.model, nsim=n, nthread=0, persistent=True)
    b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    t0 = time.perf_counter()
    for _ in range(scenario.n_steps):
        b.step()
    floor = time.perf_counter() - t0
    rate = n / result.wall_time
    return [
        Figure("sweep_episodes_per_s", rate, 1000.0 / target_s_per_1000, "1/s", better="higher",
               detail=f"{n} episodes x {scenario.n_steps} steps in {result.wall_time:.1f} s; "
                      f"1000 episodes: {1000 / rate:.0f} s"),
        Figure("sweep_over_open_loop_floor", result.wall_time / floor, 3.0, "x",
               detail=f"open-loop batched floor {floor:.1f} s for the same {n} episodes"),
    ]


def symbolic_derivation(target_s: float = 5.0) -> list[Figure]:
    """Cold derivation of each exam robot (sympy, no cache) and its warm load from the cache."""
    import tempfile

    from sim import symbolic
    from sim.symbolic import cache

    figures = []
    with tempfile.TemporaryDirectory() as tmp:
        previous = os.environ.get(cache.ENV)
        os.environ[cache.ENV] = tmp
        try:
            for name in symbolic.DESCRIPTIONS:
                symbolic._MEMO.clear()
                cold = symbolic.derive(name)  # empty cache folder: derived, then stored
                symbolic._MEMO.clear()
                warm = symbolic.derive(name)  # read back from the cache file
                assert not cold.cached and warm.cached
                figures.append(Figure(f"symbolic_derive_cold_s_{name}", cold.seconds, target_s, "s",
                                      detail=f"warm (from the cache) {warm.seconds * 1e3:.0f} ms"))
        finally:
            symbolic._MEMO.clear()
            if previous is None:
                os.environ.pop(cache.ENV, None)
            else:
                os.environ[cache.ENV] = previous
    return figures


def run_all(*, quick: bool = False) -> dict[str, Any]:
    """Every figure of the benchmark, with the machine it ran on."""
    rounds = 5 if quick else 9
    steps = 1000 if quick else 3000
    # Realtime factors of runs that last (a one-step scenario checks a command, not a motion).
    timed = [p for p in sorted(SCENARIOS.glob("*.yaml")) if load(p).duration >= 0.1]
    figures = [
        closed_loop_ratio(SCENARIOS / "ex1_avoid_ii.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex1"),
        closed_loop_ratio(SCENARIOS / "ex3.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex3"),
        closed_loop_ratio(SCENARIOS / "ex2_planar3r.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex2"),
        logging_overhead(SCENARIOS / "ex3.yaml", rounds=5),
        logging_overhead(SCENARIOS / "ex1_avoid_ii.yaml", rounds=5),
        gym_overhead("testbed/StopToRest-v0", n_steps=steps, rounds=rounds),
        gym_overhead("testbed/PRSegment-v0", n_steps=steps, rounds=rounds),
        gym_overhead("testbed/RPRVelocity-v0", n_steps=steps, rounds=rounds),
        *sweep_rate(SCENARIOS / "ex2_planar3r.yaml", n=100 if quick else 1000),
    ]
    figures += [realtime_factor(path, rounds=3) for path in timed]
    figures += grading_figures(quick=quick)
    figures += symbolic_derivation()
    return {"machine": machine(), "quick": quick, "figures": [f.as_dict() for f in figures]}


def grading_figures(*, quick: bool) -> list[Figure]:
    """Figures of ``testbed grade``: the per-step round trip, and a grade's time.

    The round trip to the law process of a constant law; a grade's runs with the law
    apart against the same runs in-process (target: at most 2x).
    """
    from sim.grading import bench as grading

    calls = 2000 if quick else 20000
    rt = grading.round_trip(SCENARIOS / "ex3.yaml", n_calls=calls, rounds=5)
    figures = [Figure("grade_round_trip_us", rt["apart"], 5.0, "us",
                      detail=f"a constant law's call apart (state out, its mj_forward "
                             f"{rt['forward']:.2f} us, command back) vs {rt['here']:.2f} us "
                             "in-process")]
    for name, law, n in (
            ("ex3", "controllers.constrained_inverse_dynamics:ConstrainedInverseDynamics", 2),
            ("ex2_planar3r", "controllers.stop_to_rest:StopToRest", 1)):
        t = grading.grade_ratio(SCENARIOS / f"{name}.yaml", law, n=n if quick else 4 * n,
                                rounds=1 if quick else 3)
        figures.append(Figure(f"grade_time_ratio_{name}", t["apart"] / t["here"], 2.0, "x",
                              detail=f"{t['apart']:.2f} s apart (law process start "
                                     f"{t['start']:.2f} s) vs {t['here']:.2f} s in-process"))
    return figures


def format_figures(out: dict[str, Any]) -> str:
    """A text table of the figures and their targets."""
    rows = [("figure", "value", "target", "met", "how")]
    for f in out["figures"]:
        sign = "<=" if f["better"] == "lower" else ">="
        rows.append((f["name"], f"{f['value']:.3g} {f['unit']}", f"{sign} {f['target']:g}",
                     "yes" if f["met"] else "NO", f["detail"]))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join([*(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)), r[4]])
             for r in rows]
    m = out["machine"]
    lines.append(f"machine: {m['processor']}, {m['cpus']} CPUs, Python {m['python']}, "
                 f"MuJoCo {m['mujoco']}")
    return "\n".join(lines)


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    return {"machine": platform.machine(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__}
