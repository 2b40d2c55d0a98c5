"""The ``testbed`` command: parse, load, call the library, print, exit with a status.

Exit status: 0 all checks passed; 1 a check failed; 2 bad input; 3 the simulation
failed; 130 interrupted. No traceback unless ``--debug``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim import errors
from sim.errors import ScenarioError, TestbedError


def _fmt(x: Any) -> str:
    a = np.asarray(x, dtype=float) if x is not None else np.asarray(np.nan)
    if a.ndim == 0:
        return f"{float(a):.6g}"
    if a.ndim == 1:
        return "[" + ", ".join(f"{v:.5g}" for v in a) + "]"
    return "[" + ", ".join(_fmt(row) for row in a) + "]"


def format_table(result: Any) -> str:
    """The checks of one result as an aligned text table."""
    rows = [("check", "analytic", "simulated", "error", "tol", "pass")]
    for c in result.checks:
        rows.append((c.name, _fmt(c.analytic), _fmt(c.simulated), f"{c.error:.3g}",
                     f"{c.tol:.3g}", "yes" if c.passed else "NO"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    s = result.scenario
    verdict = "passed" if result.passed else "FAILED"
    if s.expect == "fail":
        verdict += " (expected to fail: it runs a printed formula the errata show wrong)"
    head = f"{s.name}: {verdict}"
    if s.description:
        head += f"\n  {s.description.strip()}"
    metrics = "  ".join(f"{k}={_fmt(v)}" for k, v in result.metrics.items())
    return "\n".join([head, *lines, *(["metrics: " + metrics] if metrics else [])])


def cmd_run(args: argparse.Namespace) -> int:
    """Run one scenario and print its checks."""
    from sim import runner

    result = runner.run(args.file)
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        print(format_table(result))
    if result.interrupted:
        return errors.EXIT_INTERRUPTED
    return errors.EXIT_OK if result.passed else errors.EXIT_CHECK_FAILED


def scenario_files(folder: Path) -> list[Path]:
    """The scenario files of a folder, hidden files excluded, sorted by name."""
    if not folder.is_dir():
        raise ScenarioError("expected a folder of scenario files", source=str(folder))
    return sorted(p for p in folder.glob("*.yaml") if not p.name.startswith("."))


def cmd_check(args: argparse.Namespace) -> int:
    """Run every scenario of a folder; good when each meets its expectation."""
    from sim import runner

    files = scenario_files(Path(args.dir))
    worst = errors.EXIT_OK
    good = 0
    for path in files:
        try:
            result = runner.run(path)
        except TestbedError as exc:
            print(f"ERROR  {path.name}: {exc}")
            worst = max(worst, exc.exit_code)
            continue
        n_fail = sum(not c.passed for c in result.checks)
        n = len(result.checks)
        if result.as_expected:
            good += 1
            status = "ok   "
        else:
            status = "BAD  "
            worst = max(worst, errors.EXIT_CHECK_FAILED)
        if result.scenario.expect == "fail":
            detail = f"{n_fail}/{n} checks fail, as the errata predict" if n_fail else \
                     f"all {n} checks pass, but the scenario expects a failure"
        else:
            detail = f"{n - n_fail}/{n} checks pass"
        print(f"{status}{result.scenario.name}: {detail}")
        if result.interrupted:
            return errors.EXIT_INTERRUPTED
    print(f"{len(files)} scenarios: {good} as expected, {len(files) - good} not")
    return worst


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``testbed``."""
    parser = argparse.ArgumentParser(
        prog="testbed",
        description="Run the exam's controllers in MuJoCo and check them against the closed forms.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run one scenario and print its checks")
    p.add_argument("file", help="scenario YAML file")
    p.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", help="run every scenario of a folder")
    p.add_argument("dir", nargs="?", default="scenarios", help="folder (default: scenarios)")
    p.set_defaults(func=cmd_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or "--debug" in (argv if argv is not None else sys.argv[1:])
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except TestbedError as exc:
        if debug:
            raise
        print(f"testbed: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        if debug:
            raise
        print("testbed: interrupted", file=sys.stderr)
        return errors.EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
