"""The ``testbed grade`` subcommand: parse, grade, print, write, exit with a status.

Exit status: 0 every variant of every law passed; 1 some did not; 2 bad input (the
scenario, a law that cannot be loaded, a machine that cannot make the law's sandbox:
``--trusted`` grades without it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from sim import errors
from sim.errors import ScenarioError
from sim.grading import grade as g
from sim.grading import outputs
from sim.grading.gradescope import gradescope as gradescope_results
from sim.grading.gradescope import unloadable
from sim.grading.remote import Limits, LoadError


def add_parser(sub: Any, parents: list[argparse.ArgumentParser]) -> None:
    """Add ``grade`` to the subcommands of ``testbed``."""
    limits = Limits()
    p = sub.add_parser("grade", parents=parents,
                       help="score a law (FILE.py:Class) or a folder of laws on a scenario and "
                       "hidden variants, the law run in a process apart")
    p.add_argument("law", metavar="LAW", help="FILE.py:Class, package.module:Class, or a folder "
                   "of FILE.py laws (each with the class of --class)")
    p.add_argument("--scenario", required=True, metavar="FILE", help="scenario YAML file")
    p.add_argument("--n", type=int, default=20, help="hidden variants (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the hidden variants (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object and nothing else "
                   "(a folder: one object per line)")
    p.add_argument("--gradescope", metavar="PATH", help="write Gradescope's results.json here "
                   "(a folder: PATH/<law>.json)")
    p.add_argument("--timeout", type=float, default=limits.step, metavar="SECONDS",
                   help=f"wall time of one control step (default {limits.step:g})")
    p.add_argument("--trusted", action="store_true", help="run the laws without their sandbox, "
                   "as your user with the grader's import path: only for laws you trust "
                   "(the output says so)")
    p.add_argument("--isolate", action="store_true", help="accepted, no effect: every law runs "
                   "in a sandbox unless --trusted")
    p.add_argument("--out", default="grades", metavar="DIR", help="folder of the results and the "
                   "worst variants' scenario files (default: grades)")
    p.add_argument("--class", dest="cls", default="Law", help="class of each law of a folder "
                   "(default Law)")
    p.add_argument("--jobs", type=int, default=0, help="laws of a folder graded at once "
                   "(default 0: one per core)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="a folder: grade its laws in a local process pool (default) or as Ray "
                   "tasks")
    p.add_argument("--address", metavar="ADDR",
                   help="the Ray cluster to join (default: start a local Ray of --jobs CPUs)")
    p.set_defaults(func=cmd_grade)


def cmd_grade(args: argparse.Namespace) -> int:
    """Grade one law or a folder of laws."""
    if args.n < 0:
        raise ScenarioError(f"expected --n >= 0, got {args.n}", key="--n")
    if not args.timeout > 0:
        raise ScenarioError(f"expected --timeout > 0, got {args.timeout}", key="--timeout")
    limits = Limits(step=args.timeout)
    out = Path(args.out)
    target = Path(args.law)
    if target.is_dir():
        return _grade_folder(args, target, limits, out)
    try:
        grade = g.grade(args.law, args.scenario, n=args.n, seed=args.seed, limits=limits,
                        trusted=args.trusted)
    except LoadError as exc:  # still bad input (exit 2); Gradescope shows the student why
        if args.gradescope:
            outputs.write_json(Path(args.gradescope), unloadable(str(exc)))
        raise
    gradescope = _gradescope(grade, args.gradescope and Path(args.gradescope))
    result = outputs.write(out, outputs.law_name(args.law), grade=grade)
    if gradescope is not None:
        outputs.write_json(*gradescope)
    if args.json:
        print(json.dumps(result))
    else:
        print(outputs.format_table(grade))
        if not grade.isolation.startswith("sandbox"):
            print(f"  isolation: {grade.isolation}")
    return errors.EXIT_OK if grade.score == 1.0 else errors.EXIT_CHECK_FAILED


def _gradescope(grade: g.Grade, path: Path | None | str) -> tuple[Path, dict[str, Any]] | None:
    """(path, results.json object) when asked for, built before anything is written.

    Raises:
        ScenarioError: a bad ``grading:`` rubric (then nothing is written).
    """
    return (Path(path), gradescope_results(grade)) if path else None


def _grade_folder(args: argparse.Namespace, folder: Path, limits: Limits, out: Path) -> int:
    laws = g.submissions(folder, args.cls)
    if not laws:
        raise ScenarioError("expected a folder of *.py laws, got none", source=str(folder))
    jobs = args.jobs or g.default_jobs()
    results = g.grade_many(laws, args.scenario, n=args.n, seed=args.seed, limits=limits,
                           trusted=args.trusted, jobs=jobs, backend=args.backend,
                           address=args.address)
    names = outputs.unique_names(laws)
    # Every Gradescope object first: a bad rubric is bad input before any file is written.
    scope = {item["law"]: _gradescope(item["grade"], args.gradescope and
                                      Path(args.gradescope) / f"{names[item['law']]}.json")
             for item in results if "grade" in item}
    rows = []
    worst = errors.EXIT_OK
    for item in results:
        name = names[item["law"]]
        if "error" in item:
            obj = outputs.write(out, name, error=outputs.load_error(item["law"], args.scenario,
                                                                    item["error"]))
            rows.append((name, "0", "-", f"cannot load: {obj['error']}"))
            if args.gradescope:
                outputs.write_json(Path(args.gradescope) / f"{name}.json",
                                   unloadable(item["error"]))
            worst = errors.EXIT_CHECK_FAILED
            if args.json:
                print(json.dumps(obj))
            continue
        grade: g.Grade = item["grade"]
        obj = outputs.write(out, name, grade=grade)
        gradescope = scope[item["law"]]
        if gradescope is not None:
            outputs.write_json(*gradescope)
        failing = [c for c in grade.check_names if grade.pass_rate(c) < 1.0]
        passed = sum(v.passed for v in grade.variants)
        rows.append((name, f"{grade.score:.3g}", f"{passed}/{len(grade.variants)}",
                     ", ".join(failing) or "-"))
        if grade.score < 1.0:
            worst = errors.EXIT_CHECK_FAILED
        if args.json:
            print(json.dumps(obj))
    if not args.json:
        how = ("no isolation (--trusted: the laws ran as your user)" if args.trusted else
               "each law in its sandbox")
        print(f"{len(laws)} laws on {args.scenario}, {args.n} hidden variants (seed {args.seed}), "
              f"{jobs} at once, {how}; results in {out}/")
        print(outputs.format_folder(rows))
    return worst
