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

from sim.checks import format_value
from sim.errata import ERRATA
from sim.errors import SimulationError, TestbedError
from sim.loop import Trajectory
from sim.recording import (
    plane_to_world,
    qpos_labels,
    signal_labels,
)
from sim.scenario import Scenario, load
from sim.table import VERDICT_COLUMNS, failing_first, verdict_cells

LOGS_DIR = Path("logs")
# A series spanning more than this many band widths gets a panel zoomed on the band.
ZOOM_RATIO = 20.0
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


def result_object(result: Any) -> dict[str, Any]:
    """What ``<name>.json`` holds: the object of ``run --json`` and the scenario it ran.

    ``scenario_file`` is the file it was read from; ``scenario_data`` its validated data
    (overrides applied), from which the report rebuilds the robot for the figures.
    """
    s = result.scenario
    return {**result.as_dict(), "scenario_file": s.source,
            "scenario_data": s.model_dump(mode="json", exclude={"source"})}


def save_run(result: Any, logs_dir: str | Path = LOGS_DIR, *, recording: bool = True,
             name: str | None = None) -> dict[str, Path]:
    """Write a run's results: ``<name>.json`` (result_object), ``.npz`` and ``.rrd``.

    ``name`` defaults to the result's (``run --log PATH`` writes them beside PATH).
    """
    from sim import recording as rec

    files = result_files(logs_dir, name or result.name)
    files["json"].parent.mkdir(parents=True, exist_ok=True)
    _write_text(files["json"], json.dumps(result_object(result), indent=1) + "\n")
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
        figures: (caption, PNG) of its figures.
        result_name: the name of its results when read from the logs folder (a ``--law``
            run's ``<scenario>--<law>``); "": the scenario's name.
    """

    path: Path
    scenario: Scenario | None
    summary: dict[str, Any] | None = None
    trajectory: Trajectory | None = None
    error: str = ""
    rerun: bool = False
    figures: list[tuple[str, Path]] = field(default_factory=list)
    result_name: str = ""

    @property
    def name(self) -> str:
        """The results' name: ``<scenario>`` or, for a ``--law`` run, ``<scenario>--<law>``.

        The scenario's name for a scenario file (the file's stem when it is invalid).
        """
        if self.result_name:
            return self.result_name
        return self.scenario.name if self.scenario is not None else self.path.stem

    @property
    def law(self) -> str:
        """The law that ran (file:Class or module:Class), "" if unknown."""
        return str((self.summary or {}).get("law") or "")

    @property
    def passed(self) -> bool:
        """The run went to its end and passed every check."""
        return bool(self.summary and self.summary.get("passed"))

    @property
    def as_expected(self) -> bool:
        """The outcome is the scenario's ``expect``."""
        return self.summary is not None and expectation(self.summary)[1] \
            and not self.summary.get("failure")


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


def _scenario_of(summary: dict[str, Any]) -> Scenario | None:
    """The scenario a saved result ran (its data, else its file), or None."""
    from sim.scenario import parse

    source = str(summary.get("scenario_file") or f"{summary.get('scenario', 'result')}.yaml")
    data = summary.get("scenario_data")
    try:
        if isinstance(data, dict):
            return parse(data, source=source)
        return load(source)
    except TestbedError:
        return None


def load_results(logs_dir: str | Path, *, scenarios: set[str] | None = None) -> list[Run]:
    """The runs saved in ``logs_dir`` (every ``<name>.json`` with its ``.npz``), by name.

    Args:
        logs_dir: the results folder.
        scenarios: only the results of these scenario names (None: all).
    """
    runs = []
    for js in sorted(Path(logs_dir).glob("*.json")):
        npz = js.with_suffix(".npz")
        if js.name.startswith(".") or not npz.is_file():
            continue
        try:
            summary = json.loads(js.read_text(encoding="utf-8"))
            if not isinstance(summary, dict) or "checks" not in summary:
                continue
            if scenarios is not None and summary.get("scenario") not in scenarios:
                continue
            trajectory = load_trajectory(npz)
        except (OSError, ValueError, KeyError):
            continue  # not a result of the testbed (or unreadable): not reported
        scenario = _scenario_of(summary)
        path = Path(str(summary.get("scenario_file") or js.with_suffix(".yaml").name))
        runs.append(Run(path=path, scenario=scenario, summary=summary, trajectory=trajectory,
                        result_name=str(summary.get("name") or js.stem)))
    return runs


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


