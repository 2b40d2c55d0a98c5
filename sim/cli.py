"""The ``testbed`` command: parse, load, call the library, print, exit with a status.

Each command's exit statuses are in ``EXIT_STATUS`` (the epilog of ``testbed --help``
and the README's table). Every error is one line on stderr, no traceback unless
``--debug``; a bad argument too (status 2).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import textwrap
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from sim import errors
from sim.errors import ScenarioError, SimulationError, TestbedError

# Exit statuses of every command: (command, status, meaning), in the order shown. The
# epilog of ``testbed --help`` and the README's table are written from it; a new command
# adds its rows here. Status 2 for a bad argument holds for every command.
EXIT_STATUS: tuple[tuple[str, int, str], ...] = (
    ("every command", errors.EXIT_BAD_INPUT, "bad argument (unknown option, missing or invalid value)"),
    ("every command", errors.EXIT_INTERRUPTED, "interrupted (Ctrl-C)"),
    ("run", errors.EXIT_OK, "all checks passed"),
    ("run", errors.EXIT_CHECK_FAILED, "a check failed"),
    ("run", errors.EXIT_BAD_INPUT, "bad input: the file, its YAML, the schema, a parameter, an "
                                   "infeasible set-up, a run that does not fit in memory"),
    ("run", errors.EXIT_SIMULATION_FAILED, "the simulation failed (a MuJoCo warning or a "
                                           "non-finite state, with its step, time and joint), "
                                           "or the law under test failed (it raised, or "
                                           "returned a wrong or non-finite command, with its "
                                           "file, line, step and what it returned); what was "
                                           "run is recorded"),
    ("check", errors.EXIT_OK, "every scenario came out as expected"),
    ("check", errors.EXIT_CHECK_FAILED, "a scenario did not come out as expected"),
    ("check", errors.EXIT_BAD_INPUT, "no such folder, or a scenario file is bad input"),
    ("check", errors.EXIT_SIMULATION_FAILED, "a scenario's simulation or law failed"),
    ("report", errors.EXIT_OK, "report written (bad scenarios are listed in it)"),
    ("report", errors.EXIT_BAD_INPUT, "no such folder, no result in LOGS (no folder given), or the "
                                      "report cannot be written"),
    ("play", errors.EXIT_OK, "viewer opened, or how to view the file printed"),
    ("play", errors.EXIT_BAD_INPUT, "no such file"),
    ("sweep", errors.EXIT_OK, "every check passed in every episode"),
    ("sweep", errors.EXIT_CHECK_FAILED, "a check failed in some episode"),
    ("sweep", errors.EXIT_BAD_INPUT, "bad input: the scenario, its sweep section, N < 1, a law "
                                     "that cannot be loaded, --backend ray without Ray"),
    ("sweep", errors.EXIT_SIMULATION_FAILED, "an episode's simulation or law failed"),
    ("bench", errors.EXIT_OK, "measured (whether or not the targets are met)"),
    ("grade", errors.EXIT_OK, "every variant passed (a folder: for every law)"),
    ("grade", errors.EXIT_CHECK_FAILED, "some variant failed a check or a limit (a folder: for "
                                        "some law, or a law could not be loaded)"),
    ("grade", errors.EXIT_BAD_INPUT, "bad input: the scenario, too many infeasible draws, a law "
                                     "that cannot be loaded, a machine that cannot make the sandbox"),
    ("derive", errors.EXIT_OK, "derived forms printed (--check: every model check passed)"),
    ("derive", errors.EXIT_CHECK_FAILED, "--check: a derived quantity differs from MuJoCo's"),
    ("derive", errors.EXIT_BAD_INPUT, "unknown model, or one with no description"),
    ("examples", errors.EXIT_OK, "the scenarios, sweeps and example submissions copied"),
    ("examples", errors.EXIT_BAD_INPUT, "a file exists already or cannot be written (nothing "
                                        "is written)"),
    ("new", errors.EXIT_OK, "the law file or the plug-in package written"),
    ("new", errors.EXIT_BAD_INPUT, "unknown exercise, a bad name, a file that exists already "
                                   "(nothing is written)"),
)


def exit_status_text() -> str:
    """EXIT_STATUS as aligned plain text (the epilog of ``testbed --help``)."""
    width = max(len(c) for c, _, _ in EXIT_STATUS)
    indent = " " * (width + 9)
    rows = [textwrap.fill(meaning, 88, initial_indent=f"  {c:<{width}}  {code:>3}  ",
                          subsequent_indent=indent) for c, code, meaning in EXIT_STATUS]
    return "\n".join(["exit status:", *rows, "",
                      "Errors are one line on stderr; --debug shows tracebacks."])


def exit_status_markdown() -> str:
    """EXIT_STATUS as a markdown table (the README's)."""
    rows = [f"| {c} | {code} | {meaning} |" for c, code, meaning in EXIT_STATUS]
    return "\n".join(["| command | status | meaning |", "|---|---|---|", *rows])


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (argparse prints the usage block first)."""

    def error(self, message: str) -> NoReturn:
        """Exit 2 with ``<prog>: <message> (see <prog> --help)`` on one line."""
        self.exit(errors.EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) while a scenario's files are written; raise it after.

    Each file is written under a temporary name and renamed, but a scenario's results
    are several files (json, npz, rrd): an interrupt between two renames would leave a
    mix of two runs. Outside the main thread (no signal handlers there) it does nothing,
    and where SIGINT is ignored (a background job of a non-interactive shell, nohup) it
    stays ignored: there is no interrupt to hold.
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def _write_recording(result: Any, path: Path) -> Path:
    """The run's rerun recording at ``path``; a file error is reported as bad input."""
    from sim import recording

    try:
        return recording.record(result, path)
    except OSError as exc:
        raise ScenarioError(f"cannot write the recording: {exc}", source=str(path)) from None


def cmd_run(args: argparse.Namespace) -> int:
    """Run one scenario, print its checks, and record it (logs/<scenario>.rrd)."""
    from sim import runner

    if args.report and args.no_log:
        raise ScenarioError("expected --report without --no-log: the report is written from "
                            "the run's results", source=args.file)
    failure: SimulationError | None = None
    try:
        result = runner.run(args.file, law=args.law)
    except SimulationError as exc:
        if exc.result is None:
            raise
        failure, result = exc, exc.result  # record what was run, then exit 3
    # With --json, stdout holds the JSON object only: every other line goes to stderr.
    info = sys.stderr if args.json else sys.stdout
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        from sim.table import format_table  # the checks and the diagnosis: numpy, mujoco

        print(format_table(result))
    if not args.no_log:
        path = Path(args.log) if args.log else Path(args.logs) / f"{result.name}.rrd"
        print(f"recording: {_write_recording(result, path)}", file=info)
        # The results beside the recording, for testbed report (<name>.json and .npz).
        _save_results(result, path.parent, name=path.stem, recording=False)
        if args.report:
            try:
                print(_report(None, str(path.parent)), file=info)
            except OSError as exc:
                raise ScenarioError(f"cannot write the report: {exc}",
                                    source=str(path.parent)) from None
    if failure is not None:
        if args.debug:
            raise failure  # recorded; now the traceback asked for
        print(f"testbed: {failure}", file=sys.stderr)
        return failure.exit_code
    if args.viewer:
        from sim import render

        print(render.replay(result), file=info)
    if result.interrupted:
        return errors.EXIT_INTERRUPTED
    return errors.EXIT_OK if result.passed else errors.EXIT_CHECK_FAILED


def scenario_files(folder: Path) -> list[Path]:
    """The scenario files of a folder, hidden files excluded, sorted by name."""
    if not folder.is_dir():
        raise ScenarioError("expected a folder of scenario files", source=str(folder))
    return sorted(p for p in folder.glob("*.yaml") if not p.name.startswith("."))


def _scenario_dir(arg: str | None) -> Path:
    """The folder named on the command line, or the package's built-in scenarios."""
    from sim import resources

    return Path(arg) if arg is not None else resources.scenarios()


def cmd_check(args: argparse.Namespace) -> int:
    """Run every scenario of a folder; good when each meets its expectation."""
    from sim import runner

    folder = _scenario_dir(args.dir)
    files = scenario_files(folder)
    worst = errors.EXIT_OK
    good = 0
    finished = 0
    try:
        for path in files:
            failure: SimulationError | None = None
            try:
                try:
                    result = runner.run(path)
                except SimulationError as exc:
                    if exc.result is None:
                        raise
                    failure, result = exc, exc.result  # saved and reported as failed
                if result.interrupted:
                    # Its checks would be of a partial run: nothing is saved for it, and
                    # the results of an earlier complete run of it stay as they were.
                    print(f"INTERRUPT {result.scenario.name}: stopped at t = "
                          f"{result.trajectory.t[-1]:.6g} s, nothing saved for it")
                    raise KeyboardInterrupt
                if not args.no_log:
                    with _deferred_interrupt():
                        _save_results(result, Path(args.logs))
            except TestbedError as exc:
                print(f"ERROR  {path.name}: {exc}")
                worst = max(worst, exc.exit_code)
                finished += 1
                continue
            finished += 1
            if failure is not None:
                print(f"FAILED {result.scenario.name}: {failure}")
                worst = max(worst, failure.exit_code)
                continue
            n_fail = sum(not c.passed for c in result.checks)
            n = len(result.checks)
            if result.as_expected:
                good += 1
                status = "ok   "
            else:
                status = "BAD  "
                worst = max(worst, errors.EXIT_CHECK_FAILED)
            expected = result.scenario.expected_failures
            if expected:
                failed = result.failed_checks
                if result.as_expected:
                    why = "as the errata predict" if result.scenario.errata else "as the scenario expects"
                    detail = f"{n_fail}/{n} checks fail, {why} ({', '.join(failed)})"
                else:
                    detail = (f"expected to fail {', '.join(expected)}; failed "
                              f"{', '.join(failed) or 'none'}")
            else:
                detail = f"{n - n_fail}/{n} checks pass"
            print(f"{status}{result.scenario.name}: {detail}")
    except KeyboardInterrupt:
        kept = "" if args.no_log else f"; their results are in {args.logs}"
        print(f"testbed: interrupted after {finished} of {len(files)} scenarios{kept}",
              file=sys.stderr)
        return errors.EXIT_INTERRUPTED
    print(f"{len(files)} scenarios: {good} as expected, {len(files) - good} not")
    if not (args.no_log or args.no_report):
        print(_report(folder, args.logs))
    return worst


def _save_results(result: Any, logs: Path, *, name: str | None = None,
                  recording: bool = True) -> None:
    """logs/<name>.rrd, .json (the object of ``run --json``) and .npz (the arrays)."""
    from sim import saved_runs

    try:
        saved_runs.save_run(result, logs, name=name, recording=recording)
    except OSError as exc:
        raise ScenarioError(f"cannot write results: {exc}", source=str(logs)) from None


def _report(scenario_dir: str | Path | None, logs: str) -> str:
    from sim import report

    out = report.write_report(scenario_dir, logs)
    lines = [f"report: {out['md']} and {out['html']}"]
    rerun = [r.name for r in out["runs"] if r.rerun]
    if rerun:
        lines.append(f"  (ran {', '.join(rerun)}: no fresh results in {logs})")
    if out["stills_note"]:
        lines.append(f"  {out['stills_note']}")
    return "\n".join(lines)


def cmd_report(args: argparse.Namespace) -> int:
    """Write logs/report.md and report.html: of DIR's scenarios, or of every result in logs."""
    try:
        print(_report(args.dir, args.logs))
    except OSError as exc:
        raise ScenarioError(f"cannot write the report: {exc}", source=str(args.logs)) from None
    return errors.EXIT_OK


def cmd_play(args: argparse.Namespace) -> int:
    """Open a recording in the rerun viewer, or say how to view it."""
    from sim import recording

    path = Path(args.file)
    if not path.is_file():
        raise ScenarioError("no such file", source=str(path))
    _, message = recording.play(path)
    print(message)
    return errors.EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    """Measure the benchmark's figures; exit 0 whether or not targets are met."""
    from sim.bench import suite as bench

    if args.peers:
        skipped = bench.missing_peers()
        if args.json:
            print(json.dumps({"skipped": skipped}))
        else:
            print(bench.format_skipped(skipped) or "every optional peer is installed")
        return errors.EXIT_OK
    out = bench.run_all(quick=args.quick)
    print(json.dumps(out) if args.json else bench.format_figures(out))
    return errors.EXIT_OK


def cmd_derive(args: argparse.Namespace) -> int:
    """Print the derived kinematics and dynamics of a robot (sympy forms)."""
    from sim.symbolic import report as derived

    if args.check:
        from sim.symbolic.model_check import model_checks
        from sim.table import check_lines

        checks = model_checks(args.model)
        if args.json:
            print(json.dumps({"model": args.model, "checks": [c.as_dict() for c in checks]}))
        else:
            print("\n".join([f"{args.model}: derived vs MuJoCo", *check_lines(checks)]))
        return errors.EXIT_OK if all(c.passed for c in checks) else errors.EXIT_CHECK_FAILED
    print(derived.render(args.model, fmt="json" if args.json else "latex" if args.latex else "text"))
    return errors.EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``testbed``."""
    parser = _Parser(
        prog="testbed",
        description="Run the exam's controllers in MuJoCo and check them against the closed forms.",
        epilog=exit_status_text(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    # --debug also after the subcommand (testbed run FILE --debug); SUPPRESS keeps the
    # top-level value when it is not given there.
    common = _Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", parents=[common], help="run one scenario and print its checks")
    p.add_argument("file", help="scenario YAML file")
    p.add_argument("--law", metavar="FILE.py:Class",
                   help="the law under test instead of the scenario's (or package.module:Class); "
                   "its results are named <scenario>--<law>")
    p.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    p.add_argument("--log", metavar="PATH", help="write the recording here "
                   "(default: LOGS/<scenario>.rrd)")
    p.add_argument("--no-log", action="store_true",
                   help="write no recording and no results (.json, .npz beside the recording)")
    p.add_argument("--logs", default="logs", help="folder of results (default: logs)")
    p.add_argument("--report", action="store_true",
                   help="then write the report of the results folder (this run first if it "
                   "failed)")
    p.add_argument("--viewer", action="store_true",
                   help="then show the run in MuJoCo's viewer in real time (needs a display)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", parents=[common],
                       help="run every scenario of a folder, record each, write the report")
    p.add_argument("dir", nargs="?", help="folder (default: the built-in scenarios)")
    p.add_argument("--logs", default="logs", help="folder of results (default: logs)")
    p.add_argument("--no-log", action="store_true", help="write no results, recordings or report")
    p.add_argument("--no-report", action="store_true", help="write results but no report")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("report", parents=[common],
                       help="write LOGS/report.md and report.html from the results")
    p.add_argument("dir", nargs="?", default=None,
                   help="folder of scenarios to report, run where their results are missing "
                   "(default: every result in LOGS)")
    p.add_argument("--logs", default="logs", help="folder of results (default: logs)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("play", parents=[common], help="open a recording (.rrd) in the rerun viewer")
    p.add_argument("file", help="recording file (.rrd)")
    p.set_defaults(func=cmd_play)

    from sim.sweep import sweep_cli

    sweep_cli.add_parser(sub, [common])

    p = sub.add_parser("bench", parents=[common],
                       help="measure speed against a bare mj_step (not a test)")
    p.add_argument("--quick", action="store_true", help="fewer steps, rounds and episodes")
    p.add_argument("--peers", action="store_true",
                   help="only say which optional peers are missing and the extra of each")
    p.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    p.set_defaults(func=cmd_bench)

    from sim.grading import grade_cli

    grade_cli.add_parser(sub, [common])

    p = sub.add_parser("derive", parents=[common],
                       help="print a robot's derived p, J, M, c, g (and constraint forms)")
    p.add_argument("model", help="robot: rpr, planar3r, pr_segment, or a plug-in's with a description")
    p.add_argument("--check", action="store_true",
                   help="compare the derived p, J, M, c, g with MuJoCo's at 20 seeded states")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="one JSON object, sympy-parsable strings")
    fmt.add_argument("--latex", action="store_true", help="LaTeX, one quantity a line")
    p.set_defaults(func=cmd_derive)

    p = sub.add_parser("examples", parents=[common],
                       help="copy the built-in scenarios, sweeps and example submissions into DIR")
    p.add_argument("dir", help="folder to create (its scenarios/ and submissions/ must not exist)")
    p.set_defaults(func=cmd_examples)

    p = sub.add_parser("new", parents=[common], help="write a first law file or a plug-in package")
    new = p.add_subparsers(dest="what", required=True)
    q = new.add_parser("law", parents=[common], help="a law file for an exercise, to complete")
    q.add_argument("exercise", help="ex1, ex2, ex3, or a plug-in's exercise")
    q.add_argument("file", help="the law file to write (FILE.py)")
    q.add_argument("--scenario", metavar="FILE.yaml",
                   help="the scenario whose set-up the file lists (default: the exercise's "
                   "first built-in scenario; needed for a plug-in's exercise)")
    q.set_defaults(func=cmd_new_law)
    q = new.add_parser("plugin", parents=[common],
                       help="a plug-in package (robot, exercise, law, scenario, tests)")
    q.add_argument("name", help="its package name (lowercase letters, digits, _)")
    q.add_argument("dir", help="folder to write it into (pip install -e DIR)")
    q.set_defaults(func=cmd_new_plugin)
    return parser


def cmd_examples(args: argparse.Namespace) -> int:
    """Copy the packaged scenarios, sweeps and example submissions into a folder."""
    from sim import scaffold

    files = scaffold.copy_examples(args.dir)
    dest = Path(args.dir)
    print(f"{len(files)} files in {dest}: scenarios/ (sweeps/ inside), submissions/")
    print(f"  testbed check {dest / 'scenarios'}")
    print(f"  testbed grade {dest / 'submissions' / 'correct.py'}:Law "
          f"--scenario {dest / 'scenarios' / 'ex3.yaml'}")
    return errors.EXIT_OK


def cmd_new_law(args: argparse.Namespace) -> int:
    """Write a law file for an exercise."""
    from sim import scaffold

    path = scaffold.new_law(args.exercise, args.file, scenario=args.scenario)
    scenario = args.scenario or scaffold.scenario_of(args.exercise)
    print(f"wrote {path}: complete its __call__, then")
    print(f"  testbed run {scenario} --law {path}:Law")
    return errors.EXIT_OK


def cmd_new_plugin(args: argparse.Namespace) -> int:
    """Write a plug-in package."""
    from sim import scaffold

    files = scaffold.new_plugin(args.name, args.dir)
    dest = Path(args.dir)
    print(f"wrote {len(files)} files in {dest}; then")
    print(f"  pip install -e {dest}")
    print(f"  testbed run {dest / args.name / 'scenarios' / (args.name + '.yaml')}")
    return errors.EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    # Ctrl-C is the user's at any moment, while the subcommands' modules are imported too
    # (the parser imports them): exit 130 with one line, never a traceback.
    debug = "--debug" in (sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        debug = args.debug
        func: Callable[[argparse.Namespace], int] = args.func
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
