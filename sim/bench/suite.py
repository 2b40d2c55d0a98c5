"""Every figure of ``testbed bench``, its optional peers, and the table it prints."""

from __future__ import annotations

from typing import Any

from sim import resources
from sim.bench.envs import PEER, gym_overheads, vector_rate
from sim.bench.grading import grading_figures
from sim.bench.stepping import closed_loop_ratio, logging_overhead, realtime_factor
from sim.bench.sweeps import batched_sweeps, ray_task_overhead, sweep_pool_speedup, sweep_rate
from sim.bench.symbolic import symbolic_derivation
from sim.bench.timing import loadavg, machine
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
