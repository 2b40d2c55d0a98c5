"""What a grade prints and writes: the table, the results file, the worst variants' files.

A law's outputs are named by its file *and* class (:func:`law_name`), in the out folder
(``grades/`` by default)::

    grades/forgot_velocity_term.Law.json            the object of ``testbed grade --json``
    grades/forgot_velocity_term.Law/worst-p_T.yaml  the worst variant of each failing check

A grade replaces the earlier outputs of the same law (:func:`write`): the results file
lists the worst-variant files it wrote, and the next grade deletes those of them it does
not write again, and nothing else. Each worst-variant file is a scenario file (its
relative paths rewritten for its folder) that starts with the command that reruns it,
pasted from the folder where ``testbed grade`` ran.

Every law-supplied string reaches these outputs through sim.untrusted_text.
"""

from __future__ import annotations

import json
import os
import shlex
from pathlib import Path
from typing import Any

import yaml

from sim import atomic_files
from sim.grading.grade import COMPLETED, Grade, Variant
from sim.untrusted_text import one_line

RESULTS_SUFFIX = ".json"
WORST_GLOB = "worst-*.yaml"


# --- names ------------------------------------------------------------------------


def slug(text: str) -> str:
    """``text`` as a file name: letters, digits and ``-_.``, the rest ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text).strip("_.") or "law"


def law_name(spec: str) -> str:
    """The file name of a law's outputs: its file's stem (or module) and its class.

    ``subs/a.py:Law`` -> ``a.Law``; ``controllers.stop_to_rest:StopToRest`` ->
    ``controllers.stop_to_rest.StopToRest``: two classes of one file never share a name.
    """
    target, _, cls = spec.rpartition(":")
    stem = Path(target).stem if target.endswith(".py") else target
    return slug(f"{stem}.{cls}" if target else spec)


def unique_names(specs: list[str]) -> dict[str, str]:
    """Spec -> output name for a folder's laws, a suffix ``-2``, ``-3`` on a clash.

    Two file names that differ only in characters :func:`slug` replaces would share a
    name otherwise; the specs are taken in order, so the suffixes are stable.
    """
    seen: dict[str, int] = {}
    out: dict[str, str] = {}
    for spec in specs:
        name = law_name(spec)
        seen[name] = seen.get(name, 0) + 1
        out[spec] = name if seen[name] == 1 else f"{name}-{seen[name]}"
    return out


def rerun_command(scenario_file: str | Path, law: str) -> str:
    """``testbed run FILE --law LAW``, quoted for a POSIX shell.

    Paths stay as given (relative to the folder where ``testbed grade`` ran), so the
    command works pasted there. A law spec that is not printable is shown escaped
    (sim.untrusted_text): the command is then for reading, not for pasting.
    """
    parts = ["testbed", "run", str(scenario_file), "--law", law]
    return one_line(" ".join(shlex.quote(p) for p in parts))


# --- the results object --------------------------------------------------------------


def results(g: Grade) -> dict[str, Any]:
    """The object of ``testbed grade --json``, every law-supplied string on one line."""
    out = g.as_dict()
    out["law"] = one_line(out["law"])
    for v in out["variants"]:
        if v["reason"] is not None:
            v["reason"] = one_line(v["reason"])
    return out


def load_error(law: str, scenario: str, error: str) -> dict[str, Any]:
    """The results object of a law that could not be loaded (its score 0)."""
    return {"law": one_line(law), "scenario": scenario, "score": 0.0, "error": one_line(error)}


# --- the table ------------------------------------------------------------------------


def format_table(g: Grade) -> str:
    """Per-check pass rates, the score, the reasons, and the worst variants' reruns."""
    rows = [("check", "pass rate", "passed", "worst variant")]
    total = len(g.variants)
    for name in g.check_names:
        rate = g.pass_rate(name)
        worst = worst_variant(g, name)
        rows.append((name, f"{rate:.0%}", f"{round(rate * total)}/{total}",
                     "-" if worst is None else str(worst.index)))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(wd) for c, wd in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * wd for wd in widths))
    passed = sum(v.passed for v in g.variants)
    head = (f"{one_line(g.law)} on {g.scenario}: score {g.score:.3g} ({passed}/{total} "
            f"variants: the scenario and {g.n} hidden, seed {g.seed}; {g.rejected} infeasible "
            f"draws redrawn; {g.wall_time:.1f} s)")
    out = [head, *lines]
    for v in g.variants:
        if v.reason is not None:
            out.append(f"  variant {v.index}: {one_line(v.reason)}")
    for name, file in g.worst.items():
        out.append(f"  worst variant of {name}: {file}")
        out.append(f"    rerun: {rerun_command(file, g.law)}")
    return "\n".join(out)


