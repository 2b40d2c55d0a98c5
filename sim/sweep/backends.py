"""Where a sweep's episodes run: here, in a process pool, on Ray, or batched.

Every backend runs chunks of episode indices through sim.sweep.episodes.run_chunk (draw
from (seed, index), sim.runner.run, the exercise's checks), so a row does not depend on
the backend or on the number of workers:

- ``serial``: one process, this one (``--workers 1``);
- ``pool``: a process pool over the cores (multiprocessing, forkserver start: no copy of
  this process's state; workers ignore Ctrl-C, which this process handles);
- ``ray``: Ray tasks on an existing cluster (``address``) or on a local Ray started with
  ``workers`` CPUs;
- ``batched``: all episodes at once on ``mujoco.batch`` with a law vectorized across
  episodes, where one exists (``batched_module``: sim.batched's ``supports`` and
  ``trajectories``), the exercise's checks then run on each trajectory. Its rows equal
  the one-at-a-time rows to the tolerance its tests hold (1e-9), not bit for bit.

Each backend hands finished rows to ``on_rows`` as they come, so an interrupted sweep
keeps them.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import signal
from collections.abc import Callable
from functools import partial
from typing import Any

from sim import registry
from sim.errors import ScenarioError
from sim.sweep.episodes import Row, Spec, run_chunk

OnRows = Callable[[list[Row]], None]
# Chunks per worker: small enough to balance uneven episodes, large enough to keep the
# per-task cost (pickling the spec, Ray's scheduling) small against an episode.
CHUNKS_PER_WORKER = 4
# Modules the pool's server imports before forking its workers (MuJoCo, the runner, the
# exercises: the registry's built-in ones, sympy through the symbolic checks).
PRELOAD = ["mujoco", "sim.runner", "sim.sweep.episodes", "sim.grading.variants",
           *registry.BUILTIN]


def chunks(indices: list[int], workers: int) -> list[list[int]]:
    """``indices`` cut into consecutive chunks, about CHUNKS_PER_WORKER per worker."""
    size = max(1, math.ceil(len(indices) / (CHUNKS_PER_WORKER * max(1, workers))))
    return [indices[i:i + size] for i in range(0, len(indices), size)]


def run_serial(spec: Spec, indices: list[int], on_rows: OnRows) -> None:
    """Run the episodes one after the other in this process."""
    for i in indices:
        on_rows(run_chunk(spec, [i]))


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_pool(spec: Spec, indices: list[int], on_rows: OnRows, *, workers: int) -> None:
    """Run chunks of episodes on a pool of ``workers`` processes.

    On Ctrl-C the pool is terminated (the chunks under way are lost, the finished ones
    were handed over) and KeyboardInterrupt raised again.
    """
    ctx = multiprocessing.get_context("forkserver")
    # The server imports these once; each worker forked from it starts with them loaded.
    ctx.set_forkserver_preload(PRELOAD)
    pool = ctx.Pool(workers, initializer=_ignore_sigint)
    try:
        for rows in pool.imap_unordered(partial(run_chunk, spec), chunks(indices, workers)):
            on_rows(rows)
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    pool.close()
    pool.join()


def ray_module() -> Any:
    """The ray module.

    Raises:
        ScenarioError: ray is not installed (exit 2), saying how to install it.
    """
    try:
        import ray
    except ImportError:
        raise ScenarioError("the ray backend needs Ray, which is not installed; install the "
                            "extra: pip install 'testbed[cluster]'", key="--backend") from None
    return ray


def start_ray(*, address: str | None, workers: int) -> bool:
    """Connect to the cluster at ``address``, or start a local Ray of ``workers`` CPUs.

    Returns:
        Whether this call started it (then the caller shuts it down).
    """
    ray = ray_module()
    if ray.is_initialized():
        return False
    quiet = {"logging_level": logging.ERROR, "log_to_driver": False, "configure_logging": True}
    if address:
        ray.init(address=address, **quiet)
    else:
        ray.init(num_cpus=workers, include_dashboard=False, **quiet)
    return True


def run_ray(spec: Spec, indices: list[int], on_rows: OnRows, *, workers: int,
            address: str | None = None) -> None:
    """Run chunks of episodes as Ray tasks (one CPU each).

    On Ctrl-C the pending tasks are cancelled and KeyboardInterrupt raised again.
    """
    ray = ray_module()
    started = start_ray(address=address, workers=workers)
    try:
        task = ray.remote(num_cpus=1)(run_chunk)
        spec_ref = ray.put(spec)
        pending = [task.remote(spec_ref, c) for c in chunks(indices, workers)]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    on_rows(ray.get(ref))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


def batched_module() -> Any:
    """sim.batched (vectorized laws across episodes) where it exists, else None."""
    try:
        from sim import batched  # mujoco.batch, which a MuJoCo build may lack
    except ImportError:
        return None
    return batched
