"""Many episodes: ``testbed sweep`` (its rate, its pool, Ray's cost per task) and sim.batched."""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
import yaml
from mujoco import batch as mjbatch

from sim import batched, registry, resources, runner
from sim.bench.timing import Figure, interleaved_rounds, per_round
from sim.grading import variants
from sim.model import build
from sim.scenario import load
from sim.sweep import backends
from sim.sweep.run import sweep

SCENARIOS = resources.scenarios()


def sweep_rate(scenario_file: Path, *, n: int, target_s_per_1000: float = 60.0) -> list[Figure]:
    """Episodes per second of ``testbed sweep``, and the open-loop batched floor."""
    scenario = load(scenario_file)
    result = sweep(scenario, n=n, seed=0)
    robot = build(scenario.robot, scenario.robot_params, timestep=scenario.timestep,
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
        Figure("sweep_over_open_loop_floor", result.wall_time / floor, 3.0, "x", floor=1.0,
               detail=f"open-loop batched floor {floor:.1f} s for the same {n} episodes"),
    ]


def sweep_pool_speedup(scenario_file: Path, *, n: int, workers: int = 2,
                       target: float = 1.8) -> Figure:
    """The local process pool's speed-up over one worker, on the same episodes.

    The pool's time includes starting its processes, as a sweep's does.
    """
    scenario = load(scenario_file)
    c0 = os.times()
    serial = sweep(scenario, n=n, seed=0, workers=1, batch=False)
    c1 = os.times()
    # The cores one worker kept busy: below 1, other jobs hold the cores, and a pool can
    # get no more than is free.
    busy = (c1.user + c1.system - c0.user - c0.system) / serial.wall_time
    pool = sweep(scenario, n=n, seed=0, workers=workers, batch=False)
    return Figure("sweep_pool_speedup", serial.wall_time / pool.wall_time, target, "x",
                  better="higher",
                  detail=f"{n} episodes of {scenario.name}: 1 worker {serial.wall_time:.1f} s "
                         f"({busy:.2f} of a core), a pool of {workers} {pool.wall_time:.1f} s; "
                         f"load average {os.getloadavg()[0]:.1f}")


def ray_task_overhead(*, n_tasks: int, target_ms: float = 5.0) -> list[Figure]:
    """Ray's cost per task (an empty one, after a warm-up), and a local Ray's start."""
    try:
        import ray
    except ImportError:
        return []

    t0 = time.perf_counter()
    started = backends.start_ray(address=None, workers=2)
    start = time.perf_counter() - t0
    try:
        @ray.remote(num_cpus=1)
        def nothing(i: int) -> int:
            return i

        ray.get([nothing.remote(i) for i in range(20)])  # the workers are up
        t0 = time.perf_counter()
        ray.get([nothing.remote(i) for i in range(n_tasks)])
        per_task = (time.perf_counter() - t0) / n_tasks
    finally:
        if started:
            ray.shutdown()
    return [Figure("ray_task_overhead_ms", per_task * 1e3, target_ms, "ms",
                   detail=f"{n_tasks} empty tasks on a local Ray of 2 CPUs; its start "
                          f"{start:.1f} s")]


def batched_sweep(scenario_file: Path, *, n: int, rounds: int, target: float = 1.5,
                  n_loop: int = 10, nthread: int = 0) -> list[Figure]:
    """The closed loop of n episodes in one batch (sim.batched) over the open-loop floor.

    The episodes are the scenario and n - 1 of ``testbed grade``'s hidden variants
    (seed 0), their Experiments built once beforehand (a sweep keeps them for the
    checks). The closed loop is ``sim.batched.run_experiments``: the law across
    episodes, the recording of every field, the Trajectory objects. The floor steps the
    same episodes (same models, initial states and step counts) in the same kind of
    persistent Batch, with the controls the closed loop applied replayed open loop: the
    same physics, no law, no recording. For reference, the one-at-a-time loop
    (sim.loop, with its recording) runs the first ``n_loop`` episodes. Interleaved over
    ``rounds``; medians.
    """
    scenario = load(scenario_file)
    drawn = variants.draw(yaml.safe_load(scenario_file.read_text()), scenario, n=n - 1, seed=0)
    experiments = [registry.create(sc, runner.build_robot(sc)) for sc in drawn.scenarios]
    trajs = batched.run_experiments(experiments, nthread=nthread)  # warm-up; ctrl to replay
    models = [e.robot.model for e in experiments]
    ends = np.array([tr.n_steps for tr in trajs])
    n_steps = int(ends.max())
    U = np.zeros((n_steps, n, models[0].nu))
    for e, tr in enumerate(trajs):
        U[: ends[e], e] = tr.ctrl
    del trajs
    b = mjbatch.Batch(models[0], nsim=n, nthread=nthread, persistent=True)
    b.set_models(models)
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    q0 = np.array([e.q0 for e in experiments])
    v0 = np.array([e.qdot0 for e in experiments])
    changes = set(ends.tolist())

    def floor() -> None:
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        qpos[:] = q0
        qvel[:] = v0
        b.forward()
        ids = None
        for j in range(n_steps):
            if j in changes:
                active = np.flatnonzero(ends > j)
                ids = None if len(active) == n else active
            ctrl[:] = U[j]
            b.step(ids=ids)

    # The one-at-a-time loop (sim.loop.Simulation.run, as testbed run) on a few episodes.
    few = [runner.prepare(sc) for sc in drawn.scenarios[:n_loop]]

    def loop() -> None:
        for p in few:
            exp = p.experiment
            p.simulation.reset(exp.q0, exp.qdot0)
            p.simulation.run(exp.controller, int(round(exp.duration / p.scenario.timestep)),
                             probes=exp.probes)

    times = interleaved_rounds({"closed": lambda: batched.run_experiments(experiments,
                                                                         nthread=nthread),
                                "floor": floor,
                                "loop": loop}, rounds)
    t = {k: statistics.median(v) for k, v in times.items()}
    # Round by round: the closed loop and its floor a second apart share the machine's
    # spell (its L3 cache is the host's, and the two differ by a third between runs).
    ratios = per_round(times, lambda closed, floor: closed / floor, "closed", "floor")
    ratio = statistics.median(ratios)
    ms = {k: v / n * 1e3 for k, v in t.items()}
    ms["loop"] = t["loop"] / len(few) * 1e3
    name = scenario.name
    steps = f"{int(ends.min())}-{n_steps}" if ends.min() != n_steps else f"{n_steps}"
    return [
        Figure(f"batched_sweep_ms_per_episode_{name}", ms["closed"], None, "ms",
               detail=f"{n} episodes x {steps} steps in {t['closed']:.2f} s, closed loop "
                      f"in one batch (law across episodes, every field recorded); the "
                      f"one-at-a-time loop {ms['loop']:.2f} ms/episode ({len(few)} of them)"),
        Figure(f"batched_sweep_over_open_loop_floor_{name}", ratio, target,
               "x", floor=1.0, detail=f"median over {rounds} rounds of the round's ratio; closed "
                           f"loop {ms['closed']:.2f} ms/episode, open-loop batched floor "
                           f"{ms['floor']:.2f} ms/episode (medians; the same episodes, the "
                           f"applied ctrl replayed); per round "
                           + ", ".join(f"{r:.2f}" for r in ratios)),
    ]