def _draw_curves(ax: Any, curves: list[Any], columns: list[int], colors: list[str]) -> None:
    """Each curve's columns dashed in its line's colour, its band shaded (sim.curves)."""
    for curve in curves:
        labelled = False
        for col, color in zip(columns, colors, strict=True):
            if col >= curve.values.shape[1] or not np.isfinite(curve.values[:, col]).any():
                continue
            y = curve.values[:, col]
            ax.plot(curve.t, y, ls="--", lw=1.2, color=color,
                    label=None if labelled else curve.label)
            if curve.band is not None:
                ax.fill_between(curve.t, y - curve.band, y + curve.band, color=color,
                                alpha=0.18, lw=0, label=None if labelled else
                                f"{curve.check}: tolerance ±{curve.band:g}")
            labelled = True


def figure_q(run: Run, robot: Any, out: Path, curves: list[Any] | None = None) -> Path:
    """q(t) of the robot's joints; q_f dashed when a check gives it (exercise 2).

    ``curves``: the exercise's reference curves of q (sim.curves), drawn dashed, with
    their tolerance bands.
    """
    plt = _pyplot()
    tr = run.trajectory
    assert tr is not None and run.summary is not None and run.scenario is not None
    labels = qpos_labels(robot.model)
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    qf = _q_final(run.summary, robot.n)
    colors = []
    for i in range(robot.n):
        (line,) = ax.plot(tr.t, tr.q[:, i], label=labels[i])
        colors.append(line.get_color())
        if qf is not None and not curves:
            ax.axhline(qf[i], ls="--", lw=1, color=line.get_color(),
                       label=f"q_f,{i + 1} (analytic)")
    _draw_curves(ax, list(curves or ()), list(range(robot.n)), colors)
    # The motion time of the run: the metric T when the exercise reports it (a scaled
    # T' = k T), else the controller's T.
    T = run.summary.get("metrics", {}).get("T", getattr(run.scenario.controller, "T", None))
    if (qf is not None or curves) and T is not None:
        ax.axvline(T, color="0.5", lw=0.8, ls=":", label="T")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q [rad | m]")
    ax.set_title(f"{run.name}: joint positions")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def figure_series(t: np.ndarray, values: np.ndarray, labels: list[str], *, title: str,
                  ylabel: str, out: Path, curves: list[Any] | None = None) -> Path:
    """Series ``values`` (rows, k) against ``t``, one line per column.

    ``curves``: reference curves of the series (sim.curves), dashed, with their bands.
    """
    plt = _pyplot()
    curves = list(curves or ())
    band = max((c.band for c in curves if c.band), default=0.0)
    finite = values[np.isfinite(values)]
    # A band far thinner than the series (lambda = 0 +- 10 mN under a 1 kN spike) gets a
    # second panel zoomed on it, so that it can be seen.
    zoom = bool(band) and finite.size > 0 and float(np.ptp(finite)) > ZOOM_RATIO * band
    fig, axes = plt.subplots(2 if zoom else 1, 1, figsize=(6.4, 4.8 if zoom else 3.0),
                             sharex=True, squeeze=False)
    for ax in axes[:, 0]:
        colors = []
        for i in range(values.shape[1]):
            (line,) = ax.plot(t, values[:, i], label=labels[i])
            colors.append(line.get_color())
        _draw_curves(ax, curves, list(range(values.shape[1])), colors)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("t [s]")
    if values.shape[1] > 1 or labels[0] != ylabel or curves:
        axes[0, 0].legend(fontsize=7, ncol=2)
    if zoom:
        centre = [float(np.nanmedian(c.values)) for c in curves if c.band]
        mid = centre[0] if centre else 0.0
        axes[1, 0].set_ylim(mid - 4 * band, mid + 4 * band)
        axes[1, 0].set_title(f"zoomed on the tolerance band (±{band:g})", fontsize=9)
    return _save(fig, out)


