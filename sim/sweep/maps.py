"""The robustness map of a sweep, and the sweep's page: ``logs/<name>.sweep.html``.

The map puts each episode at its values of two swept keys (``--map KEY1,KEY2``; by
default the first two numeric keys of the section). The left panel says whether every
check passed there (infeasible draws and failed runs apart); the right one colours the
error of one check (``--map-check``; by default the check that failed most often, else
the one nearest its tolerance; a bound check's margin instead, negative past the bound).
A star marks the scenario's own point (the exam's).
On the page each point's hover text gives the episode's drawn values and every check's
error, and for a bound check the measured value and its margin (negative: past the bound).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sim import atomic_files
from sim.distributions import full_mapping, get_key
from sim.document import Document
from sim.errors import ScenarioError
from sim.sweep.episodes import ERROR, FAILED, INFEASIBLE, PASSED, Row
from sim.sweep.results import SweepResult, Worst, check_columns, check_row

# The radius of a point's hover area on the page [px].
HOVER_RADIUS = 6


def _numeric(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def candidate_keys(result: SweepResult) -> list[str]:
    """Drawn keys with numbers in every row, the section's first, then the defaults'."""
    seen: dict[str, None] = dict.fromkeys(result.keys)
    for r in result.rows:
        seen.update(dict.fromkeys(r.values))
    out = []
    for k in seen:
        vals = [r.values.get(k) for r in result.rows]
        if vals and all(_numeric(v) for v in vals) and len(set(vals)) > 1:
            out.append(k)
    return out


def map_keys(result: SweepResult, keys: tuple[str, str] | None) -> tuple[str, str] | None:
    """The two keys of the map: the asked ones (checked), else the first two candidates.

    Raises:
        ScenarioError: an asked key that was not drawn with numbers (exit 2).
    """
    if keys is not None:
        have = candidate_keys(result) if result.rows else []
        for k in keys:
            if k not in have:
                raise ScenarioError(f"expected two drawn keys with numbers ({', '.join(have) or 'none'}"
                                    f"), got {k!r}", key="--map")
        return keys
    cands = candidate_keys(result)
    return (cands[0], cands[1]) if len(cands) >= 2 else None


def chosen_check(result: SweepResult, name: str | None) -> Worst | None:
    """The check coloured on the map: ``name``, else the most failed, else nearest its tol.

    Raises:
        ScenarioError: no check of that name (exit 2).
    """
    worst = result.worst
    if name is not None:
        for w in worst:
            if w.name == name:
                return w
        raise ScenarioError(f"expected one of {', '.join(w.name for w in worst)}, got {name!r}",
                            key="--map-check")
    if not worst:
        return None

    def closeness(w: Worst) -> float:
        return w.error / w.tol if w.tol > 0 else w.error

    return max(worst, key=lambda w: (w.n_failed, np.nan_to_num(closeness(w), nan=np.inf)))


def nominal_value(result: SweepResult, key: str) -> Any:
    """The scenario's own value of ``key`` (None if it has none)."""
    if key in result.nominal:
        return result.nominal[key]
    try:
        return get_key(full_mapping(result.scenario), key)
    except KeyError:
        return None


def hover_text(row: Row, keys: tuple[str, str]) -> str:
    """One episode as its point's hover text: drawn values, status, the checks' numbers.

    Every bound check with its measured value, the bound and the margin left inside it
    (negative: how far past it); a comparison with its error and tolerance when it failed.
    """
    def num(v: Any) -> str:
        return f"{v:.4g}" if _numeric(v) else str(v)

    kx, ky = keys
    parts = [f"episode {row.index}: {kx} = {num(row.values.get(kx))}, "
             f"{ky} = {num(row.values.get(ky))}; {row.status}"]
    if row.reason:
        parts.append(row.reason)
    passed = 0
    for c in row.checks:
        verdict = "ok" if c[3] else "FAILED"
        unit = f" {c[7]}" if len(c) > 7 and c[7] else ""
        if len(c) > 6 and c[6]:
            value = "nan" if c[4] is None else f"{c[4]:.4g}"
            margin = "nan" if c[5] is None else f"{c[5]:.3g}"
            parts.append(f"{c[0]} = {value}{unit} ({c[6]}, margin {margin}) {verdict}")
        elif not c[3]:
            parts.append(f"{c[0]}: error {c[1]:.3g}{unit} (tol {c[2]:.3g}) {verdict}")
        else:
            passed += 1
    if passed:
        parts.append(f"{passed} comparison(s) within tolerance")
    return "; ".join(parts)


