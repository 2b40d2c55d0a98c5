"""The report: per run its verdict, its diagnosis and figures of what matters; the errata.

``testbed report [DIR]`` reads the results ``testbed check`` and ``testbed run`` left in
``logs/`` (``<name>.json``, the object of ``testbed run --json`` with the scenario it
ran, and ``<name>.npz``, the recorded arrays). With DIR it reports every scenario file
of DIR (re-running one whose results are missing or older than its file) and the
``run --law`` results of those scenarios; without, every result in the logs folder. It
writes ``logs/report.md`` and ``logs/report.html`` with figures in ``logs/figures/``.

The runs that did not go as expected come first, each with its law (file:Class), its
diagnosis (sim.diagnosis) and its checks, failing ones first. Which figures a run gets
depends only on what it recorded:

- q(t) of the robot's joints, with q_f (a check named ``q_f``/``q_T``) dashed;
- the law's command;
- one figure per recorded signal (clearance, lambda, line distance, ...);
- the end effector's path in the robot's plane, with the obstacle, segment AB and
  desired path when the scenario has them;
- across scenarios, the clearances of every run that recorded one, overlaid
  (exercise 1's [i] against [ii]).

Each figure draws the exercise's reference curves of its series (sim.curves: the plan,
lambda = 0, the exam's law at the recorded states) with the tolerance band of the check
it illustrates. The title and introduction name the exercises present. The errata are
listed only when a run shows one: a scenario of the exam's exercises that declares it
(``errata:``) and runs the exam's data, i.e. its robot parameters are the exam's (the
defaults of the robot's parameter schema). A copy of ex3.yaml with other A, B is not
evidence of E11-E14, and a plug-in exercise never is.

The results it reads and writes are sim.saved_runs', its figures sim.report_figures',
and the document it renders twice (markdown, HTML) a sim.document.Document.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import mujoco
import rerun

from sim import atomic_files, registry
from sim.checks import format_value
from sim.document import Document
from sim.errata import ERRATA
from sim.errors import ScenarioError, TestbedError
from sim.render import render_stills
from sim.report_figures import FIGURES, clearance_comparison, figures_of
from sim.saved_runs import LOGS_DIR, Run, expectation, load_results, load_run
from sim.scenario import Scenario
from sim.table import VERDICT_COLUMNS, failing_first, verdict_cells


def _anchor(name: str) -> str:
    return "scenario-" + re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def _check_rows(summary: dict[str, Any]) -> list[list[str]]:
    """The verdict table's rows of a run (sim.table: failing checks first)."""
    return [verdict_cells(c) for c in failing_first(summary.get("checks", []))]


def shows_exam_errata(scenario: Scenario | None) -> bool:
    """Whether the errata a scenario declares count as the exam's evidence.

    Only a scenario of the exam's own exercises, on the exam's data: its robot
    parameters are the exam's, the defaults of the robot's parameter schema. A copy of
    ex3.yaml with other A, B keeps ``errata:`` but shows none of E11-E14's numbers.
    """
    if scenario is None or not scenario.errata:
        return False
    try:
        if registry.of(scenario).name not in registry.exam_exercises():
            return False
        params = scenario.robot_params
        return bool(params == type(params)())
    except (TestbedError, TypeError, ValueError):
        return False


def _order(runs: list[Run]) -> list[Run]:
    """Runs not as expected first (those that failed first among them), then the others."""
    def rank(r: Run) -> int:
        if r.summary is None or not r.as_expected:
            return 0 if r.summary is None or not r.passed else 1
        return 2 if not r.passed else 3

    return sorted(runs, key=rank)  # stable: each group keeps the folder's order


def _diagnosis_short(summary: dict[str, Any] | None) -> str:
    d = (summary or {}).get("diagnosis")
    if not d:
        return "-"
    if d.get("terms"):
        return ", ".join(f"`{t['id']}` {t['coefficient']:+.3g}" for t in d["terms"])
    return "no term named"


def _title(runs: list[Run]) -> tuple[str, str]:
    """The report's title and its introduction, from the exercises of the runs."""
    present: dict[str, Any] = {}
    for r in runs:
        if r.scenario is not None:
            try:
                e = registry.of(r.scenario)
            except TestbedError:
                continue
            present.setdefault(e.name, e)
    exam = set(registry.exam_exercises())
    if present and set(present) <= exam:
        title = "Testbed report: the exam's controllers in MuJoCo, analytic vs simulated"
    elif present:
        title = "Testbed report: " + "; ".join(e.title for e in present.values())
    else:
        title = "Testbed report"
    intro = "; ".join(f"`{name}`: {e.title}" + ("" if name in exam else " (a plug-in exercise)")
                      for name, e in present.items())
    return title, (f"Exercises: {intro}." if intro else "")


