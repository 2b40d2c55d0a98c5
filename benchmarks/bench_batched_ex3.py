"""Exercise 3's batched sweep over its open-loop floor alone (a measurement, not a test).

    .venv/bin/python benchmarks/bench_batched_ex3.py [--rounds 1] [--n 200] [--threads 0]

Runs only ``batched_sweep_over_open_loop_floor_ex3`` of ``testbed bench``
(sim.bench.sweeps.batched_sweep on scenarios/ex3.yaml: 200 episodes through
sim.batched.run_experiments against the same episodes' controls replayed open loop),
``--rounds 1`` as ``--quick`` runs it, 3 as the full bench does, and prints its figures
with the load average before and after: a ratio measured on a busy machine is not the
idle one.
"""

from __future__ import annotations

import argparse
import os

from sim.bench.sweeps import SCENARIOS, batched_sweep


def main() -> None:
    """Run the figure and print it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds (default 1)")
    parser.add_argument("--n", type=int, default=200, help="episodes (default 200)")
    parser.add_argument("--threads", type=int, default=0, help="batch threads (0: all CPUs)")
    args = parser.parse_args()
    before = os.getloadavg()[0]
    figures = batched_sweep(SCENARIOS / "ex3.yaml", n=args.n, rounds=args.rounds,
                            target=1.3, nthread=args.threads)
    for f in figures:
        print(f"{f.name}: {f.value:.3f} {f.unit} (target {f.target}) {f.detail}")
    print(f"load average {before:.1f} before, {os.getloadavg()[0]:.1f} after")


if __name__ == "__main__":
    main()
