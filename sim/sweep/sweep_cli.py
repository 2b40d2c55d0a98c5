"""The ``testbed sweep`` command: parse, sweep, write the table, the map and the page, print."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sim import errors
from sim.errors import ScenarioError


def add_parser(sub: Any, parents: list[argparse.ArgumentParser]) -> None:
    """Add ``testbed sweep`` to the subcommands."""
    from sim.sweep.run import DEFAULT_N

    p = sub.add_parser("sweep", parents=parents,
                       help="run a scenario over many episodes drawn from its sweep section")
    p.add_argument("file", help="scenario YAML file (its sweep section, else the exercise's "
                   "default distributions)")
    p.add_argument("--law", metavar="FILE.py:Class",
                   help="the law under test instead of the scenario's (or package.module:Class)")
    p.add_argument("--n", type=int, default=None,
                   help=f"episodes (default: the grids' product, else {DEFAULT_N})")
    p.add_argument("--seed", type=int, default=0, help="episode i draws with (seed, i) (default 0)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: batched where a batched law applies, else a process pool "
                   "(default); ray: Ray tasks")
    p.add_argument("--address", metavar="ADDR",
                   help="the Ray cluster to join (default: start a local Ray)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes of the pool, CPUs of a local Ray (default: the CPUs here)")
    p.add_argument("--threads", type=int, default=0,
                   help="threads of the batched path (default 0: all CPUs)")
    p.add_argument("--no-batch", action="store_true",
                   help="run one episode at a time even where a batched law applies")
    p.add_argument("--map", metavar="KEY1,KEY2",
                   help="the robustness map's axes (default: the first two drawn keys)")
    p.add_argument("--map-check", metavar="CHECK",
                   help="the check whose error colours the map (default: the most failed)")
    p.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    p.add_argument("--logs", default="logs", help="folder of results (default: logs)")
    p.add_argument("--no-log", action="store_true", help="write no table, map or page")
    p.set_defaults(func=cmd_sweep)


def _map_arg(text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    keys = [k.strip() for k in text.split(",")]
    if len(keys) != 2 or not all(keys):
        raise ScenarioError(f"expected two keys KEY1,KEY2, got {text!r}", key="--map")
    return keys[0], keys[1]


def cmd_sweep(args: argparse.Namespace) -> int:
    """Sweep a scenario; print the worst error and pass rate of each check; write the files."""
    from sim import runner
    from sim.scenario import load
    from sim.sweep import maps, progress, results
    from sim.sweep.run import DEFAULT_N, episodes_of, sweep

    keys = _map_arg(args.map)
    scenario = load(args.file)
    n = args.n
    if n is None:
        plan = episodes_of(scenario)
        n = plan.grid_size if plan.grids else DEFAULT_N
    bar = progress.Bar(max(n, 0), enabled=progress.wanted(args.json))
    try:
        result = sweep(scenario, n=n, seed=args.seed, law=args.law, backend=args.backend,
                       workers=args.workers, address=args.address, batch=not args.no_batch,
                       nthread=args.threads, progress=bar)
    finally:
        bar.close()
    logs = Path(args.logs)
    name = runner.run_name(scenario, args.law)
    written: dict[str, str] = {}
    if not args.no_log and result.rows:
        try:
            result.table = results.write_table(result.rows, results.table_path(logs, name))
        except OSError as exc:
            raise ScenarioError(f"cannot write the results table: {exc}", source=str(logs)) from None
        written["table"] = str(result.table)
    if result.interrupted:
        kept = (f"their rows are in {result.table}" if result.table else
                "no file was written" if not args.no_log or not result.rows else "")
        print(f"testbed: sweep interrupted after {len(result.rows)} of {result.n} episodes"
              + (f"; {kept}" if kept else ""), file=sys.stderr)
        return errors.EXIT_INTERRUPTED
    axes = maps.map_keys(result, keys)
    check = maps.chosen_check(result, args.map_check)
    if not args.no_log:
        png = None
        note = ("no map: it needs two drawn keys with numbers" if axes is None else "")
        hover: list[tuple[float, float, str]] = []
        try:
            if axes is not None:
                png = maps.draw_map(result, axes, check, logs / f"{name}.sweep-map.png",
                                    hover=hover)
                written["map"] = str(png)
            written["page"] = str(maps.write_page(result, logs / f"{name}.sweep.html",
                                                  map_png=png, note=note, hover=hover))
        except OSError as exc:
            raise ScenarioError(f"cannot write the map: {exc}", source=str(logs)) from None
    if args.json:
        obj = result.as_dict()
        obj["files"] = written
        obj["map_keys"] = list(axes) if axes else None
        print(json.dumps(obj))
    else:
        print(results.format_table(result))
        for kind, path in written.items():
            print(f"{kind}: {path}")
    if result.failed_runs:
        return errors.EXIT_SIMULATION_FAILED
    return errors.EXIT_OK if result.passed else errors.EXIT_CHECK_FAILED
