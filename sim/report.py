"""The report: per scenario the checks table and figures of what matters; the errata.

``testbed report [DIR]`` reads the results ``testbed check`` left in ``logs/``
(``<scenario>.json``, the object of ``testbed run --json``, and ``<scenario>.npz``, the
recorded arrays) and re-runs a scenario whose results are missing or older than its
file. It writes ``logs/report.md`` and ``logs/report.html`` with figures in
``logs/figures/``. Which figures a scenario gets depends only on what its run recorded:

- q(t) of the robot's joints, with q_f (a check named ``q_f``/``q_T``) dashed;
- the command (ctrl) of each actuator;
- one figure per recorded signal (clearance, lambda, line distance, ...);
- the end effector's path in the robot's plane, with the obstacle, segment AB and
  desired path when the scenario has them;
- across scenarios, the clearances of every run that recorded one, overlaid
  (exercise 1's [i] against [ii]).

The errata are listed with the scenarios whose ``errata:`` key names each.
"""

from __future__ import annotations

import html
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim.checks import CHECK_COLUMNS, check_cells, format_value
from sim.errata import ERRATA
from sim.errors import SimulationError, TestbedError
from sim.loop import Trajectory
from sim.recording import (
    plane_to_world,
    qpos_labels,
    signal_labels,
)
from sim.scenario import Scenario, load

LOGS_DIR = Path("logs")
MIN_STEPS_FOR_FIGURES = 10  # shorter runs (exercise 1's one-step checks) get no time plots
FIGURES = "figures"
_CLEARANCE = re.compile(r"clear|h_obs", re.IGNORECASE)
_Q_FINAL = re.compile(r"(^|_)(q_?f|q_?T)($|_)")


# --- results on disk ----------------------------------------------------------------


def result_files(logs_dir: str | Path, name: str) -> dict[str, Path]:
    """The files of scenario ``name`` in ``logs_dir``: rrd, json and npz."""
    d = Path(logs_dir)
    return {"rrd": d / f"{name}.rrd", "json": d / f"{name}.json", "npz": d / f"{name}.npz"}


def save_trajectory(traj: Trajectory, path: str | Path) -> None:
    """The recorded arrays of a run as one ``.npz`` (signals under ``signal:<name>``)."""
    arrays = {"timestep": np.asarray(traj.timestep), "t": traj.t, "q": traj.q,
              "qdot": traj.qdot, "ctrl": traj.ctrl, "qacc": traj.qacc, "command": traj.command}
    arrays.update({f"signal:{k}": v for k, v in traj.signals.items()})
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.npz")
    try:
        np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]
    except BaseException:  # Ctrl-C or a full disk: leave no half-written temporary
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)


def load_trajectory(path: str | Path) -> Trajectory:
    """A Trajectory read back from ``save_trajectory``'s file."""
    with np.load(path) as z:
        return Trajectory(
            timestep=float(z["timestep"]), t=z["t"], q=z["q"], qdot=z["qdot"],
            ctrl=z["ctrl"], qacc=z["qacc"],
            signals={k.removeprefix("signal:"): z[k] for k in z.files if k.startswith("signal:")},
            command=z["command"] if "command" in z.files else z["ctrl"])


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
    except BaseException:  # Ctrl-C or a full disk: leave no half-written temporary
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)


def save_run(result: Any, logs_dir: str | Path = LOGS_DIR, *, recording: bool = True) -> dict[str, Path]:
    """Write a run's results: ``<name>.json`` (as ``run --json``), ``.npz`` and ``.rrd``."""
    from sim import recording as rec

    files = result_files(logs_dir, result.name)
    files["json"].parent.mkdir(parents=True, exist_ok=True)
    _write_text(files["json"], json.dumps(result.as_dict(), indent=1) + "\n")
    save_trajectory(result.trajectory, files["npz"])
    if recording:
        rec.record(result, files["rrd"])
    else:
        files.pop("rrd")
    return files


@dataclass
class Run:
    """What the report shows of one scenario.

    Attributes:
        path: the scenario file.
        scenario: the validated scenario (None when the file is invalid).
        summary: the JSON object of the run (None when it could not run).
        trajectory: the recorded arrays (None when it could not run).
        error: the testbed's message when the scenario could not be run.
        rerun: True when the report ran it (no fresh results were found).
    """

    path: Path
    scenario: Scenario | None
    summary: dict[str, Any] | None = None
    trajectory: Trajectory | None = None
    error: str = ""
    rerun: bool = False
    figures: list[tuple[str, Path]] = field(default_factory=list)

    @property
    def name(self) -> str:
        """The scenario's name (the file's stem when it is invalid)."""
        return self.scenario.name if self.scenario is not None else self.path.stem


