"""``sweep()``: draw the episodes, run them on a backend, collect the rows.

The steps: validate the scenario and build its robot once (bad input exits 2 before any
episode), check that the law loads and that the scenario itself sets up, make the plan
of the draws (sim.distributions), pick the backend (sim.sweep.backends), and
collect the rows as they finish. Ctrl-C ends the sweep with the rows finished so far
(``interrupted``).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

from sim import distributions, registry, runner
from sim import law_loading as laws
from sim.distributions import Uniform
from sim.errors import ScenarioError
from sim.loop import Progress
from sim.model import Robot
from sim.scenario import Scenario, load
from sim.sweep import backends, episodes
from sim.sweep.episodes import Row
from sim.sweep.results import SweepResult

BACKENDS = ("local", "ray")
# Episodes of a sweep without --n and without grids.
DEFAULT_N = 1000


def episodes_of(scenario: Scenario, robot: Robot | None = None) -> distributions.Plan:
    """The plan of the scenario's sweep (section, legacy qdot_max, or the exercise's defaults)."""
    robot = robot if robot is not None else runner.build_robot(scenario)
    return distributions.plan(scenario, legacy_entries(scenario, robot))


def legacy_entries(scenario: Scenario, robot: Robot) -> dict[str, Any]:
    """``sweep.qdot_max`` as distributions of the initial state.

    q0_i uniform in joint i's range ([-pi, pi] for an unlimited hinge), qdot0_i uniform
    in [-qdot_max_i, qdot_max_i].

    Raises:
        ScenarioError: a qdot_max of the wrong length.
    """
    if scenario.sweep is None or scenario.sweep.qdot_max is None:
        return {}
    vmax = scenario.sweep.qdot_max
    if len(vmax) != robot.n:
        raise ScenarioError(f"expected {robot.n} numbers, got {len(vmax)}",
                            source=scenario.source, key="sweep.qdot_max")
    out: dict[str, Any] = {}
    for i in range(robot.n):
        lo, hi = robot.joint_range(i) or (-math.pi, math.pi)
        out[f"initial.q.{i}"] = Uniform(float(lo), float(hi))
    for i, v in enumerate(vmax):
        out[f"initial.qdot.{i}"] = Uniform(-float(v), float(v))
    return out


def sweep(
    scenario: Scenario | str,
    *,
    n: int | None = None,
    seed: int = 0,
    law: str | None = None,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    batch: bool = True,
    nthread: int = 0,
    progress: Progress | None = None,
) -> SweepResult:
    """Run ``scenario`` over ``n`` episodes drawn from its sweep section.

    Args:
        scenario: a Scenario or a scenario file.
        n: episodes (default: the grids' product, else DEFAULT_N).
        seed: episode i draws with the seed (seed, i).
        law: the law under test (``FILE.py:Class``), else the scenario's.
        backend: ``local`` (batched where a batched law applies, else a process pool,
            or this process with one worker) or ``ray``.
        workers: processes of the pool, CPUs of a local Ray (default: the CPUs here).
        address: the Ray cluster to join (``ray``; default: start a local one).
        batch: use a batched law where one applies (False: one episode at a time).
        nthread: threads of the batched path (0: all CPUs).
        progress: told of finished episodes.

    Raises:
        ScenarioError: bad input (checked before any episode), a law that cannot be
            loaded, ray not installed for the ray backend.
        SimulationError: the batched path's physics failed (its episodes run in
            lockstep; one at a time, a failed episode is a row with its reason).
    """
    if not isinstance(scenario, Scenario):
        scenario = load(scenario)
    src = scenario.source
    if backend not in BACKENDS:
        raise ScenarioError(f"expected a backend of {', '.join(BACKENDS)}, got {backend!r}",
                            key="--backend")
    if address is not None and backend != "ray":
        raise ScenarioError(f"expected --backend ray with an address, got --backend {backend}",
                            key="--address")
    if backend == "ray":
        backends.ray_module()  # not installed: exit 2 before anything runs
    robot = runner.build_robot(scenario)
    plan = episodes_of(scenario, robot)
    if n is None:
        n = plan.grid_size if plan.grids else DEFAULT_N
    if n < 1:
        raise ScenarioError(f"expected at least 1 episode, got {n}", source=src, key="--n")
    workers = workers if workers is not None else os.cpu_count() or 1
    if workers < 1:
        raise ScenarioError(f"expected at least 1 worker, got {workers}", key="--workers")
    # The law loads (exit 2 before any episode, not a row per episode).
    laws.resolve(law, scenario_law=scenario.controller.law,
                 builtin=registry.builtin_law(scenario.controller.type), source=src)
    spec = episodes.make_spec(scenario, plan, seed=seed, law=law)
    out = SweepResult(scenario=scenario, seed=seed, n=n, rows=[], keys=plan.keys,
                      nominal=dict(plan.nominal), law=runner.law_label(scenario, law),
                      workers=workers)
    rows: list[Row] = []

    def add_rows(new: list[Row]) -> None:
        rows.extend(new)
        if progress is not None:
            progress(len(new))

    indices = list(range(n))
    start = time.perf_counter()
    try:
        if backend == "ray":
            out.backend = "ray"
            backends.run_ray(spec, indices, add_rows, workers=workers, address=address)
        elif batch and _run_batched(scenario, robot, plan, spec, indices, law, add_rows,
                                    nthread=nthread, progress=progress,
                                    add_rows_already_counted=rows.extend):
            out.backend, out.workers = "batched", 1
        elif workers == 1 or n == 1:
            out.backend, out.workers = "serial", 1
            backends.run_serial(spec, indices, add_rows)
        else:
            out.backend = "pool"
            backends.run_pool(spec, indices, add_rows, workers=workers)
    except KeyboardInterrupt:
        out.interrupted = True
    out.wall_time = time.perf_counter() - start
    out.rows = sorted(rows, key=lambda r: r.index)
    return out


# Episodes stepped in one batch by sim.batched (exercises 1 and 3).
BATCH_CHUNK = 50


def _run_batched(scenario: Scenario, robot: Robot, plan: distributions.Plan,
                 spec: episodes.Spec, indices: list[int], law: str | None,
                 on_rows: Callable[[list[Row]], None], *, nthread: int,
                 progress: Progress | None,
                 add_rows_already_counted: Callable[[list[Row]], None]) -> bool:
    """Run the sweep batched if a batched law applies; whether it did."""
    batched = backends.batched_module()
    if batched is None or not batched.supports(scenario, law):
        return False
    if batched.summarizes(scenario, plan.keys, defaults=plan.defaults, law=law):
        # Progress follows the batch's steps: its rows come at the end, all at once.
        rows: list[Row] = []
        _summarized(batched, robot, spec, indices, rows.extend, nthread=nthread,
                    progress=progress)
        add_rows_already_counted(rows)
        return True
    # Chunks bound the recorded trajectories in memory (about 2 MB per exercise 3
    # episode) and let the progress bar move.
    for start in range(0, len(indices), BATCH_CHUNK):
        chunk = indices[start:start + BATCH_CHUNK]
        drawn = [episodes.draw_feasible(spec, i, lambda sc: runner.prepare(sc, law=law))
                 for i in chunk]
        on_rows([d for d in drawn if isinstance(d, Row)])
        ok = [(i, d) for i, d in zip(chunk, drawn, strict=True) if not isinstance(d, Row)]
        if not ok:
            continue
        trajectories = batched.trajectories([d[0] for _, d in ok], law, nthread=nthread)
        for (i, (sc, prepared, redraws, values)), traj in zip(ok, trajectories, strict=True):
            exp = prepared.experiment
            checks = list(exp.checks(traj))
            if sc.design == "own":
                checks = [c for c in checks if c.kind != "design"]
            on_rows([episodes.row_of(i, redraws, values, checks, dict(exp.metrics(traj)))])
    return True


def _summarized(batched: Any, robot: Robot, spec: episodes.Spec, indices: list[int],
                on_rows: Callable[[list[Row]], None], *, nthread: int,
                progress: Progress | None) -> None:
    """The summaries-only batched path (sim.batched.summaries): every episode in one batch.

    The draws leave the model as it is (sim.batched.summarizes), so the episodes' experiments
    share the compiled ``robot``; each row's checks come from its Summary.
    """
    drawn = [episodes.draw_feasible(spec, i, lambda sc: registry.create(sc, robot))
             for i in indices]
    rows = [d for d in drawn if isinstance(d, Row)]
    ok = [(i, d) for i, d in zip(indices, drawn, strict=True) if not isinstance(d, Row)]
    if ok:
        found = batched.summaries([d[1] for _, d in ok], nthread=nthread, progress=progress)
        for (i, (sc, exp, redraws, values)), summary in zip(ok, found, strict=True):
            checks = list(exp.checks_from(summary))
            if sc.design == "own":
                checks = [c for c in checks if c.kind != "design"]
            rows.append(episodes.row_of(i, redraws, values, checks, {}))
    on_rows(rows)