def draw_map(result: SweepResult, keys: tuple[str, str], check: Worst | None, path: Path, *,
             hover: list[tuple[float, float, str]] | None = None) -> Path:
    """Write the map (PNG) at ``path``, atomically.

    ``hover``: a list to fill with (x, y, text) per episode and panel: the point's pixel
    position in the PNG (from its top left) and its hover_text, for the page's image map.
    """
    import matplotlib

    matplotlib.use("Agg")  # no display needed, ever
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    kx, ky = keys
    rows = result.rows
    x = np.array([r.values[kx] for r in rows], dtype=float)
    y = np.array([r.values[ky] for r in rows], dtype=float)
    status = np.array([r.status for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), sharex=True, sharey=True)
    ax = axes[0]
    styles = ((PASSED, "o", "tab:green", "every check passed"),
              (FAILED, "X", "tab:red", "a check failed"),
              (ERROR, "^", "black", "the run failed"),
              (INFEASIBLE, ".", "0.6", "infeasible (refused by the set-up)"))
    for st, marker, colour, label in styles:
        sel = status == st
        if sel.any():
            ax.scatter(x[sel], y[sel], marker=marker, c=colour, s=28,
                       label=f"{label} ({int(sel.sum())})")
    ax.set_title(f"pass/fail of {len(rows)} episodes")
    ax = axes[1]
    if check is not None and check.bound:
        # A bound check: its margin, the measured value's distance inside the bound.
        i = [c[0] for c in next(r.checks for r in rows if r.checks)].index(check.name)
        sel = np.array([bool(r.checks) for r in rows])
        margin = np.array([np.nan if not r.checks or r.checks[i][5] is None
                           else r.checks[i][5] for r in rows], dtype=float)[sel]
        finite = margin[np.isfinite(margin)]
        span = float(np.abs(finite).max()) if finite.size else 1.0
        sc = ax.scatter(x[sel], y[sel], c=margin, cmap="RdYlGn", vmin=-span, vmax=span, s=28)
        bar = fig.colorbar(sc, ax=ax)
        bar.set_label(f"{check.name} margin ({check.bound}; negative: past it)"
                      + (f" [{check.unit}]" if check.unit else ""))
        failed = sel & np.array([bool(r.checks) and not r.checks[i][3] for r in rows])
        if failed.any():
            ax.scatter(x[failed], y[failed], facecolors="none", edgecolors="tab:red", s=80,
                       linewidths=1.2, label=f"{check.name} failed ({int(failed.sum())})")
        ax.set_title(f"margin of {check.name} ({check.bound})")
    elif check is not None:
        i = [c[0] for c in next(r.checks for r in rows if r.checks)].index(check.name)
        sel = np.array([bool(r.checks) for r in rows])
        err = np.array([r.checks[i][1] if r.checks else np.nan for r in rows], dtype=float)
        e = err[sel]
        pos = e[np.isfinite(e) & (e > 0)]
        norm = LogNorm(vmin=pos.min(), vmax=pos.max()) if pos.size and pos.max() > pos.min() else None
        shown = np.where(np.isfinite(e) & (e > 0), e, np.nan if norm is not None else e)
        # An error of 0 (inside a bound) has no place on a log scale: grey.
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
        sc = ax.scatter(x[sel], y[sel], c=shown, cmap=cmap, norm=norm, s=28,
                        plotnonfinite=True)
        bar = fig.colorbar(sc, ax=ax)
        bar.set_label(f"{check.name} error (tol {check.tol:.3g})")
        failed = sel & np.array([bool(r.checks) and not r.checks[i][3] for r in rows])
        if failed.any():
            ax.scatter(x[failed], y[failed], facecolors="none", edgecolors="tab:red", s=80,
                       linewidths=1.2, label=f"{check.name} failed ({int(failed.sum())})")
        ax.set_title(f"error of {check.name} (grey: 0)")
    nominal = {k: nominal_value(result, k) for k in keys}
    for ax in axes:
        if _numeric(nominal[kx]) and _numeric(nominal[ky]):
            ax.scatter([nominal[kx]], [nominal[ky]], marker="*", s=260, c="gold",
                       edgecolors="black", linewidths=1.0, zorder=5, label="the scenario's point")
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # below the plane, off the points
            ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2,
                      frameon=False)
    fig.suptitle(f"{result.scenario.name}: robustness over ({kx}, {ky}), seed {result.seed}")
    fig.tight_layout()
    dpi = 100
    if hover is not None:
        fig.canvas.draw()
        height = fig.get_size_inches()[1] * dpi
        texts = [hover_text(r, keys) for r in rows]
        for ax in axes:
            # Display coordinates at the figure's dpi, y from the bottom: flip for HTML.
            pts = ax.transData.transform(np.column_stack([x, y])) * dpi / fig.dpi
            hover += [(float(px), float(height - py), text)
                      for (px, py), text in zip(pts, texts, strict=True)
                      if np.isfinite(px) and np.isfinite(py)]
    try:
        with atomic_files.replacing(path, suffix=".png") as tmp:  # savefig's format by suffix
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def write_page(result: SweepResult, path: Path, *, map_png: Path | None, note: str = "",
               hover: list[tuple[float, float, str]] | None = None) -> Path:
    """The sweep's HTML page: the summary, the table of checks, the map, atomically.

    ``hover``: the map's points (draw_map's), each given its hover text on the page.
    """
    doc = Document()
    n = len(result.rows)
    doc.h(1, f"Sweep of {result.scenario.name}")
    doc.p(f"{n} episodes of {result.n} (seed {result.seed}, law `{result.law}`, backend "
          f"{result.backend}, {result.workers} worker(s)), {result.wall_time:.1f} s"
          + (" — interrupted" if result.interrupted else "") + ".")
    doc.p(f"Every check passed in {result.count(PASSED)} episodes, a check failed in "
          f"{result.count(FAILED)}, the run failed in {result.count(ERROR)}; "
          f"{result.count(INFEASIBLE)} episodes had no feasible draw, and {result.redraws} "
          "infeasible draws were drawn again.")
    doc.p("Drawn keys: " + (", ".join(f"`{k}`" for k in result.keys) or "the exercise's defaults")
          + ("; the table file: `" + result.table.name + "`" if result.table else "") + ".")
    doc.table(check_columns(), [check_row(w) for w in result.worst])
    if map_png is not None:
        doc.image("robustness map (hover over a point: its episode's values, each check's "
                  "error, a bound's measured value and margin)", map_png.name,
                  areas=[(px, py, HOVER_RADIUS, text) for px, py, text in (hover or ())])
    elif note:
        doc.p(note)
    return atomic_files.write_text(path, doc.html(f"sweep {result.scenario.name}"))