def _fresh(files: dict[str, Path], source: Path) -> bool:
    try:
        newest_input = source.stat().st_mtime
        return all(files[k].stat().st_mtime >= newest_input for k in ("json", "npz"))
    except OSError:
        return False


def load_run(path: str | Path, logs_dir: str | Path = LOGS_DIR) -> Run:
    """The results of scenario file ``path``: read from ``logs_dir``, or run (and saved)."""
    from sim import runner

    path = Path(path)
    try:
        scenario = load(path)
    except TestbedError as exc:
        return Run(path=path, scenario=None, error=str(exc))
    files = result_files(logs_dir, scenario.name)
    if _fresh(files, path):
        try:
            summary = json.loads(files["json"].read_text(encoding="utf-8"))
            return Run(path=path, scenario=scenario, summary=summary,
                       trajectory=load_trajectory(files["npz"]))
        except (OSError, ValueError, KeyError):
            pass  # unreadable: run it again
    try:
        result = runner.run(scenario)
    except SimulationError as exc:
        if exc.result is None:
            return Run(path=path, scenario=scenario, error=str(exc), rerun=True)
        result = exc.result  # diverged: what was run is saved and shown as failed
    except TestbedError as exc:
        return Run(path=path, scenario=scenario, error=str(exc), rerun=True)
    if result.interrupted:
        raise KeyboardInterrupt  # a partial run is no result to save or report
    save_run(result, logs_dir)
    return Run(path=path, scenario=scenario, summary=result.as_dict(),
               trajectory=result.trajectory, rerun=True)


# --- figures ------------------------------------------------------------------------


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # no display needed, ever
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _robot(scenario: Scenario) -> Any:
    from sim.model import build

    return build(scenario.robot, scenario.robot_params, obstacle=scenario.section("obstacle"),
                 timestep=scenario.timestep)


def _q_final(summary: dict[str, Any], n: int) -> np.ndarray | None:
    for c in summary.get("checks", []):
        a = np.asarray(c.get("analytic"), dtype=float) if c.get("analytic") is not None else None
        if a is not None and _Q_FINAL.search(c["name"]) and a.shape == (n,):
            return a
    return None


