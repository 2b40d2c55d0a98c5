"""A sweep keeps every bound check's measured value and margin, per episode.

In the rows, the table ``testbed sweep`` prints, the Parquet (or CSV) file and the hover
text of the map's points; a comparison keeps its error and tolerance as before.
"""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.image  # noqa: E402

from sim.scenario import parse  # noqa: E402
from sim.sweep import maps, results  # noqa: E402
from sim.sweep.run import sweep  # noqa: E402
from tests.conftest import EX1_SWEEP, ROOT  # noqa: E402

EX1 = EX1_SWEEP  # exercise 1 [ii], 50 steps, the obstacle's centre drawn
ZERO = f"{ROOT / 'tests' / 'laws' / 'ex1.py'}:Zero"  # J q'_r = 0: task_velocity far past


@pytest.fixture(scope="module")
def runs():
    scenario = parse(EX1, source="ex1_margins.yaml")
    return (sweep(scenario, n=4, seed=0, workers=1, batch=False),
            sweep(scenario, n=4, seed=0, workers=1, batch=False, law=ZERO))


def test_each_row_keeps_a_bounds_value_and_margin(runs):
    good, zero = runs
    for res, holds in ((good, True), (zero, False)):
        for row in res.rows:
            cell = next(c for c in row.checks if c.name == "task_velocity")
            assert cell.bound == "<= 1e-08" and cell.unit == "m/s"
            assert cell.margin == pytest.approx(1e-8 - cell.value, abs=1e-18)
            assert (cell.margin >= 0) is holds and cell.passed is holds
            if not holds:  # the task velocity missed entirely: at least |pdot_d| at t = 0
                assert cell.value >= np.abs(EX1["task"]["pdot_d"]).max() - 1e-12
                assert cell.error == pytest.approx(cell.value - 1e-8)
            comparison = next(c for c in row.checks if c.name == "qdot_r_ii")
            assert comparison.value is None and comparison.margin is None
            assert comparison.bound == ""


def test_the_worst_of_a_bound_is_its_least_margin_with_the_value_there(runs):
    _, zero = runs
    w = next(w for w in zero.worst if w.name == "task_velocity")
    margins = {r.index: next(c for c in r.checks if c.name == "task_velocity").margin
               for r in zero.rows}
    assert w.episode == min(margins, key=margins.get) and w.margin == min(margins.values())
    assert w.as_dict()["value"] == w.value and w.as_dict()["bound"] == "<= 1e-08"
    table = results.format_table(zero)
    head = [h.strip() for h in table.splitlines()[1].split("  ") if h.strip()]
    assert head[:6] == ["check", "worst error", "tol", "bound", "worst value", "least margin"]
    row = next(line for line in table.splitlines() if line.startswith("task_velocity "))
    assert f"{w.value:.4g}" in row and f"{w.margin:.4g}" in row and "<= 1e-08" in row


def test_the_table_file_has_value_margin_and_bound_columns(runs, tmp_path):
    _, zero = runs
    path = results.write_table(zero.rows, results.table_path(tmp_path, "z"))
    cols = results.read_table(path)
    cells = [next(c for c in r.checks if c.name == "task_velocity") for r in zero.rows]
    values = [float(v) for v in cols["check.task_velocity.value"]]
    margins = [float(v) for v in cols["check.task_velocity.margin"]]
    assert values == pytest.approx([c.value for c in cells])
    assert margins == pytest.approx([c.margin for c in cells])
    assert set(cols["check.task_velocity.bound"]) == {"<= 1e-08"}
    assert "check.qdot_r_ii.value" not in cols  # a comparison has none


def test_the_maps_points_carry_hover_texts_at_their_pixels(runs, tmp_path):
    good, zero = runs
    keys = maps.map_keys(good, None)
    for res in (good, zero):
        hover: list = []
        png = maps.draw_map(res, keys, maps.chosen_check(res, "task_velocity"),
                            tmp_path / f"{len(res.rows)}{res.law[-4:]}.png", hover=hover)
        assert len(hover) == 2 * len(res.rows)  # one per point and panel
        image = matplotlib.image.imread(png)[..., :3]
        for (x, y, text), row in zip(hover[: len(res.rows)], res.rows, strict=True):
            cell = next(c for c in row.checks if c.name == "task_velocity")
            assert text.startswith(f"episode {row.index}: {keys[0]} = ")
            assert f"task_velocity = {cell.value:.4g} m/s (<= 1e-08, margin {cell.margin:.3g})" \
                in text
            # The left panel's marker at that pixel: green where it passed, red where not.
            r, g, b = image[int(round(y)), int(round(x))]
            assert (g > r + 0.2) if row.passed else (r > g + 0.2), (row.status, r, g, b)
    page = maps.write_page(zero, tmp_path / "z.html", map_png=png, hover=hover)
    html = page.read_text()
    assert html.count("<area shape='circle'") == len(hover) and "usemap='#map" in html
    first = next(c for c in zero.rows[0].checks if c.name == "task_velocity")
    assert f"margin {first.margin:.3g})" in html and first.margin < -0.3
