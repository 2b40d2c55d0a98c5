"""The figures of ``testbed grade`` alone, as ``testbed bench`` measures them.

    .venv/bin/python benchmarks/bench_grading.py [--full]

Prints grade_round_trip_us, grade_time_ratio_ex3, grade_time_ratio_ex2_planar3r and
grade_class_minutes_ex3 (sim.bench.grading) with their details and the load average,
without the rest of the suite (a few tens of seconds with --quick's sizes).
"""

from __future__ import annotations

import argparse

from sim.bench.grading import grading_figures
from sim.bench.timing import loadavg


def main() -> None:
    """Measure and print the grading figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="the full run's sizes, not --quick's")
    args = parser.parse_args()
    print(f"load average at the start: {loadavg()}")
    for f in grading_figures(quick=not args.full):
        print(f"{f.name} = {f.value:.3g} {f.unit} (target {f.target:g}): {f.detail}")
    print(f"load average at the end: {loadavg()}")


if __name__ == "__main__":
    main()