def figure_q(run: Run, robot: Any, out: Path) -> Path:
    """q(t) of the robot's joints; q_f dashed when a check gives it (exercise 2)."""
    plt = _pyplot()
    tr = run.trajectory
    assert tr is not None and run.summary is not None and run.scenario is not None
    labels = qpos_labels(robot.model)
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    qf = _q_final(run.summary, robot.n)
    for i in range(robot.n):
        (line,) = ax.plot(tr.t, tr.q[:, i], label=labels[i])
        if qf is not None:
            ax.axhline(qf[i], ls="--", lw=1, color=line.get_color(),
                       label=f"q_f,{i + 1} (analytic)")
    # The motion time of the run: the metric T when the exercise reports it (a scaled
    # T' = k T), else the controller's T.
    T = run.summary.get("metrics", {}).get("T", getattr(run.scenario.controller, "T", None))
    if qf is not None and T is not None:
        ax.axvline(T, color="0.5", lw=0.8, ls=":", label="T")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q [rad | m]")
    ax.set_title(f"{run.name}: joint positions")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def figure_series(t: np.ndarray, values: np.ndarray, labels: list[str], *, title: str,
                  ylabel: str, out: Path) -> Path:
    """Series ``values`` (rows, k) against ``t``, one line per column."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.0))
    for i in range(values.shape[1]):
        ax.plot(t, values[:, i], label=labels[i])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if values.shape[1] > 1 or labels[0] != ylabel:
        ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def figure_path(run: Run, robot: Any, out: Path) -> Path | None:
    """The end effector's path in the robot's plane, with obstacle, AB and desired path."""
    import mujoco

    s, tr = run.scenario, run.trajectory
    assert s is not None and tr is not None
    m = robot.model
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    params = s.robot_params
    has_ab = hasattr(params, "A") and hasattr(params, "B")
    obstacle, task = s.section("obstacle"), s.section("task")
    if site < 0 or not (obstacle is not None or has_ab or task is not None):
        return None
    ax_i, ay_i = [i for i in range(3) if plane_to_world(s.robot.plane_axes, np.eye(2))[:, i].any()]
    d = mujoco.MjData(m)
    rows = np.unique(np.linspace(0, len(tr.q) - 1, min(len(tr.q), 2000)).astype(int))
    path = np.empty((len(rows), 2))
    for j, r in enumerate(rows):
        d.qpos[:] = tr.q[r]
        mujoco.mj_kinematics(m, d)
        path[j] = d.site_xpos[site, ax_i], d.site_xpos[site, ay_i]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    # The links (capsules of the moving bodies) at a few instants, later ones darker.
    caps = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            and m.body_weldid[m.geom_bodyid[g]] != 0]
    instants = np.unique(np.linspace(0, len(tr.q) - 1, 6).astype(int))
    for j, r in enumerate(instants):
        d.qpos[:] = tr.q[r]
        mujoco.mj_kinematics(m, d)
        for g in caps:
            axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
            ends = np.stack([d.geom_xpos[g] - axis, d.geom_xpos[g] + axis])
            ax.plot(ends[:, ax_i], ends[:, ay_i], color="tab:blue", lw=2,
                    alpha=0.25 + 0.75 * j / max(1, len(instants) - 1),
                    label="links at t = " + ", ".join(f"{tr.t[i]:.3g}" for i in instants) + " s"
                    if (j, g) == (0, caps[0]) else None)
    ax.plot(path[:, 0], path[:, 1], color="tab:orange", label="end effector P")
    ax.plot(*path[0], "o", color="tab:orange", ms=4)
    if obstacle is not None:
        a = np.linspace(0, 2 * math.pi, 100)
        c, r = obstacle.center, obstacle.radius
        ax.fill(c[0] + r * np.cos(a), c[1] + r * np.sin(a), color="tab:red", alpha=0.4,
                label="obstacle")
    if has_ab:
        (xa, ya), (xb, yb) = params.A, params.B
        ax.plot([xa, xb], [ya, yb], "-", color="tab:red", lw=1, label="segment AB")
        ax.annotate("A", (xa, ya))
        ax.annotate("B", (xb, yb))
    if task is not None:
        span = tr.t[-1] - tr.t[0]
        end = path[0] + np.asarray(task.pdot_d) * span
        ax.plot([path[0, 0], end[0]], [path[0, 1], end[1]], "--", color="tab:green",
                label="p_d(t)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{run.name}: the robot in its plane")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def figures_of(run: Run, fig_dir: Path) -> list[tuple[str, Path]]:
    """The figures of one run, chosen by what it recorded: (caption, PNG path)."""
    tr, s = run.trajectory, run.scenario
    if tr is None or s is None:
        return []
    if tr.n_steps < MIN_STEPS_FOR_FIGURES:
        return []  # a run of a step or two checks a command, it has no history to plot
    robot = _robot(s)
    name = run.name
    figs = [("joint positions q(t)", figure_q(run, robot, fig_dir / f"{name}_q.png"))]
    import mujoco

    m = robot.model
    acts = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"ctrl{i}" for i in range(m.nu)]
    n = tr.n_steps
    if m.nu and n:
        figs.append(("command (actuator inputs)", figure_series(
            tr.t[:n], tr.ctrl, acts, title=f"{name}: command", ylabel="ctrl [N | N m]",
            out=fig_dir / f"{name}_ctrl.png")))
    for sig, values in tr.signals.items():
        v = np.asarray(values, float)
        if n == 0:
            continue
        safe = re.sub(r"[^A-Za-z0-9_]+", "_", sig)
        figs.append((f"signal {sig}", figure_series(
            tr.t[:n], v.reshape(n, -1), signal_labels(sig, v.shape[1:]),
            title=f"{name}: {sig}", ylabel=sig, out=fig_dir / f"{name}_{safe}.png")))
    p = figure_path(run, robot, fig_dir / f"{name}_path.png")
    if p is not None:
        figs.append(("the links and the path of the end effector in the robot's plane", p))
    return figs


def link_clearance(robot: Any, traj: Trajectory, *, max_points: int = 2000
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """Clearance of the links from the ``obstacle`` geom over a run, from MuJoCo's geometry.

    The distance of each moving capsule's axis segment (the link as a thin rod, as in
    eq. (7)) from the obstacle: ``mj_geomDistance`` of the surfaces plus the capsule's
    radius; negative when a link enters the obstacle. Independent of what the exercise
    recorded, so runs of different laws compare on one measure.

    Returns:
        (t, clearance) at up to ``max_points`` states [s], [m]; None without an obstacle.
    """
    import mujoco

    m = robot.model
    obs = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle")
    if obs < 0:
        return None
    caps = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            and m.body_weldid[m.geom_bodyid[g]] != 0]
    if not caps:
        return None
    rows = np.unique(np.linspace(0, len(traj.q) - 1, min(len(traj.q), max_points)).astype(int))
    d = mujoco.MjData(m)
    out = np.empty(len(rows))
    for j, r in enumerate(rows):
        d.qpos[:] = traj.q[r]
        mujoco.mj_kinematics(m, d)
        out[j] = min(mujoco.mj_geomDistance(m, d, g, obs, 10.0, None) + m.geom_size[g, 0]
                     for g in caps)
    return traj.t[rows], out


def clearance_comparison(runs: list[Run], fig_dir: Path) -> list[tuple[str, Path]]:
    """Clearances of runs sharing a robot and an obstacle, overlaid (exercise 1 [i] vs [ii]).

    Each run's links are measured by ``link_clearance``; a run whose exercise recorded a
    clearance signal (``H_obs``, ``clearance``) shows it too.
    """
    groups: dict[tuple[str, str], list[tuple[Run, str, np.ndarray]]] = {}
    for run in runs:
        obstacle = None if run.scenario is None else run.scenario.section("obstacle")
        if run.trajectory is None or run.scenario is None or obstacle is None:
            continue
        if run.trajectory.n_steps < MIN_STEPS_FOR_FIGURES:
            continue
        key = (run.scenario.robot_name, repr((tuple(obstacle.center), obstacle.radius)))
        measured = link_clearance(_robot(run.scenario), run.trajectory)
        if measured is not None:
            groups.setdefault(key, []).append((run, "links (MuJoCo geometry)", np.stack(measured)))
        for sig, v in run.trajectory.signals.items():
            v = np.asarray(v, float)
            v = v.reshape(len(v), -1)
            if _CLEARANCE.search(sig) and v.shape[1] == 1 and len(v) >= MIN_STEPS_FOR_FIGURES:
                t = run.trajectory.t[: len(v)]
                groups.setdefault(key, []).append((run, f"signal {sig}", np.stack([t, v[:, 0]])))
    out = []
    plt = _pyplot()
    for g, ((model, _), members) in enumerate(groups.items()):
        if len({r.name for r, _, _ in members}) < 2:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 3.2))
        for run, what, tv in members:
            assert run.scenario is not None
            ax.plot(tv[0], tv[1], ls="-" if what.startswith("links") else "--",
                    label=f"{run.name} ({run.scenario.controller.type}): {what}")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("clearance [m]")
        ax.set_title(f"{model}: clearance from the obstacle")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        names = list(dict.fromkeys(r.name for r, _, _ in members))
        out.append((f"clearance, {' vs '.join(names)}",
                    _save(fig, fig_dir / f"compare_clearance_{model}_{g}.png")))
    return out


# --- the document -------------------------------------------------------------------
# A report is a list of blocks rendered twice, as markdown and as HTML.


@dataclass
class _Doc:
    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def h(self, level: int, text: str, anchor: str = "") -> None:
        self.blocks.append(("h", (level, text, anchor)))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, head: list[str], rows: list[list[str]]) -> None:
        self.blocks.append(("table", (head, rows)))

    def image(self, caption: str, src: str) -> None:
        self.blocks.append(("img", (caption, src)))

    def markdown(self) -> str:
        out = []
        for kind, b in self.blocks:
            if kind == "h":
                out.append(f"{'#' * b[0]} {b[1]}")
            elif kind == "p":
                out.append(b)
            elif kind == "table":
                head, rows = b
                lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
                out.append("\n".join(lines))
            elif kind == "img":
                out.append(f"![{b[0]}]({b[1]})")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        e = html.escape
        out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{e(title)}</title>",
               "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
               "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
               "padding:2px 6px;font-size:13px;text-align:left}.NO{color:#b00;font-weight:bold}"
               "img{max-width:100%;display:block}figure{display:inline-block;margin:.4em}"
               "figcaption{font-size:12px;color:#555}</style></head><body>"]
        for kind, b in self.blocks:
            if kind == "h":
                anchor = f" id='{e(b[2])}'" if b[2] else ""
                out.append(f"<h{b[0]}{anchor}>{e(b[1])}</h{b[0]}>")
            elif kind == "p":
                out.append(f"<p>{_inline_html(b)}</p>")
            elif kind == "table":
                head, rows = b
                out.append("<table><tr>" + "".join(f"<th>{e(c)}</th>" for c in head) + "</tr>")
                for r in rows:
                    out.append("<tr>" + "".join(
                        f"<td class='{e(c)}'>{_inline_html(c)}</td>" for c in r) + "</tr>")
                out.append("</table>")
            elif kind == "img":
                out.append(f"<figure><img src='{e(b[1])}' alt='{e(b[0])}'>"
                           f"<figcaption>{e(b[0])}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _inline_html(text: str) -> str:
    """Escape, then render markdown's `code` and [text](#anchor) links."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r"<a href='\2'>\1</a>", t)