def build_report(runs: list[Run], fig_dir: Path, stills: dict[str, Path], stills_note: str,
                 rel: Path, *, logs: str | Path | None = None) -> Document:
    """The document of ``runs``; image paths are written relative to ``rel``.

    ``logs`` is the results folder as the user named it (default ``rel``), for the
    text that says where the recordings are.
    """
    logs_text = str(logs if logs is not None else rel)
    doc = Document()
    title, intro = _title(runs)
    doc.title = title
    doc.h(1, title)
    ordered = _order(runs)
    doc.p((f"{intro} " if intro else "")
          + f"Each run's recording is `{Path(logs_text) / '<name>.rrd'}` (open it with "
          f"`rerun {Path(logs_text) / '<name>.rrd'}`). The runs that did not go as expected "
          f"come first. MuJoCo {mujoco.__version__}, rerun-sdk {rerun.__version__}.")
    rows = []
    for r in ordered:
        link = f"[{r.name}](#{_anchor(r.name)})"
        law = f"`{r.law}`" if r.law else "-"
        if r.summary is None:
            rows.append([link, law, "-", "-", "-", "ERROR", "-"])
            continue
        failure = r.summary.get("failure")
        robot = r.scenario.robot_name if r.scenario else "-"
        if failure:
            rows.append([link, law, robot, expectation(r.summary)[0], "-",
                         f"NO: simulation failed at step {failure['step']}",
                         _diagnosis_short(r.summary)])
            continue
        checks = r.summary.get("checks", [])
        n_pass = sum(c["passed"] for c in checks)
        expect, as_expected = expectation(r.summary)
        rows.append([link, law, robot, expect, f"{n_pass}/{len(checks)}",
                     "yes" if as_expected else "NO", _diagnosis_short(r.summary)])
    doc.table(["run", "law", "robot", "expect", "checks passed", "as expected", "diagnosis"],
              rows)

    doc.p("How to read a run: its law, then the diagnosis of its commands (which term of "
          "the exam's law they differ by, and how: advice, never a verdict), then its checks, "
          "failing ones first. Each check is a `requirement` (what any correct law meets), "
          "a `design` closed form of the exam's own plan, or a `model` closed form of the "
          "robot against MuJoCo. Each figure draws the reference curves dashed and the "
          "tolerance band of the check it illustrates shaded. Scenarios with "
          "`expect: {fail: [...]}` run a formula as printed where the errata show it "
          "wrong: exactly those checks must fail, and they are the evidence.")
    unexpected = [r for r in ordered if not r.as_expected]
    sections = [("Runs not as expected", unexpected),
                ("Runs as expected", [r for r in ordered if r.as_expected])]
    for heading, group in sections:
        if not group:
            continue
        doc.h(2, heading)
        for r in group:
            _run_section(doc, r, rel)

    comparisons = clearance_comparison(runs, fig_dir)
    if comparisons:
        doc.h(2, "Comparisons")
        for caption, png in comparisons:
            doc.image(caption, str(_relative(png, rel)))

    doc.h(2, "Robots")
    if stills:
        for robot, png in stills.items():
            doc.image(f"{robot}", str(_relative(png, rel)), small=True)
    if stills_note:
        doc.p(stills_note)

    shown: dict[str, list[str]] = {}
    for r in runs:
        if shows_exam_errata(r.scenario):
            assert r.scenario is not None
            for eid in r.scenario.errata:
                shown.setdefault(eid, []).append(f"[{r.name}](#{_anchor(r.name)})")
    if shown:
        doc.h(2, "Errata of the printed solution")
        doc.p("Each erratum with the runs that show it: scenarios of the exam's exercises "
              "that declare it (their `errata:` key) and run the exam's data (its robot "
              "parameters).")
        known = {e.id for e in ERRATA}
        rows = [[e.id, str(e.exercise), e.summary, ", ".join(shown.get(e.id, [])) or "-"]
                for e in ERRATA]
        rows += [[eid, "?", "not an erratum id of the exam", ", ".join(names)]
                 for eid, names in shown.items() if eid not in known]
        doc.table(["id", "exercise", "erratum", "shown by"], rows)
        _errata_derived(doc, fig_dir, rel, set(shown))
    return doc