def reference_curves(run: Run) -> list[Any]:
    """The exercise's reference curves of a run (sim.curves), [] if it offers none.

    The Experiment is built with the exam's law of the controller type, never the law
    that ran: the curves are closed forms of the judge, and a user's file is not loaded.
    """
    from sim import exercises, runner

    s, tr = run.scenario, run.trajectory
    if s is None or tr is None or tr.n_steps == 0:
        return []
    try:
        exp = exercises.create(s, runner.build_robot(s),
                               law=exercises.builtin_law(s.controller.type))
    except TestbedError:
        return []
    make = getattr(exp, "reference_curves", None)
    return list(make(tr)) if make is not None else []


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
    """The figures of one run, chosen by what it recorded: (caption, PNG path).

    Each draws the exercise's reference curves of its series with their bands.
    """
    tr, s = run.trajectory, run.scenario
    if tr is None or s is None:
        return []
    if tr.n_steps < MIN_STEPS_FOR_FIGURES:
        return []  # a run of a step or two checks a command, it has no history to plot
    robot = _robot(s)
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", run.name)
    curves = reference_curves(run)

    def of(series: str) -> list[Any]:
        return [c for c in curves if c.series == series]

    def bands(series: str) -> str:
        named = [f"{c.check} ±{c.band:g}" for c in of(series) if c.band is not None]
        return f"; tolerance band of {', '.join(named)}" if named else ""

    def refs(series: str) -> str:
        labels = [c.label for c in of(series)]
        return f", dashed: {'; '.join(labels)}" if labels else ""

    figs = [("joint positions q(t)" + refs("q") + bands("q"),
             figure_q(run, robot, fig_dir / f"{name}_q.png", of("q")))]
    import mujoco

    m = robot.model
    n = tr.n_steps
    command = np.asarray(tr.command, float).reshape(n, -1)
    if command.shape[1] == m.nu:
        labels = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"ctrl{i}"
                  for i in range(m.nu)]
        unit = "[N | N m]"
    else:  # a velocity command, one entry per joint
        labels = [f"q'_r {label}" for label in qpos_labels(m)[: command.shape[1]]]
        unit = "[rad/s | m/s]"
    if command.shape[1] and n:
        figs.append(("the law's command" + refs("command") + bands("command"), figure_series(
            tr.t[:n], command, labels, title=f"{run.name}: the law's command",
            ylabel=f"command {unit}", out=fig_dir / f"{name}_command.png",
            curves=of("command"))))
    for sig, values in tr.signals.items():
        v = np.asarray(values, float)
        if n == 0:
            continue
        safe = re.sub(r"[^A-Za-z0-9_]+", "_", sig)
        figs.append((f"signal {sig}" + refs(sig) + bands(sig), figure_series(
            tr.t[:n], v.reshape(n, -1), signal_labels(sig, v.shape[1:]),
            title=f"{run.name}: {sig}", ylabel=sig, out=fig_dir / f"{name}_{safe}.png",
            curves=of(sig))))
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
    title: str = "Testbed report"

    def h(self, level: int, text: str, anchor: str = "") -> None:
        self.blocks.append(("h", (level, text, anchor)))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def advice(self, text: str) -> None:
        """A paragraph set apart (a blockquote; a framed box in HTML): the diagnosis."""
        self.blocks.append(("advice", text))

    def table(self, head: list[str], rows: list[list[str]]) -> None:
        self.blocks.append(("table", (head, rows)))

    def image(self, caption: str, src: str, *, small: bool = False,
              areas: list[tuple[float, float, float, str]] | None = None) -> None:
        """A figure; ``areas`` (x, y, r, text) [px] give its points hover texts (HTML)."""
        self.blocks.append(("img", (caption, src, small, list(areas or ()))))

    def markdown(self) -> str:
        out = []
        for kind, b in self.blocks:
            if kind == "h":
                out.append(f"{'#' * b[0]} {b[1]}")
            elif kind == "p":
                out.append(b)
            elif kind == "advice":
                out.append("> " + b)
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
               "img{max-width:100%;display:block}figure{display:inline-block;margin:.4em;"
               "width:48%;vertical-align:top}.advice{border-left:4px solid #c60;"
               "background:#fff6ea;padding:.5em .8em;margin:.6em 0}"
               "figcaption{font-size:12px;color:#555;max-width:700px}"
               "figure.small{width:auto}figure.small img{max-width:320px}</style></head><body>"]
        for kind, b in self.blocks:
            if kind == "h":
                anchor = f" id='{e(b[2])}'" if b[2] else ""
                out.append(f"<h{b[0]}{anchor}>{e(b[1])}</h{b[0]}>")
            elif kind == "p":
                out.append(f"<p>{_inline_html(b)}</p>")
            elif kind == "advice":
                out.append(f"<div class='advice'>{_inline_html(b)}</div>")
            elif kind == "table":
                head, rows = b
                out.append("<table><tr>" + "".join(f"<th>{e(c)}</th>" for c in head) + "</tr>")
                for r in rows:
                    out.append("<tr>" + "".join(
                        f"<td class='{e(c)}'>{_inline_html(c)}</td>" for c in r) + "</tr>")
                out.append("</table>")
            elif kind == "img":
                size = " class='small'" if b[2] else ""
                name = f"map{len(out)}"
                usemap = f" usemap='#{name}'" if b[3] else ""
                # An image map's coordinates are the PNG's pixels: no scaling down then.
                style = " style='max-width:none'" if b[3] else ""
                out.append(f"<figure{size}{style}><img src='{e(b[1])}' alt='{e(b[0])}'"
                           f"{usemap}{style}><figcaption>{e(b[0])}</figcaption></figure>")
                if b[3]:
                    out.append(f"<map name='{name}'>" + "".join(
                        f"<area shape='circle' coords='{x:.0f},{y:.0f},{r:.0f}' "
                        f"title='{e(text)}' alt='{e(text)}'>" for x, y, r, text in b[3])
                        + "</map>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _inline_html(text: str) -> str:
    """Escape, then render markdown's `code`, **bold** and [text](#anchor) links."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r"<a href='\2'>\1</a>", t)


def _anchor(name: str) -> str:
    return "scenario-" + re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def _check_rows(summary: dict[str, Any]) -> list[list[str]]:
    """The verdict table's rows of a run (sim.table: failing checks first)."""
    return [verdict_cells(c) for c in failing_first(summary.get("checks", []))]


def expectation(summary: dict[str, Any]) -> tuple[str, bool]:
    """(what the scenario expects, whether the saved run met it) from its JSON object."""
    expect = summary.get("expect", "pass")
    label = "pass" if expect == "pass" else "fail: " + ", ".join(expect.get("fail", []))
    if "as_expected" in summary:
        return label, bool(summary["as_expected"])
    failed = {c["name"] for c in summary.get("checks", []) if not c["passed"]}
    return label, failed == set(expect.get("fail", [])) if expect != "pass" else not failed


def shows_exam_errata(scenario: Scenario | None) -> bool:
    """Whether the errata a scenario declares count as the exam's evidence.

    Only a scenario of the exam's own exercises, on the exam's data: its robot
    parameters are the exam's, the defaults of the robot's parameter schema. A copy of
    ex3.yaml with other A, B keeps ``errata:`` but shows none of E11-E14's numbers.
    """
    from sim import exercises

    if scenario is None or not scenario.errata:
        return False
    try:
        if exercises.of(scenario).name not in exercises.exam_exercises():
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
    from sim import exercises

    present: dict[str, Any] = {}
    for r in runs:
        if r.scenario is not None:
            try:
                e = exercises.of(r.scenario)
            except TestbedError:
                continue
            present.setdefault(e.name, e)
    exam = set(exercises.exam_exercises())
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
                 rel: Path, *, logs: str | Path | None = None) -> _Doc:
    """The document of ``runs``; image paths are written relative to ``rel``.

    ``logs`` is the results folder as the user named it (default ``rel``), for the
    text that says where the recordings are.
    """
    import mujoco
    import rerun

    logs_text = str(logs if logs is not None else rel)
    doc = _Doc()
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


def _run_section(doc: _Doc, r: Run, rel: Path) -> None:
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


def _errata_derived(doc: _Doc, fig_dir: Path, rel: Path, ids: set[str]) -> None:
    """Per erratum shown, the printed formula, the derived one and their difference."""
    from sim.symbolic.report import errata_section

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
    from sim.errors import ScenarioError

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
    from sim.errors import ScenarioError
    from sim.render import render_stills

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
    _write_text(md, doc.markdown())
    _write_text(page, doc.html(doc.title))
    return {"md": md, "html": page, "runs": runs, "stills_note": note}
