"""What a grade writes and prints: the table, the worst variants' scenario files.

For each failing check the worst variant (largest error over tolerance, else the first
that failed it) is written as a scenario file that reruns it:
``testbed run FILE --law LAW``.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from sim.grading.grade import COMPLETED, Grade, Variant


def format_table(g: Grade) -> str:
    """Per-check pass rates, the score, and the reasons of the variants without checks."""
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
    head = (f"{g.law} on {g.scenario}: score {g.score:.3g} ({passed}/{total} variants: the "
            f"scenario and {g.n} hidden, seed {g.seed}; {g.rejected} infeasible draws redrawn; "
            f"{g.wall_time:.1f} s)")
    out = [head, *lines]
    for v in g.variants:
        if v.reason is not None:
            out.append(f"  variant {v.index}: {v.reason}")
    for name, file in g.worst.items():
        out.append(f"  worst variant of {name}: {file}")
    return "\n".join(out)


def worst_variant(g: Grade, name: str) -> Variant | None:
    """The variant that failed check ``name`` worst (None if every variant passed it)."""
    if name == COMPLETED:
        return next((v for v in g.variants if v.reason is not None), None)
    failed = [v for v in g.variants if not v.checks.get(name, (False, 0.0))[0]]
    with_check = [v for v in failed if name in v.checks]
    if with_check:
        return max(with_check, key=lambda v: v.checks[name][1])
    return failed[0] if failed else None


def slug(text: str) -> str:
    """``text`` as a file name: letters, digits and ``-_.``, the rest ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text).strip("_") or "law"


def write_worst(g: Grade, folder: Path) -> dict[str, str]:
    """One scenario file per failing check, of its worst variant; check -> path."""
    written: dict[str, str] = {}
    for name in g.check_names:
        v = worst_variant(g, name)
        if v is None:
            continue
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"worst-{slug(name)}.yaml"
        stem = Path(g.scenario).stem
        data = {"name": f"{stem}_variant{v.index}", **{k: x for k, x in v.data.items() if k != "name"}}
        why = v.reason or f"failed {', '.join(v.failed_checks)}"
        text = (f"# Variant {v.index} of {g.scenario} (seed {g.seed}), the worst for check "
                f"{name}: {why}\n# Rerun: testbed run {path.name} --law {g.law}\n"
                + yaml.safe_dump(data, sort_keys=False))
        write_text(path, text)
        written[name] = str(path)
    return written


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` at once (a temporary file beside it, then renamed)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