def _anchor(name: str) -> str:
    return "scenario-" + re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def _check_rows(summary: dict[str, Any]) -> list[list[str]]:
    rows = []
    for c in summary.get("checks", []):
        rows.append(check_cells(c) + [c.get("note", "")])
    return rows


def expectation(summary: dict[str, Any]) -> tuple[str, bool]:
    """(what the scenario expects, whether the saved run met it) from its JSON object."""
    expect = summary.get("expect", "pass")
    label = "pass" if expect == "pass" else "fail: " + ", ".join(expect.get("fail", []))
    if "as_expected" in summary:
        return label, bool(summary["as_expected"])
    failed = {c["name"] for c in summary.get("checks", []) if not c["passed"]}
    return label, failed == set(expect.get("fail", [])) if expect != "pass" else not failed


def build_report(runs: list[Run], fig_dir: Path, stills: dict[str, Path], stills_note: str,
                 rel: Path) -> _Doc:
    """The document of ``runs``; image paths are written relative to ``rel``."""
    import mujoco
    import rerun

    doc = _Doc()
    doc.h(1, "Testbed report: the exam's controllers in MuJoCo, analytic vs simulated")
    doc.p(f"MuJoCo {mujoco.__version__}, rerun-sdk {rerun.__version__}. Each scenario's "
          "recording is `logs/<scenario>.rrd` (open it with `rerun logs/<scenario>.rrd`). "
          "Scenarios with `expect: {fail: [...]}` run a formula as printed where the errata "
          "show it wrong: exactly those checks must fail, and they are the evidence. Each "
          "check is a `requirement` (what any correct law meets), a `design` closed form "
          "of the exam's own plan, or a `model` closed form of the robot against MuJoCo.")
    rows = []
    for r in runs:
        if r.summary is None:
            rows.append([f"[{r.name}](#{_anchor(r.name)})", "-", "-", "-", "ERROR"])
            continue
        failure = r.summary.get("failure")
        if failure:
            rows.append([f"[{r.name}](#{_anchor(r.name)})",
                         r.scenario.robot_name if r.scenario else "-",
                         expectation(r.summary)[0], "-",
                         f"NO: simulation failed at step {failure['step']}"])
            continue
        checks = r.summary.get("checks", [])
        n_pass = sum(c["passed"] for c in checks)
        expect, as_expected = expectation(r.summary)
        rows.append([f"[{r.name}](#{_anchor(r.name)})",
                     r.scenario.robot_name if r.scenario else "-",
                     expect, f"{n_pass}/{len(checks)}", "yes" if as_expected else "NO"])
    doc.table(["scenario", "robot", "expect", "checks passed", "as expected"], rows)

    doc.h(2, "Robots")
    if stills:
        for robot, png in stills.items():
            doc.image(f"{robot}", str(_relative(png, rel)))
    if stills_note:
        doc.p(stills_note)

    doc.h(2, "Scenarios")
    for r in runs:
        doc.h(3, r.name, _anchor(r.name))
        s = r.scenario
        if s is not None:
            if s.description:
                doc.p(" ".join(s.description.split()))
            facts = [f"robot `{s.robot_name}`", f"controller `{s.controller.type}`",
                     f"expect `{expectation(r.summary)[0] if r.summary else s.expect}`",
                     f"recording `{s.name}.rrd`"]
            if s.errata:
                facts.append("errata " + ", ".join(s.errata))
            doc.p("; ".join(facts) + ".")
        if r.summary is None:
            doc.p(f"Could not run: `{r.error}`")
            continue
        failure = r.summary.get("failure")
        if failure:
            n = r.trajectory.n_steps if r.trajectory is not None else 0
            doc.p(f"**FAILED**: `{failure['message']}`. No checks: the run stopped after "
                  f"{n} step(s); the figures and `{r.name}.rrd` show what was run.")
        else:
            doc.table(CHECK_COLUMNS + ["note"], _check_rows(r.summary))
        metrics = r.summary.get("metrics", {})
        if metrics:
            doc.p("Metrics: " + ", ".join(f"{k} = {format_value(v)}" for k, v in metrics.items()))
        for caption, png in r.figures:
            doc.image(caption, str(_relative(png, rel)))
        if not r.figures and r.trajectory is not None and not failure:
            doc.p(f"A run of {r.trajectory.n_steps} step(s): its checks are about the command "
                  "at t = 0; there is no time history to plot.")

    comparisons = clearance_comparison(runs, fig_dir)
    if comparisons:
        doc.h(2, "Comparisons")
        for caption, png in comparisons:
            doc.image(caption, str(_relative(png, rel)))

    doc.h(2, "Errata of the printed solution")
    doc.p("Each erratum with the scenarios that show it (their `errata:` key).")
    shown: dict[str, list[str]] = {}
    for r in runs:
        for eid in (r.scenario.errata if r.scenario else ()):
            shown.setdefault(eid, []).append(f"[{r.name}](#{_anchor(r.name)})")
    known = {e.id for e in ERRATA}
    rows = [[e.id, str(e.exercise), e.summary, ", ".join(shown.get(e.id, [])) or "-"]
            for e in ERRATA]
    rows += [[eid, "?", "not an erratum id of the exam", ", ".join(names)]
             for eid, names in shown.items() if eid not in known]
    doc.table(["id", "exercise", "erratum", "shown by"], rows)
    _errata_derived(doc, fig_dir, rel)
    return doc


