"""The report's figures of a run, drawn from what it recorded (matplotlib).

Which figures a run gets depends only on what it recorded: q(t) with q_f dashed, the
law's command, one figure per recorded signal, the end effector's path in the robot's
plane; across runs, the clearances of every run that recorded one. Each draws the
exercise's reference curves of its series (sim.curves) with the tolerance band of the
check it illustrates.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from sim import registry, runner
from sim.errors import TestbedError
from sim.loop import Trajectory
from sim.model import Robot, build
from sim.recording import (
    plane_to_world,
    qpos_labels,
    signal_labels,
)
from sim.saved_runs import Run
from sim.scenario import Scenario

# A series spanning more than this many band widths gets a panel zoomed on the band.
ZOOM_RATIO = 20.0


MIN_STEPS_FOR_FIGURES = 10  # shorter runs (exercise 1's one-step checks) get no time plots


FIGURES = "figures"


_CLEARANCE = re.compile(r"clear|h_obs", re.IGNORECASE)


_Q_FINAL = re.compile(r"(^|_)(q_?f|q_?T)($|_)")


def _pyplot() -> Any:
    import matplotlib  # matplotlib, for the figures alone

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


def figure_q(run: Run, robot: Robot, out: Path, curves: list[Any] | None = None) -> Path:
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
    s, tr = run.scenario, run.trajectory
    if s is None or tr is None or tr.n_steps == 0:
        return []
    try:
        exp = registry.create(s, runner.build_robot(s),
                               law=registry.builtin_law(s.controller.type))
    except TestbedError:
        return []
    make = getattr(exp, "reference_curves", None)
    return list(make(tr)) if make is not None else []


def figure_path(run: Run, robot: Robot, out: Path) -> Path | None:
    """The end effector's path in the robot's plane, with obstacle, AB and desired path."""
    s, tr = run.scenario, run.trajectory
    assert s is not None and tr is not None
    m = robot.model
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    params = s.robot_params
    A, B = getattr(params, "A", None), getattr(params, "B", None)  # any robot with a segment AB
    has_ab = A is not None and B is not None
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
    if A is not None and B is not None:
        (xa, ya), (xb, yb) = A, B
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


def link_clearance(robot: Robot, traj: Trajectory, *, max_points: int = 2000
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """Clearance of the links from the ``obstacle`` geom over a run, from MuJoCo's geometry.

    The distance of each moving capsule's axis segment (the link as a thin rod, as in
    eq. (7)) from the obstacle: ``mj_geomDistance`` of the surfaces plus the capsule's
    radius; negative when a link enters the obstacle. Independent of what the exercise
    recorded, so runs of different laws compare on one measure.

    Returns:
        (t, clearance) at up to ``max_points`` states [s], [m]; None without an obstacle.
    """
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