def format_folder(rows: list[tuple[str, str, str, str]]) -> str:
    """The table of a folder's laws: (name, score, variants, failing checks) per law."""
    rows = [("law", "score", "variants", "failing checks"),
            *((one_line(a), b, c, one_line(d)) for a, b, c, d in rows)]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = ["  ".join([*(c.ljust(wd) for c, wd in zip(r[:3], widths, strict=True)), r[3]])
             for r in rows]
    lines.insert(1, "  ".join("-" * wd for wd in [*widths, 14]))
    return "\n".join(lines)


# --- the worst variants --------------------------------------------------------------


def worst_variant(g: Grade, name: str) -> Variant | None:
    """The variant that failed check ``name`` worst (None if every variant passed it)."""
    if name == COMPLETED:
        return next((v for v in g.variants if v.reason is not None), None)
    failed = [v for v in g.variants if not v.checks.get(name, (False, 0.0))[0]]
    with_check = [v for v in failed if name in v.checks]
    if with_check:
        return max(with_check, key=lambda v: v.checks[name][1])
    return failed[0] if failed else None


def _relocated(data: dict[str, Any], source: Path, folder: Path) -> dict[str, Any]:
    """``data`` with its file paths (plug-ins, an MJCF model) relative to ``folder``.

    A scenario's paths are relative to its own file; a copy in another folder must point
    at the same files.
    """
    def moved(path: str) -> str:
        if os.path.isabs(path):
            return path
        return os.path.relpath(source.parent / path, folder)

    out = dict(data)
    if out.get("plugins"):
        out["plugins"] = [moved(str(p)) for p in out["plugins"]]
    model = out.get("model")
    if isinstance(model, dict) and isinstance(model.get("mjcf"), str):
        out["model"] = {**model, "mjcf": moved(model["mjcf"])}
    return out


def worst_files(g: Grade, folder: Path) -> dict[str, tuple[Path, str]]:
    """Check -> (path, text) of the scenario file of its worst variant (failing checks only)."""
    files: dict[str, tuple[Path, str]] = {}
    source = Path(g.scenario)
    for name in g.check_names:
        v = worst_variant(g, name)
        if v is None:
            continue
        path = folder / f"worst-{slug(name)}.yaml"
        data = {"name": f"{source.stem}_variant{v.index}",
                **{k: x for k, x in v.data.items() if k != "name"}}
        why = one_line(v.reason) if v.reason else f"failed {', '.join(v.failed_checks)}"
        text = (f"# Variant {v.index} of {g.scenario} (seed {g.seed}), the worst for check "
                f"{name}: {why}\n# Rerun: {rerun_command(path, g.law)}\n"
                + yaml.safe_dump(_relocated(data, source, folder), sort_keys=False))
        files[name] = (path, text)
    return files


# --- writing ------------------------------------------------------------------------


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` at once (a temporary file beside it, then renamed)."""
    atomic_files.write_text(path, text)


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON at once; a value that is not JSON raises TypeError first."""
    write_text(path, json.dumps(obj, indent=1, allow_nan=False))


def _earlier_worst(results_file: Path, folder: Path) -> set[Path]:
    """The worst-variant files an earlier grade of this law wrote (from its results file).

    Only files inside the law's folder and named like one are taken: a results file
    edited by hand cannot make a grade delete anything else.
    """
    try:
        earlier = json.loads(results_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    listed = earlier.get("worst") if isinstance(earlier, dict) else None
    if not isinstance(listed, dict):
        return set()
    found = set()
    for file in listed.values():
        if isinstance(file, str):
            path = folder / Path(file).name  # by name: the grade may run from elsewhere
            if path.match(WORST_GLOB):
                found.add(path)
    return found


def write(out: Path, name: str, *, grade: Grade | None = None,
          error: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write a law's outputs in ``out``, replacing its earlier ones; the results object.

    ``grade`` for a graded law, else ``error`` (the object of a law that could not be
    loaded). The new files are written first, each at once, then the results file
    (which lists them), then the earlier worst-variant files not written again are
    deleted. ``grade.worst`` is set to the files written.
    """
    folder = out / name
    results_file = out / f"{name}{RESULTS_SUFFIX}"
    stale = _earlier_worst(results_file, folder)
    if grade is not None:
        files = worst_files(grade, folder)
        for path, text in files.values():
            write_text(path, text)
        grade.worst = {check: str(path) for check, (path, _) in files.items()}
        obj = {**results(grade), "worst": grade.worst}
    else:
        obj = {**(error or {}), "worst": {}}
    write_json(results_file, obj)
    for path in stale - {folder / Path(p).name for p in obj["worst"].values()}:
        path.unlink(missing_ok=True)
    if folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()
    obj.pop("worst")
    return obj
