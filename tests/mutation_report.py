"""The kill rate of the last ``mutmut run`` (``make mutate``), per module and in all.

Reads mutmut's results under mutants/ (one ``.meta`` file per mutated module). The kill
rate is killed / (total - skipped); timeouts are shown apart (a mutant that loops is
caught, but not by a test's verdict). Survivors are listed by ``mutmut results``.

Run: ``python -m tests.mutation_report``.
"""

from __future__ import annotations

import collections
import json
import sys
from pathlib import Path

from mutmut.stats import status_by_exit_code

MUTANTS = Path("mutants")
COLUMNS = ("killed", "survived", "timeout", "no tests", "skipped", "not checked", "other")


def tally(meta: Path) -> collections.Counter[str]:
    """Mutants of one module by status."""
    out: collections.Counter[str] = collections.Counter()
    for code in json.loads(meta.read_text())["exit_code_by_key"].values():
        status = status_by_exit_code[code]
        out[status if status in COLUMNS else "other"] += 1
    return out


def rate(c: collections.Counter[str], *, checked: bool = False) -> str:
    """killed / (total - skipped), or / the mutants checked (a run stopped early), in %."""
    n = sum(c.values()) - c["skipped"] - (c["not checked"] if checked else 0)
    return f"{100 * c['killed'] / n:5.1f} %" if n else "    -"


def main() -> int:
    """Print the table; exit status 1 without results."""
    metas = sorted(MUTANTS.rglob("*.py.meta"))
    if not metas:
        print("no mutmut results under mutants/: run `make mutate`")
        return 1
    total: collections.Counter[str] = collections.Counter()
    print(f"{'module':44s} {'total':>6s} " + " ".join(f"{c:>8s}" for c in COLUMNS[:4])
          + f" {'rate':>8s} {'checked':>8s}")
    for meta in metas:
        c = tally(meta)
        if not c:
            continue
        total += c
        name = str(meta.relative_to(MUTANTS))[: -len(".meta")]
        print(f"{name:44s} {sum(c.values()):6d} "
              + " ".join(f"{c[k]:8d}" for k in COLUMNS[:4])
              + f" {rate(c):>8s} {rate(c, checked=True):>8s}")
    print(f"{'all':44s} {sum(total.values()):6d} "
          + " ".join(f"{total[k]:8d}" for k in COLUMNS[:4])
          + f" {rate(total):>8s} {rate(total, checked=True):>8s}")
    rest = {k: total[k] for k in COLUMNS[4:] if total[k]}
    if rest:
        print("also:", ", ".join(f"{k} {v}" for k, v in rest.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
