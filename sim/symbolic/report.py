"""Printing derivations (``testbed derive``) and rendering formulas offline.

``render(model, fmt)`` gives the text, JSON or LaTeX of a robot's derived quantities.
``formula_image(lines, path)`` draws formulas with matplotlib's mathtext into a PNG
file: no TeX installation, no network, no script in the page.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import sympy as sp

from sim import errata
from sim.symbolic import cache, derive
from sim.symbolic.printed import errata_facts, facts_key


def render(model: str, fmt: str = "text") -> str:
    """The derived quantities of ``model`` as "text", "json" or "latex".

    Raises:
        ScenarioError: unknown model (key ``model``).
    """
    d = derive(model)
    if fmt == "json":
        return json.dumps(cache.to_json(d))
    lines = []
    for name, value in d.quantities.items():
        if fmt == "latex":
            lines.append(f"{latex_name(name)} = {sp.latex(value)}")
        else:
            lines.append(f"{name} = {value}")
    return "\n".join(lines)


def latex_name(name: str) -> str:
    r"""LaTeX of a quantity's name (``vdot_d_path_cubic`` -> ``\dot{v}_{d path cubic}``)."""
    special = {"lambda": r"\lambda", "Adot": r"\dot{A}", "vdot": r"\dot{v}", "tau": r"\tau",
               "FtMF": "F^T M F", "FtMEAdotF": r"F^T M E \dot{A} F", "EtMF": "E^T M F",
               "EtMEAdotF": r"E^T M E \dot{A} F", "MEAdot": r"M E \dot{A}", "q0": "q_0"}
    if name in special:
        return special[name]
    head, _, tail = name.partition("_")
    head = {"vdot": r"\dot{v}", "tau": r"\tau", "v": "v", "q2": "q_2", "p": "p", "pc": "p_c"}.get(head, head)
    return f"{head}_{{{tail.replace('_', ' ')}}}" if tail else head


def mathtext(expr: object) -> str:
    """LaTeX of a sympy expression in the subset matplotlib's mathtext draws."""
    s = sp.latex(expr, mat_delim="(", mat_str="matrix", fold_short_frac=True)
    return s.replace(r"\operatorname{acos}", r"\arccos").replace(r"\left(\begin{matrix}", "(").replace(
        r"\end{matrix}\right)", ")").replace(r"\\", "; ").replace("&", ", ")


def formula_image(lines: list[str], path: Path, *, fontsize: float = 11.0) -> Path:
    """Draw text lines (each may hold $...$ mathtext) into a PNG file; returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Lines with a fraction need more room than plain ones [in].
    heights = [0.55 if "\\frac" in line else 0.3 for line in lines]
    total = sum(heights) + 0.1
    fig = plt.figure(figsize=(10, total))
    y = total - 0.05
    for line, h in zip(lines, heights, strict=True):
        y -= h
        fig.text(0.005, (y + 0.3 * h) / total, line, fontsize=fontsize, va="baseline", ha="left")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=110, bbox_inches="tight", pad_inches=0.08,
                facecolor="white")
    plt.close(fig)
    return path


def errata_section(fig_dir: Path) -> list[tuple[str, str, Path]]:
    """Per erratum: (id, what, PNG of printed / derived / difference / where it vanishes).

    Each image is kept in the on-disk cache (sim.symbolic.cache) under a key of the facts'
    own key (sim.symbolic.printed.facts_key), the fact, this module's source and
    matplotlib's version: a report whose facts did not change copies the images instead
    of printing and drawing them again.
    """
    from importlib.metadata import version

    evidence = errata_facts()
    common = [facts_key(), version("matplotlib")]
    folder = cache.cache_dir().parent / "formulas"
    out = []
    for erratum in errata.ERRATA:
        for fact in evidence.get(erratum.id, []):
            slug = "".join(ch if ch.isalnum() else "_" for ch in fact.key)
            path = fig_dir / f"erratum_{erratum.id}_{slug}.png"
            key = cache.source_key([Path(__file__)], [*common, erratum.id, fact.key])
            cached = folder / f"{key}.png"
            data = cache.read_bytes(cached)
            if data is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            else:
                formula_image(_fact_lines(fact), path)
                cache.write_bytes(cached, path.read_bytes())
            out.append((erratum.id, fact.title, path))
    return out


def _fact_lines(fact: Any) -> list[str]:
    """The lines of a fact's image: its title, printed, derived, difference, where it vanishes."""
    lines = [f"eq. {fact.key}: {fact.title}"]
    for label, p, d, x in fact.entries():
        if fact.numeric:
            lines += [f"printed: {_numbers(fact.printed_text)}",
                      f"derived: {_numbers(d, 4)}",
                      f"derived $-$ printed: {_numbers(x, 4)}"]
        else:
            at = f" {label}" if label else ""
            lines += [f"printed{at}: ${mathtext(p)}$", f"derived{at}: ${mathtext(d)}$",
                      f"derived $-$ printed{at}: ${mathtext(x)}$"]
    lines.append(_plain(fact.vanishes))
    return lines


def _numbers(x: object, digits: int | None = None) -> str:
    import numpy as np

    a = np.asarray(x, dtype=object if digits is None else float)
    if digits is not None:
        a = np.vectorize(lambda v: f"{v:.{digits}f}")(a)
    return str(a.tolist()).replace("'", "")


def _plain(text: str) -> str:
    """Text outside $...$ for mathtext: only $ is special there."""
    return text.replace("$", "\\$").replace("**", "^").replace("*", "·")
