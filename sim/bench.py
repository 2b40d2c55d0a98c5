"""Benchmarks: each figure a ratio against a bare ``mj_step`` loop measured in the same run.

Timings are interleaved (bare, measured, bare, measured, ...) and repeated; each figure is
the median over rounds (the environments' overheads and the vector speedups: the median
of the per-round differences or ratios). It is a measurement, not a test: ``testbed
bench`` exits 0 whether or not a target is met, and prints each figure beside its target.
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

from sim import resources, runner
from sim.scenario import load

SCENARIOS = resources.scenarios()


@dataclass(frozen=True)
class Figure:
    """One measured figure and its target.

    Attributes:
        name: identifier (``closed_loop_ratio_ex1``...).
        value: the measurement.
        target: the bound it should meet; None for a reference (the peer's figure).
        unit: what value is in ("x" for ratios).
        better: "lower" or "higher".
        detail: how it was measured (the two timings).
        floor: the best value any implementation can reach, in the figure's unit (1 for
            a ratio over its physics floor: no law, no recording costs nothing); None
            where there is none.
    """

    name: str
    value: float
    target: float | None
    unit: str
    better: str = "lower"
    detail: str = ""
    floor: float | None = None

    @property
    def met(self) -> bool:
        """Whether the target is met (a reference has none: True)."""
        if self.target is None:
            return True
        return self.value <= self.target if self.better == "lower" else self.value >= self.target

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "value": self.value, "floor": self.floor,
                "target": self.target, "unit": self.unit, "better": self.better,
                "met": self.met, "detail": self.detail}


def interleaved_rounds(fns: dict[str, Callable[[], object]], rounds: int) -> dict[str, list[float]]:
    """Wall times [s] of each callable in each of ``rounds`` interleaved rounds."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return times


