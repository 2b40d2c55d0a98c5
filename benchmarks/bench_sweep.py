"""Wall time of a sweep of 1000 planar3r episodes (a measurement, not a test).

    .venv/bin/python benchmarks/bench_sweep.py [--n 1000] [--threads 0]

Prints the wall time of the batched sweep (mujoco.batch + the law vectorized across
episodes), physics steps per second, and, for scale, the time of the one-at-a-time
reference loop (sim.runner) on a few episodes, extrapolated to the same count.
"""

from __future__ import annotations

import argparse
import time

from sim import resources, runner, sweep
from sim.exercises.ex2.sweep import draw_episodes, episode_scenario
from sim.model import build
from sim.scenario import load

SCENARIO = resources.scenarios() / "ex2_planar3r.yaml"


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="episodes (default 1000)")
    parser.add_argument("--threads", type=int, default=0, help="batch threads (0: all CPUs)")
    parser.add_argument("--reference", type=int, default=3,
                        help="episodes of the one-at-a-time loop to time (default 3)")
    args = parser.parse_args()

    scenario = load(SCENARIO)
    steps = scenario.n_steps
    result = sweep.sweep(scenario, n=args.n, seed=0, nthread=args.threads,
                         progress=sweep.terminal_progress())
    print(sweep.format_table(result))
    rate = args.n * steps / result.wall_time
    print(f"batched: {args.n} episodes x {steps} steps in {result.wall_time:.1f} s "
          f"({rate / 1e6:.2f} M steps/s, {1e6 / rate:.2f} us per episode-step)")

    if args.reference:
        robot = build(scenario.model, scenario.robot_params, timestep=scenario.timestep)
        q0, qdot0, _, _ = draw_episodes(scenario, robot, args.reference, seed=0)
        start = time.perf_counter()
        for e in range(args.reference):
            runner.run(episode_scenario(scenario, q0[e], qdot0[e]))
        per = (time.perf_counter() - start) / args.reference
        print(f"reference loop: {per:.2f} s per episode, ~{per * args.n:.0f} s for {args.n}")


if __name__ == "__main__":
    main()