def _errata_derived(doc: _Doc, fig_dir: Path, rel: Path) -> None:
    """Per erratum, the printed formula, the derived one and their difference (sim.symbolic)."""
    from sim.symbolic.report import errata_section

    doc.h(2, "Errata as computed differences: printed, derived, derived - printed")
    doc.p("Each printed formula is written as printed and compared with the one sim.symbolic "
          "derives from the robot's description; the difference is simplified exactly and "
          "solved for where it vanishes. Printed numbers are compared to their own digits. "
          "Drawn with matplotlib's mathtext: the report needs no network.")
    for eid, title, png in errata_section(fig_dir):
        doc.image(f"{eid}: {title}", str(_relative(png, rel)))


def _relative(path: Path, base: Path) -> Path:
    try:
        return path.resolve().relative_to(base.resolve())
    except ValueError:
        return path.resolve()


def scenario_files(folder: str | Path) -> list[Path]:
    """The scenario files of a folder, hidden files excluded, sorted by name."""
    from sim.errors import ScenarioError

    folder = Path(folder)
    if not folder.is_dir():
        raise ScenarioError("expected a folder of scenario files", source=str(folder))
    return sorted(p for p in folder.glob("*.yaml") if not p.name.startswith("."))


def write_report(scenario_dir: str | Path = "scenarios", logs_dir: str | Path = LOGS_DIR, *,
                 stills: bool = True) -> dict[str, Any]:
    """Write ``report.md`` and ``report.html`` in ``logs_dir`` for every scenario file.

    Returns:
        {"md": path, "html": path, "runs": [Run...], "stills_note": str}.
    """
    from sim.render import render_stills

    logs = Path(logs_dir)
    fig_dir = logs / FIGURES
    files = scenario_files(scenario_dir)  # no such folder: nothing is written
    fig_dir.mkdir(parents=True, exist_ok=True)
    runs = [load_run(p, logs) for p in files]
    for r in runs:
        r.figures = figures_of(r, fig_dir)
    per_robot: dict[str, Path] = {}
    for r in runs:
        if r.scenario is not None:
            per_robot.setdefault(r.scenario.robot_name, r.path)
    pngs, note = render_stills(per_robot, fig_dir) if stills and per_robot else ({}, "")
    doc = build_report(runs, fig_dir, pngs, note, logs)
    md, page = logs / "report.md", logs / "report.html"
    _write_text(md, doc.markdown())
    _write_text(page, doc.html("Testbed report"))
    return {"md": md, "html": page, "runs": runs, "stills_note": note}

