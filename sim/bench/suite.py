"""Every figure of ``testbed bench``, its optional peers, and the table it prints."""

from __future__ import annotations

import functools
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from sim import resources
from sim.bench.envs import PEER, gym_overheads, vector_rate
from sim.bench.grading import grading_figures
from sim.bench.stepping import closed_loop_ratio, logging_overhead, realtime_factor
from sim.bench.sweeps import batched_sweep, ray_task_overhead, sweep_pool_speedup, sweep_rate
from sim.bench.symbolic import symbolic_derivation
from sim.bench.timing import Figure, loadavg, machine
from sim.scenario import load

SCENARIOS = resources.scenarios()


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


def fresh(fn: Callable[[], Figure | list[Figure]]) -> list[Figure]:
    """The figures of ``fn`` measured in a new interpreter (multiprocessing's spawn).

    Each area of the bench starts from a clean process, as a user's ``testbed`` command
    does, so that none is measured in the heap, the caches and the children that an
    earlier area left behind. Measured on this machine: ex3's class grading took 2.0 s
    per submission in a new process, 2.8 s after the batched sweeps in the same process
    (its resident memory still 930 MB), and 4.3 s at the end of the whole suite.
    """
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        got = pool.submit(fn).result()
    return got if isinstance(got, list) else [got]


def areas(quick: bool, missing: set[str]) -> list[Callable[[], Figure | list[Figure]]]:
    """The bench's areas, in the order they run: each one a picklable call of its figures."""
    p = functools.partial
    rounds = 5 if quick else 9
    steps = 1000 if quick else 3000
    # Realtime factors of runs that last (a one-step scenario checks a command, not a motion).
    timed = [f for f in sorted(SCENARIOS.glob("*.yaml")) if load(f).duration >= 0.1]
    out: list[Callable[[], Figure | list[Figure]]] = [
        p(_stepping, steps=steps, rounds=rounds),
        # Short rounds, many: each env's steps and its bare steps a few ms apart.
        *([] if "gym_overhead_us_*" in missing else
          [p(gym_overheads, n_steps=600, rounds=15 if quick else 45)]),
        # 200 steps a round: at 50 (17 ms of physics) one run's PRSegment figure fell to
        # 0.76 of its floor and the next gave 0.97, for the same code.
        *[p(vector_rate, env_id, num_envs=64, n_steps=200, rounds=5 if quick else 15)
          for env_id in ("testbed/StopToRest-v0", "testbed/PRSegment-v0", "testbed/RPRVelocity-v0")],
        p(sweep_rate, SCENARIOS / "ex2_planar3r.yaml", n=100 if quick else 1000),
        # Targets: 1.5 x the floor for exercise 1 [ii] (its law and velocity loop run
        # every step), 1.3 x for exercise 3. Three rounds at least: one round's ratio
        # moves by a third from run to run on a shared machine.
        p(batched_sweep, SCENARIOS / "ex1_avoid_ii.yaml", n=200, rounds=3 if quick else 5,
          target=1.5),
        p(batched_sweep, SCENARIOS / "ex3.yaml", n=200, rounds=3 if quick else 5, target=1.3),
        p(_realtime_factors, timed),
        p(grading_figures, quick=quick),
        # 120 episodes (12 s on one core): the pool's start (about 0.6 s: its server
        # imports MuJoCo and the exercises, then forks) is paid once, as in a real sweep.
        p(sweep_pool_speedup, SCENARIOS / "sweeps" / "ex1_obstacle_centre.yaml",
          n=12 if quick else 120),
    ]
    if "ray_task_overhead_ms" not in missing:
        out.append(p(ray_task_overhead, n_tasks=200 if quick else 1000))
    out.append(symbolic_derivation)
    return out


def _stepping(*, steps: int, rounds: int) -> list[Figure]:
    """The one-episode step of each exercise over bare mj_step, and the logging's cost."""
    return [
        closed_loop_ratio(SCENARIOS / "ex1_avoid_ii.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex1", target=3.0),
        closed_loop_ratio(SCENARIOS / "ex3.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex3"),
        closed_loop_ratio(SCENARIOS / "ex2_planar3r.yaml", n_steps=steps, rounds=rounds,
                          name="closed_loop_ratio_ex2"),
        logging_overhead(SCENARIOS / "ex3.yaml", rounds=5),
        logging_overhead(SCENARIOS / "ex1_avoid_ii.yaml", rounds=5),
    ]


def _realtime_factors(paths: list[Any]) -> list[Figure]:
    """The realtime factor of each scenario file's run."""
    return [realtime_factor(path, rounds=3) for path in paths]


def run_all(*, quick: bool = False) -> dict[str, Any]:
    """Every figure of the benchmark, with the machine it ran on.

    Each area runs in a new interpreter (``fresh``). A figure whose optional peer is
    missing (OPTIONAL_PEERS) is skipped and listed under ``skipped`` with the extra that
    brings the peer.
    """
    skipped = missing_peers()
    missing = {s["figures"] for s in skipped}
    start = machine()
    figures = [f for area in areas(quick, missing) for f in fresh(area)]
    return {"machine": {**start, "loadavg_end": loadavg()}, "quick": quick,
            "figures": [f.as_dict() for f in figures], "skipped": skipped}


def format_skipped(skipped: list[dict[str, str]]) -> str:
    """One line per missing optional peer: its figures and the extra that brings it."""
    return "\n".join(f"skipped {s['figures']}: no {s['peer']} ({s['why']}); "
                     f"pip install '{s['extra']}'" for s in skipped)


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