def interleaved(fns: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Median wall time [s] of each callable over ``rounds`` interleaved rounds."""
    return {k: statistics.median(v) for k, v in interleaved_rounds(fns, rounds).items()}


def paired_median(times: dict[str, list[float]], of: Callable[..., float], *names: str) -> float:
    """Median over rounds of ``of(t_a, t_b, ...)``, the named timings of one round each.

    A figure made of two timings (a difference, a ratio) is taken round by round, from
    timings a few hundred milliseconds apart, so that a slow spell of a shared machine
    moves both: steadier than the figure of the two medians.
    """
    return statistics.median(of(*row) for row in zip(*(times[n] for n in names), strict=True))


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


PEER = "InvertedPendulum-v5"  # Gymnasium's MuJoCo environment the step overhead is set against


def _exam_actions(env: Any, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The exam's law along the scenario, as actions of ``env``'s space and their ctrl.

    The law (torques, or q'_r for RPRVelocity) runs through a physical-action copy of
    the environment; its commands are then mapped into ``env``'s action space, and one
    run of ``env`` on them records the ctrl MuJoCo applied in each step.

    Returns:
        actions (n, na) and ctrl (n, nu).
    """
    import gymnasium

    raw: Any = env.unwrapped
    physical: Any = gymnasium.make(raw.spec.id, action_space="physical").unwrapped
    physical.reset(seed=0)
    m, d = physical.model, physical.data
    exp = physical.experiment
    velocity = getattr(exp, "law", None) is not None and raw.spec.id.endswith("RPRVelocity-v0")
    law = exp.law if velocity else exp.controller
    law.reset(m, d)
    commands = []
    for _ in range(n_steps):
        if velocity:
            u = np.array(law(m, d), dtype=np.float64)
        else:
            law(m, d)
            u = d.ctrl.copy()
        commands.append(u)
        physical.step(u)
    u = np.array(commands)
    mid = (raw.command_low + raw.command_high) / 2
    half = (raw.command_high - raw.command_low) / 2
    actions = ((u - mid) / half).astype(raw.action_space.dtype) if raw.action_mode == "normalized" else u
    env.reset(seed=0)
    ctrl = np.empty((n_steps, raw.model.nu))
    for k in range(n_steps):
        env.step(actions[k])
        ctrl[k] = raw.data.ctrl
    return actions, ctrl


def _peer_actions(peer: Any, n_steps: int) -> list[np.ndarray]:
    """The actions of a PD balance of the peer's pole, from its reset(seed=0).

    a = 0.5 x + 10 theta + xdot + thetadot (within the peer's +/- 3) keeps the pole up
    over the n steps, so that the peer is timed in an episode, as the testbed's
    environments are under the exam's law (with a zero action the pole falls within a
    second, the episode terminates, and the steps after it press the pole on its joint
    limit). Replayed from the same reset, the actions give the same states.
    """
    obs, _ = peer.reset(seed=0)
    space = peer.unwrapped.action_space
    actions = []
    for _ in range(n_steps):
        x, theta, xdot, thetadot = obs.tolist()
        u = min(max(0.5 * x + 10.0 * theta + xdot + thetadot, -3.0), 3.0)
        a = np.array([u], dtype=space.dtype)
        obs, _, terminated, _, _ = peer.step(a)
        if terminated:
            raise RuntimeError(f"the bench's PD balance let {PEER}'s pole fall")
        actions.append(a)
    return actions


def gym_overheads(*, n_steps: int, rounds: int) -> list[Figure]:
    """env.step minus the environment's own MuJoCo steps [us], peer and testbed side by side.

    For each environment, in the same interleaved rounds: n steps of ``env.step`` (through
    gymnasium.make's wrappers) and the same n steps of bare physics, each a copy of the
    ctrl that env.step applied followed by the environment's mj_step calls (the peer's
    ``mj_step(nstep=frame_skip)``; mj_step2 and mj_step1 for the testbed's loop). The
    testbed's environments run the exam's law as normalized actions; the peer a PD
    balance of its pole (_peer_actions), so that both are timed within an episode. The
    peer's TimeLimit wrapper is removed, so that both have the same wrappers
    (OrderEnforcing, PassiveEnvChecker). What an env.step computes beyond its steps is
    overhead on both sides: the peer's mj_rnePostConstraint, PRSegment's normal force,
    RPRVelocity's velocity loop. Targets: the peer's overhead for StopToRest and
    PRSegment, twice it for RPRVelocity.
    """
    import gymnasium
    from gymnasium.wrappers import TimeLimit

    from sim.envs import environments  # importing it registers the environments

    fns: dict[str, Callable[[], object]] = {}
    counts: dict[str, int] = {}

    peer = gymnasium.make(PEER)
    if isinstance(peer, TimeLimit):
        peer = peer.env
    p_raw: Any = peer.unwrapped
    p_m, p_d = p_raw.model, p_raw.data
    p_actions = _peer_actions(peer, n_steps)
    p_rows = [a.astype(np.float64).data for a in p_actions]
    skip = p_raw.frame_skip

    def peer_bare() -> None:
        peer.reset(seed=0)
        ctrl = p_d.ctrl.data
        for row in p_rows:
            ctrl[:] = row
            mujoco.mj_step(p_m, p_d, nstep=skip)

    def peer_env() -> None:
        peer.reset(seed=0)
        for a in p_actions:
            peer.step(a)

    fns[f"{PEER} bare"], fns[f"{PEER} env"] = peer_bare, peer_env
    counts[PEER] = n_steps

    def timers(env_id: str) -> tuple[Callable[[], None], Callable[[], None], int]:
        env = gymnasium.make(env_id)
        raw: Any = env.unwrapped
        n = min(n_steps, raw.scenario.n_steps // raw.sim.steps_per_control)
        actions, ctrl_rows = _exam_actions(env, n)
        m, d = raw.model, raw.data
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        spc = raw.sim.steps_per_control
        rows = [r.data for r in ctrl_rows]
        acts = list(actions)

        def bare() -> None:
            env.reset(seed=0)
            ctrl = d.ctrl.data
            for row in rows:
                ctrl[:] = row
                for _ in range(spc):
                    step2(m, d)
                    step1(m, d)

        def stepped() -> None:
            env.reset(seed=0)
            for a in acts:
                env.step(a)

        return bare, stepped, n

    ids = list(environments())
    for env_id in ids:
        bare, stepped, n = timers(env_id)
        name = env_id.split("/")[-1]
        fns[f"{name} bare"], fns[f"{name} env"] = bare, stepped
        counts[name] = n

    times = interleaved_rounds(fns, rounds)
    t = {k: statistics.median(v) for k, v in times.items()}

    def per_step(name: str) -> tuple[float, float, float]:
        """Overhead (median over rounds of env - bare), env.step and its steps [us]."""
        n = counts[name]
        over = paired_median(times, lambda env, bare: (env - bare) / n * 1e6,
                             f"{name} env", f"{name} bare")
        return over, t[f"{name} env"] / n * 1e6, t[f"{name} bare"] / n * 1e6

    peer_over, peer_env_us, peer_bare_us = per_step(PEER)
    figures = [Figure(f"gym_overhead_us_{PEER}", peer_over, None, "us",
                      detail=f"peer: env.step {peer_env_us:.2f} us, its {skip} mj_steps "
                             f"{peer_bare_us:.2f} us")]
    for env_id in ids:
        name = env_id.split("/")[-1]
        over, env_us, bare_us = per_step(name)
        factor = 2.0 if name.startswith("RPRVelocity") else 1.0
        figures.append(Figure(f"gym_overhead_us_{name}", over, factor * peer_over, "us",
                              detail=f"env.step {env_us:.2f} us, its mj_steps {bare_us:.2f} us; "
                                     f"target {factor:g} x the peer's {peer_over:.2f} us"))
    return figures


def vector_rate(env_id: str, *, num_envs: int, n_steps: int, rounds: int,
                target: float = 5.0, floor_target: float = 0.9) -> list[Figure]:
    """Steps per second of the native vector env over SyncVectorEnv, and over its floor.

    Both step N episodes of ``env_id`` with the same zero actions (normalized), from
    the same seeded reset, interleaved over rounds, on one thread each (the batch's
    ``nthread=1``; SyncVectorEnv steps its envs one after the other); the figure is the
    median over rounds of the ratio (paired_median). The detail also gives the physics
    floor: the native env's own batch.step calls alone, and SyncVectorEnv's time over
    it, the ceiling of the speedup. The second figure, ``vector_env_over_floor_<id>``, is
    the native env's steps per second over its floor's (median over rounds of the
    ratio): what its action map, observation, reward and checks leave of the physics.
    """
    import gymnasium

    import sim.envs  # noqa: F401 (registers the environments)

    native: Any = gymnasium.make_vec(env_id, num_envs=num_envs,
                                     vectorization_mode="vector_entry_point", nthread=1)
    sync = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync")
    actions = np.zeros(native.action_space.shape, dtype=native.action_space.dtype)
    b, stage, spc = native.batch, native.stage, native.spc

    def run(env: Any) -> Callable[[], None]:
        def go() -> None:
            env.reset(seed=0)
            for _ in range(n_steps):
                env.step(actions)
        return go

    def floor() -> None:
        native.reset(seed=0)
        for _ in range(n_steps):
            b.step(nstep=spc, stage=stage)

    times = interleaved_rounds({"native": run(native), "sync": run(sync), "floor": floor}, rounds)
    rate = {k: num_envs * n_steps / statistics.median(v) for k, v in times.items()}
    speedup = paired_median(times, lambda native_t, sync_t: sync_t / native_t, "native", "sync")
    ceiling = paired_median(times, lambda floor_t, sync_t: sync_t / floor_t, "floor", "sync")
    of_floor = paired_median(times, lambda floor_t, native_t: floor_t / native_t,
                             "floor", "native")
    name = env_id.split("/")[-1]
    return [
        Figure(f"vector_env_speedup_{name}", speedup, target, "x", better="higher",
               floor=ceiling,
               detail=f"N = {num_envs}: native {rate['native']:.0f} steps/s, SyncVectorEnv "
                      f"{rate['sync']:.0f} steps/s; physics floor: batch.step alone "
                      f"{rate['floor']:.0f} steps/s, {ceiling:.2f} x SyncVectorEnv "
                      f"(no native env can beat it)"),
        Figure(f"vector_env_over_floor_{name}", of_floor, floor_target, "x", better="higher",
               floor=1.0,
               detail=f"N = {num_envs}: native {rate['native']:.0f} steps/s over batch.step "
                      f"alone {rate['floor']:.0f} steps/s (its physics floor)"),
    ]


def sweep_rate(scenario_file: Path, *, n: int, target_s_per_1000: float = 60.0) -> list[Figure]:
    """Episodes per second of ``testbed sweep``, and the open-loop batched floor."""
    from mujoco import batch as mjbatch

    from sim import sweep
    from sim.model import build

    scenario = load(scenario_file)
    result = sweep.sweep(scenario, n=n, seed=0)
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
    from sim.sweep.run import sweep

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
    from sim.sweep import backends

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


# The optional peers of the benchmark: (figures, what is imported, the extra that brings
# it). Without one, its figures are skipped and named with the extra (see missing_peers).
OPTIONAL_PEERS: tuple[tuple[str, str, str], ...] = (
    ("gym_overhead_us_*", f"gymnasium's MuJoCo environments ({PEER})", "testbed[bench]"),
    ("ray_task_overhead_ms", "ray", "testbed[cluster]"),
)


def _peer_problem(what: str) -> str | None:
    """Why the optional peer ``what`` (an entry of OPTIONAL_PEERS) is missing, or None."""
    try:
        if what.startswith("gymnasium"):
            import gymnasium

            gymnasium.make(PEER).close()  # its MuJoCo envs import imageio (gymnasium[mujoco])
        else:
            import ray  # noqa: F401
    except ImportError as exc:
        return f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # gymnasium.error.DependencyNotInstalled is not an ImportError
        if type(exc).__name__ != "DependencyNotInstalled":
            raise
        return f"{type(exc).__name__}: {exc}"
    return None


def missing_peers() -> list[dict[str, str]]:
    """The optional peers that cannot be imported here: figures, why, and the extra to install."""
    out = []
    for figures, what, extra in OPTIONAL_PEERS:
        why = _peer_problem(what)
        if why is not None:
            out.append({"figures": figures, "peer": what, "extra": extra,
                        "why": why.splitlines()[0][:200]})
    return out


def run_all(*, quick: bool = False) -> dict[str, Any]:
    """Every figure of the benchmark, with the machine it ran on.

    A figure whose optional peer is missing (OPTIONAL_PEERS) is skipped and listed under
    ``skipped`` with the extra that brings the peer.
    """
    skipped = missing_peers()
    missing = {s["figures"] for s in skipped}
    start = machine()
    rounds = 5 if quick else 9
    steps = 1000 if quick else 3000
    # Realtime factors of runs that last (a one-step scenario checks a command, not a motion).
    timed = [p for p in sorted(SCENARIOS.glob("*.yaml")) if load(p).duration >= 0.1]
    figures = [
        closed_loop_ratio(SCENARIOS / "ex1_avoid_ii.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex1", target=3.0),
        closed_loop_ratio(SCENARIOS / "ex3.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex3"),
        closed_loop_ratio(SCENARIOS / "ex2_planar3r.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex2"),
        logging_overhead(SCENARIOS / "ex3.yaml", rounds=5),
        logging_overhead(SCENARIOS / "ex1_avoid_ii.yaml", rounds=5),
        # Short rounds, many: each env's steps and its bare steps a few ms apart.
        *([] if "gym_overhead_us_*" in missing else gym_overheads(n_steps=600, rounds=15 if quick else 45)),
        *[f for env_id in ("testbed/StopToRest-v0", "testbed/PRSegment-v0", "testbed/RPRVelocity-v0")
          for f in vector_rate(env_id, num_envs=64, n_steps=50 if quick else 100,
                               rounds=5 if quick else 15)],
        *sweep_rate(SCENARIOS / "ex2_planar3r.yaml", n=100 if quick else 1000),
        *batched_sweeps(n=200, rounds=1 if quick else 3),
    ]
    figures += [realtime_factor(path, rounds=3) for path in timed]
    figures += grading_figures(quick=quick)
    # 120 episodes (12 s on one core): the pool's start (about 0.6 s: its server imports
    # MuJoCo and the exercises, then forks) is paid once, as in a real sweep.
    figures.append(sweep_pool_speedup(SCENARIOS / "sweeps" / "ex1_obstacle_centre.yaml",
                                      n=12 if quick else 120))
    if "ray_task_overhead_ms" not in missing:
        figures += ray_task_overhead(n_tasks=200 if quick else 1000)
    figures += symbolic_derivation()
    return {"machine": {**start, "loadavg_end": _loadavg()}, "quick": quick,
            "figures": [f.as_dict() for f in figures], "skipped": skipped}


def format_skipped(skipped: list[dict[str, str]]) -> str:
    """One line per missing optional peer: its figures and the extra that brings it."""
    return "\n".join(f"skipped {s['figures']}: no {s['peer']} ({s['why']}); "
                     f"pip install '{s['extra']}'" for s in skipped)


def grading_figures(*, quick: bool) -> list[Figure]:
    """Figures of ``testbed grade``: the per-step round trip, a grade's time, a class's.

    The round trip to the law process (in its sandbox) of a constant law, per
    variant-step of 20 variants in lockstep; a grade's runs (the scenario and 20 hidden
    variants, in lockstep) with the law apart against the same runs in-process (target:
    at most 1.5x), both with FILE.py laws (a module law runs trusted), and what a
    variant-step apart is made of; 300 submissions of ex3 x 20 hidden variants, measured
    on 10 (2 with --quick) and scaled (goal: 20 min).
    """
    import tempfile

    from sim.grading import bench as grading

    calls = 2000 if quick else 20000
    rt = grading.round_trip(SCENARIOS / "ex3.yaml", n_calls=calls, rounds=5, variants=20)
    figures = [Figure("grade_round_trip_us", rt["lockstep"], 5.0, "us",
                      detail=f"per variant-step of a constant law, 20 variants in lockstep "
                             f"(their states out, the worker's mj_step1 {rt['forward']:.2f} us "
                             f"each, commands back); one variant alone {rt['apart']:.1f} us "
                             f"per call; {rt['here']:.2f} us in-process")]
    import controllers.stop_to_rest  # the exam's law of ex2, graded as a student's file

    correct = resources.submissions() / "correct.py"
    with tempfile.TemporaryDirectory() as tmp:
        stop = Path(tmp) / "stop_to_rest.py"  # the law's own file: numpy and MuJoCo only
        stop.write_text(Path(controllers.stop_to_rest.__file__).read_text())
        for name, law in (("ex3", f"{correct}:Law"), ("ex2_planar3r", f"{stop}:StopToRest")):
            # A grade's runs: the scenario and 20 hidden variants (grade's default).
            t = grading.grade_ratio(SCENARIOS / f"{name}.yaml", law, n=20,
                                    rounds=1 if quick else 3)
            per = 1e6 / t["calls"]  # [us] per variant-step
            figures.append(Figure(
                f"grade_time_ratio_{name}", t["apart"] / t["here"], 1.5, "x",
                detail=f"{t['apart']:.2f} s apart (law process start {t['start']:.2f} s) vs "
                       f"{t['here']:.2f} s in-process; per variant-step "
                       f"{t['apart'] * per:.1f} us apart = judge {(t['here'] - t['law']) * per:.1f}"
                       f" + law {t['law'] * per:.1f} + state copies and the worker's mj_step1 "
                       f"{t['forward'] * per:.1f} + hand-off "
                       f"{(t['apart'] - t['here'] - t['forward']) * per:.1f}"))
    k, jobs = (2 if quick else 10), grading.cores()
    c = grading.class_minutes(SCENARIOS / "ex3.yaml", correct, submissions=k, n=20, jobs=jobs)
    figures.append(Figure("grade_class_minutes_ex3", c["minutes"], 20.0, "min",
                          detail=f"300 x (1 + 20 variants) of ex3, from {k} graded in "
                                 f"{c['seconds']:.1f} s with --jobs {jobs} "
                                 f"({c['per_submission']:.1f} s each, lowest score "
                                 f"{c['min_score']:g})"))
    return figures


def format_figures(out: dict[str, Any]) -> str:
    """A text table of the figures and their targets."""
    rows = [("figure", "value", "floor", "target", "met", "how")]
    for f in out["figures"]:
        sign = "<=" if f["better"] == "lower" else ">="
        target = "reference" if f["target"] is None else f"{sign} {f['target']:.3g}"
        met = "" if f["target"] is None else "yes" if f["met"] else "NO"
        floor = "" if f.get("floor") is None else f"{f['floor']:.3g}"
        rows.append((f["name"], f"{f['value']:.3g} {f['unit']}", floor, target, met,
                     f["detail"]))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join([*(c.ljust(w) for c, w in zip(r[:5], widths, strict=True)), r[5]])
             for r in rows]
    m = out["machine"]
    lines.append(f"machine: {m['processor']}, {m['cpus']} CPUs, Python {m['python']}, "
                 f"MuJoCo {m['mujoco']}; load average {m.get('loadavg', '?')} at the start, "
                 f"{m.get('loadavg_end', '?')} at the end; {m.get('date', '')}")
    if out.get("skipped"):
        lines.append(format_skipped(out["skipped"]))
    return "\n".join(lines)


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    return {"machine": platform.machine(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "loadavg": _loadavg()}


def _loadavg() -> str:
    """The 1, 5 and 15 minute load averages: the figures move with the other jobs' load."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def batched_sweeps(*, n: int = 200, rounds: int = 3) -> list[Figure]:
    """Exercises 1 and 3 through sim.batched, each against its open-loop batched floor.

    Targets: 1.5 x the floor for exercise 1 [ii] (its law and velocity loop run every
    step), 1.3 x for exercise 3.
    """
    return [*batched_sweep(SCENARIOS / "ex1_avoid_ii.yaml", n=n, rounds=rounds, target=1.5),
            *batched_sweep(SCENARIOS / "ex3.yaml", n=n, rounds=rounds, target=1.3)]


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
    import yaml
    from mujoco import batch as mjbatch

    from sim import batched, exercises
    from sim.grading import variants

    scenario = load(scenario_file)
    drawn = variants.draw(yaml.safe_load(scenario_file.read_text()), scenario, n=n - 1, seed=0)
    experiments = [exercises.create(sc, runner.build_robot(sc)) for sc in drawn.scenarios]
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

    t = interleaved({"closed": lambda: batched.run_experiments(experiments, nthread=nthread),
                     "floor": floor,
                     "loop": loop}, rounds)
    ms = {k: v / n * 1e3 for k, v in t.items()}
    ms["loop"] = t["loop"] / len(few) * 1e3
    name = scenario.name
    steps = f"{int(ends.min())}-{n_steps}" if ends.min() != n_steps else f"{n_steps}"
    return [
        Figure(f"batched_sweep_ms_per_episode_{name}", ms["closed"], None, "ms",
               detail=f"{n} episodes x {steps} steps in {t['closed']:.2f} s, closed loop "
                      f"in one batch (law across episodes, every field recorded); the "
                      f"one-at-a-time loop {ms['loop']:.2f} ms/episode ({len(few)} of them)"),
        Figure(f"batched_sweep_over_open_loop_floor_{name}", t["closed"] / t["floor"], target,
               "x", floor=1.0, detail=f"closed loop {ms['closed']:.2f} ms/episode, open-loop batched "
                           f"floor {ms['floor']:.2f} ms/episode (the same episodes, the "
                           f"applied ctrl replayed)"),
    ]
