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
from sim.grading.remote import Limits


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


def _json_default(x: Any) -> Any:
    raise TypeError(f"not JSON: {type(x).__name__}")


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=_json_default), encoding="utf-8")
    tmp.replace(path)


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
    grade = g.grade(args.law, args.scenario, n=args.n, seed=args.seed, limits=limits,
                    trusted=args.trusted)
    _finish(grade, out / g._slug(Path(args.law.rpartition(":")[0]).stem or args.law),
            args.gradescope and Path(args.gradescope))
    if args.json:
        print(json.dumps(grade.as_dict()))
    else:
        print(g.format_table(grade))
        if not grade.isolation.startswith("sandbox"):
            print(f"  isolation: {grade.isolation}")
    return errors.EXIT_OK if grade.score == 1.0 else errors.EXIT_CHECK_FAILED


def _finish(grade: g.Grade, folder: Path, gradescope: Path | None | str) -> None:
    """Write the worst variants, the results file and the Gradescope file of one law."""
    grade.worst = g.write_worst(grade, folder)
    _write_json(folder.with_suffix(".json"), grade.as_dict())
    if gradescope:
        _write_json(Path(gradescope), g.gradescope(grade))


def _grade_folder(args: argparse.Namespace, folder: Path, limits: Limits, out: Path) -> int:
    laws = g.submissions(folder, args.cls)
    if not laws:
        raise ScenarioError("expected a folder of *.py laws, got none", source=str(folder))
    jobs = args.jobs or g.default_jobs()
    results = g.grade_many(laws, args.scenario, n=args.n, seed=args.seed, limits=limits,
                           trusted=args.trusted, jobs=jobs, backend=args.backend,
                           address=args.address)
    rows = [("law", "score", "variants", "failing checks")]
    worst = errors.EXIT_OK
    for item in results:
        stem = Path(item["law"].rpartition(":")[0]).stem
        gs = Path(args.gradescope) / f"{stem}.json" if args.gradescope else None
        if "error" in item:
            _write_json(out / f"{stem}.json", {"law": item["law"], "scenario": args.scenario,
                                               "score": 0.0, "error": item["error"]})
            rows.append((stem, "0", "-", f"cannot load: {item['error']}"))
            worst = errors.EXIT_CHECK_FAILED
            if args.json:
                print(json.dumps({"law": item["law"], "score": 0.0, "error": item["error"]}))
            continue
        grade: g.Grade = item["grade"]
        _finish(grade, out / g._slug(stem), gs)
        failing = [c for c in grade.check_names if grade.pass_rate(c) < 1.0]
        passed = sum(v.passed for v in grade.variants)
        rows.append((stem, f"{grade.score:.3g}", f"{passed}/{len(grade.variants)}",
                     ", ".join(failing) or "-"))
        if grade.score < 1.0:
            worst = errors.EXIT_CHECK_FAILED
        if args.json:
            print(json.dumps(grade.as_dict()))
    if not args.json:
        widths = [max(len(r[i]) for r in rows) for i in range(3)]
        lines = ["  ".join([*(c.ljust(wd) for c, wd in zip(r[:3], widths, strict=True)), r[3]])
                 for r in rows]
        lines.insert(1, "  ".join("-" * wd for wd in [*widths, 14]))
        how = ("no isolation (--trusted: the laws ran as your user)" if args.trusted else
               "each law in its sandbox")
        print(f"{len(laws)} laws on {args.scenario}, {args.n} hidden variants (seed {args.seed}), "
              f"{jobs} at once, {how}; results in {out}/")
        print("\n".join(lines))
    return worst