def _run_section(doc: Document, r: Run, rel: Path) -> None:
    """One run: what ran, its verdict, its diagnosis, its checks and its figures."""
    doc.h(3, r.name, _anchor(r.name))
    s = r.scenario
    if r.law:
        doc.p(f"Law: `{r.law}`.")
    if s is not None:
        if s.description:
            doc.p(" ".join(s.description.split()))
        facts = [f"scenario `{s.name}` (`{r.path.name}`)", f"robot `{s.robot_name}`",
                 f"controller `{s.controller.type}`",
                 f"expect `{expectation(r.summary)[0] if r.summary else s.expect}`",
                 f"recording `{r.name}.rrd`"]
        if r.summary and r.summary.get("design") == "own":
            facts.append("design: own (the exam's design checks are not applied)")
        if shows_exam_errata(s):
            facts.append("errata " + ", ".join(s.errata))
        doc.p("; ".join(facts) + ".")
    if r.summary is None:
        doc.p(f"Could not run: `{r.error}`")
        return
    failure = r.summary.get("failure")
    if failure:
        n = r.trajectory.n_steps if r.trajectory is not None else 0
        doc.p(f"**FAILED**: `{failure['message']}`. No checks: the run stopped after "
              f"{n} step(s); the figures and `{r.name}.rrd` show what was run.")
    elif not r.passed:
        failed = [c["name"] for c in r.summary.get("checks", []) if not c["passed"]]
        doc.p(f"**FAILED** {len(failed)} check(s): " + ", ".join(f"`{n}`" for n in failed)
              + ("." if r.as_expected is False else " (as the scenario expects)."))
    d = r.summary.get("diagnosis")
    if d:
        readings = "".join(f" `{t['id']}`: {t['message']}." for t in d.get("terms", ()))
        doc.advice(f"**Diagnosis** (advice, not a check): {d['message']}.{readings}")
    if not failure:
        doc.table(VERDICT_COLUMNS, _check_rows(r.summary))
    metrics = r.summary.get("metrics", {})
    if metrics:
        doc.p("Metrics: " + ", ".join(f"{k} = {format_value(v)}" for k, v in metrics.items()))
    for caption, png in r.figures:
        doc.image(caption, str(_relative(png, rel)))
    if not r.figures and r.trajectory is not None and not failure:
        doc.p(f"A run of {r.trajectory.n_steps} step(s): its checks are about the command "
              "at t = 0; there is no time history to plot.")


def _errata_derived(doc: Document, fig_dir: Path, rel: Path, ids: set[str]) -> None:
    """Per erratum shown, the printed formula, the derived one and their difference."""
    from sim.symbolic.report import errata_section  # sympy, for the errata alone

    figures = [(eid, title, png) for eid, title, png in errata_section(fig_dir) if eid in ids]
    if not figures:
        return
    doc.h(2, "Errata as computed differences: printed, derived, derived - printed")
    doc.p("Each printed formula is written as printed and compared with the one sim.symbolic "
          "derives from the robot's description; the difference is simplified exactly and "
          "solved for where it vanishes. Printed numbers are compared to their own digits. "
          "Drawn with matplotlib's mathtext: the report needs no network.")
    for eid, title, png in figures:
        doc.image(f"{eid}: {title}", str(_relative(png, rel)))


def _relative(path: Path, base: Path) -> Path:
    try:
        return path.resolve().relative_to(base.resolve())
    except ValueError:
        return path.resolve()


def scenario_files(folder: str | Path) -> list[Path]:
    """The scenario files of a folder, hidden files excluded, sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ScenarioError("expected a folder of scenario files", source=str(folder))
    return sorted(p for p in folder.glob("*.yaml") if not p.name.startswith("."))


def write_report(scenario_dir: str | Path | None = None, logs_dir: str | Path = LOGS_DIR, *,
                 stills: bool = True) -> dict[str, Any]:
    """Write ``report.md`` and ``report.html`` in ``logs_dir``.

    Args:
        scenario_dir: every scenario file of this folder (run if its results are missing
            or stale) and the ``run --law`` results of those scenarios; None: every
            result in ``logs_dir`` as it is.
        logs_dir: the results folder; the report, its figures and the text saying where
            the recordings are follow it.
        stills: render a picture of each robot.

    Returns:
        {"md": path, "html": path, "runs": [Run...], "stills_note": str}.

    Raises:
        ScenarioError: no such folder, or (without a folder) no result in ``logs_dir``.
    """
    logs = Path(logs_dir)
    fig_dir = logs / FIGURES
    if scenario_dir is not None:
        files = scenario_files(scenario_dir)  # no such folder: nothing is written
        runs = [load_run(p, logs) for p in files]
        names = {r.scenario.name for r in runs if r.scenario is not None}
        runs += [r for r in load_results(logs, scenarios=names) if r.name not in names]
    else:
        runs = load_results(logs)
        if not runs:
            raise ScenarioError("expected results to report (<name>.json and .npz, written "
                                "by testbed run or testbed check), got none", source=str(logs))
    fig_dir.mkdir(parents=True, exist_ok=True)
    for r in runs:
        r.figures = figures_of(r, fig_dir)
    per_robot: dict[str, Path] = {}
    for r in runs:
        if r.scenario is not None and r.path.is_file():
            per_robot.setdefault(r.scenario.robot_name, r.path)
    pngs, note = render_stills(per_robot, fig_dir) if stills and per_robot else ({}, "")
    doc = build_report(runs, fig_dir, pngs, note, logs, logs=logs_dir)
    md, page = logs / "report.md", logs / "report.html"
    atomic_files.write_text(md, doc.markdown())
    atomic_files.write_text(page, doc.html(doc.title))
    return {"md": md, "html": page, "runs": runs, "stills_note": note}
