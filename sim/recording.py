"""Rerun recordings of a run: the scene posed over ``sim_time``, every time series, a layout.

One ``.rrd`` file per run, written from the arrays of a finished run (sim.runner.Result)
with ``send_columns``: a handful of calls per run, none per step, so logging stays off
the stepping loop. The file holds:

- ``scene/robot/<body>``: each moving body's pose (mj_kinematics on the recorded q),
  decimated to about ``SCENE_RATE``; its geoms (capsules, spheres, boxes, cylinders,
  ellipsoids) are children with their static local pose, ``scene/world/<geom>`` the
  fixed ones;
- ``scene/ee_trace``: the end-effector site over time (the view shows all of it up to
  the time cursor), ``scene/obstacle``, ``scene/segment_AB``, ``scene/desired_path``
  from the scenario, and ``scene/<signal>`` for recorded signals that are points;
- ``timeseries/q``, ``timeseries/qdot`` (one row per state), ``timeseries/ctrl``,
  ``timeseries/qacc`` and ``timeseries/<signal>`` for every signal the exercise
  recorded (one row per step), at full rate up to ``SERIES_MAX_ROWS`` rows; a longer
  series keeps every k-th row and its last, k = ceil(rows / SERIES_MAX_ROWS) (the
  checks are computed on every step before recording);
- ``checks/<name>``: each check's analytic value beside the simulated one, and
  ``checks/table``, the checks as a markdown table;
- the recording's properties: SDK version, MuJoCo version, scenario name and YAML text.

The file is written under a temporary name and renamed once complete, so a reader never
sees half a recording. ``.rrd`` files are readable by close viewer versions only: the
SDK is pinned (pyproject.toml) and its version is stored in the file.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import yaml

from sim import atomic_files
from sim.checks import checks_markdown

if TYPE_CHECKING:
    from sim.loop import Trajectory
    from sim.model import Robot
    from sim.scenario import Scenario

APP_ID = "testbed"
TIMELINE = "sim_time"
SCENE_RATE = 100.0  # [Hz] pose rate of the scene; time series keep every step...
SERIES_MAX_ROWS = 100_000  # ...up to this many rows (10 s at 10 kHz), then decimate
PROPERTIES = "testbed"  # name of the recording property holding versions and the scenario


_OVERLAY_RGBA = {
    "ee_trace": (230, 150, 20, 255),
    "desired_path": (40, 160, 60, 255),
    "segment_AB": (200, 40, 40, 255),
    "obstacle": (200, 40, 40, 255),
    "points": (120, 40, 180, 255),
}


def scene_stride(timestep: float) -> int:
    """Physics steps between two scene poses, for a pose rate near ``SCENE_RATE``."""
    return max(1, int(round(1.0 / (SCENE_RATE * timestep))))


def scene_rows(n_states: int, stride: int) -> np.ndarray:
    """Rows of the recorded states posed in the scene: every ``stride``-th and the last."""
    rows = np.arange(0, n_states, stride)
    if rows[-1] != n_states - 1:
        rows = np.append(rows, n_states - 1)
    return rows


def series_rows(n_rows: int, max_rows: int = SERIES_MAX_ROWS) -> np.ndarray | slice:
    """Rows of a time series that are recorded (all of them: ``slice(None)``).

    All up to ``max_rows``; beyond, every k-th row and the last, k = ceil(n_rows / max_rows).
    """
    if n_rows <= max_rows:
        return slice(None)
    return scene_rows(n_rows, -(-n_rows // max_rows))


def plane_to_world(axes: tuple[int, int], xy: np.ndarray) -> np.ndarray:
    """Exam plane points (..., 2) as world points (..., 3).

    ``axes``: the world axes of the exam's x and y (sim.robots.RobotDefinition.plane_axes).
    """
    xy = np.asarray(xy, dtype=float)
    out = np.zeros((*xy.shape[:-1], 3))
    ax, ay = axes
    out[..., ax] = xy[..., 0]
    out[..., ay] = xy[..., 1]
    return out


def safe_name(text: str) -> str:
    """An entity path part made of letters, digits and ``_``."""
    return re.sub(r"[^A-Za-z0-9_]+", "_", text).strip("_") or "unnamed"


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, n: int, prefix: str) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) or f"{prefix}{i}" for i in range(n)]


def qpos_labels(model: mujoco.MjModel) -> list[str]:
    """One label per qpos entry: the joint's name, with an index for multi-dof joints."""
    sizes = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}
    labels = []
    for j, name in enumerate(_names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt, "joint")):
        k = sizes.get(int(model.jnt_type[j]), 1)
        labels += [name] if k == 1 else [f"{name}[{i}]" for i in range(k)]
    return labels


def dof_labels(model: mujoco.MjModel) -> list[str]:
    """One label per dof: its joint's name, with an index for multi-dof joints."""
    joints = _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt, "joint")
    counts = np.bincount(model.dof_jntid, minlength=model.njnt)
    seen: dict[int, int] = {}
    labels = []
    for dof in range(model.nv):
        j = int(model.dof_jntid[dof])
        i = seen.get(j, 0)
        seen[j] = i + 1
        labels.append(joints[j] if counts[j] == 1 else f"{joints[j]}[{i}]")
    return labels


def signal_labels(name: str, shape: tuple[int, ...]) -> list[str]:
    """Series names of a signal whose samples have ``shape``: ``name`` or ``name[i, j]``."""
    if not shape or int(np.prod(shape)) == 1:
        return [name]
    return [f"{name}[{', '.join(map(str, idx))}]" for idx in np.ndindex(*shape)]


def is_point_signal(name: str, shape: tuple[int, ...]) -> bool:
    """A signal drawn in the scene: named like points, samples of k points (k, 2|3) or (2|3,)."""
    if not re.search(r"point|closest", name, re.IGNORECASE):
        return False
    return (len(shape) == 1 and shape[0] in (2, 3)) or (len(shape) == 2 and shape[1] in (2, 3))


# --- the scene ----------------------------------------------------------------------


def _geom_rgba(model: mujoco.MjModel, g: int) -> tuple[int, int, int, int]:
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return tuple(int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba)  # type: ignore[return-value]


def geom_archetype(model: mujoco.MjModel, g: int) -> Any | None:
    """The rerun shape of geom ``g`` in its own frame, or None for planes, meshes, etc."""
    size = model.geom_size[g]
    color = [_geom_rgba(model, g)]
    kind = int(model.geom_type[g])
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_CAPSULE:
        # Rerun's capsule runs from 0 to +length along z; MuJoCo's is centred.
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                             translations=[[0.0, 0.0, -size[1]]], colors=color)
    if kind == G.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color)
    if kind == G.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode="solid")
    if kind == G.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=color, fill_mode="solid")
    if kind == G.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode="solid")
    return None


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (..., 4) w-first as rerun's x-y-z-w."""
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


def body_poses(model: mujoco.MjModel, q: np.ndarray, rows: np.ndarray,
               ee_site: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """World poses of every body at the recorded states ``rows`` (mj_kinematics on q).

    Returns:
        xpos (F, nbody, 3) [m], xquat (F, nbody, 4) w-first, and the end-effector site
        position (F, 3) [m] (None without an ``ee`` site).
    """
    data = mujoco.MjData(model)
    F = len(rows)
    xpos = np.empty((F, model.nbody, 3))
    xquat = np.empty((F, model.nbody, 4))
    ee = np.empty((F, 3)) if ee_site is not None else None
    for f, r in enumerate(rows):
        data.qpos[:] = q[r]
        mujoco.mj_kinematics(model, data)
        xpos[f] = data.xpos
        xquat[f] = data.xquat
        if ee is not None:
            ee[f] = data.site_xpos[ee_site]
    return xpos, xquat, ee


def _circle(center: np.ndarray, radius: float, n: int = 64) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=-1)


def _segment_ab(robot: Robot) -> tuple[np.ndarray, np.ndarray] | None:
    """A and B [m] of the robot the run simulated (pr_segment), None for a robot without.

    Read from the parameters the model was built from (sim.model.Robot.params), so any
    error there is the defect it is, not a segment silently left out of the scene.
    """
    params = robot.params
    if not (hasattr(params, "A") and hasattr(params, "B")):
        return None
    return np.asarray(params.A, float), np.asarray(params.B, float)


# --- writing ------------------------------------------------------------------------


def scenario_yaml(scenario: Scenario) -> str:
    """The scenario's YAML text: its file when readable, else the validated fields."""
    source = getattr(scenario, "source", "")
    if source and Path(source).is_file():
        try:
            return Path(source).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            pass
    data = scenario.model_dump(mode="json", exclude={"source"})
    return yaml.safe_dump(data, sort_keys=False)


class _Writer:
    """The calls that put one Result into one recording stream."""

    def __init__(self, rec: rr.RecordingStream, result: Any):
        self.rec = rec
        self.result = result
        self.traj = result.trajectory
        self.model: mujoco.MjModel = result.robot.model
        self.robot_name: str = result.robot.name
        self.plane_axes = result.robot.definition.plane_axes
        n = self.traj.n_steps
        self.t_states = np.asarray(self.traj.t[: n + 1], float)  # (N+1,)
        self.t_steps = self.t_states[:n]  # (N,) row k: the step from state k

    def series(self, path: str, t: np.ndarray, values: np.ndarray, names: list[str]) -> None:
        """One multi-series entity: ``values`` (rows, k), series named ``names``."""
        if len(t) == 0:
            return
        keep = series_rows(len(t))
        t, values = t[keep], values[keep]
        rows = len(t)
        k = values.shape[1]
        self.rec.log(path, rr.SeriesLines(names=names), static=True)
        self.rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=t)],
            columns=rr.Scalars.columns(scalars=values.reshape(-1)).partition(np.full(rows, k)),
        )

    def time_series(self) -> None:
        tr, m = self.traj, self.model
        self.series("timeseries/q", self.t_states, tr.q, qpos_labels(m))
        self.series("timeseries/qdot", self.t_states, tr.qdot, dof_labels(m))
        acts = _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu, "ctrl")
        if m.nu:
            self.series("timeseries/ctrl", self.t_steps, tr.ctrl, acts)
        if has_own_command(tr):  # q'_r of a velocity law; a torque law's command is ctrl
            self.series("timeseries/command", self.t_steps, tr.command, dof_labels(m))
        self.series("timeseries/qacc", self.t_steps, tr.qacc, dof_labels(m))
        for name, values in tr.signals.items():
            v = np.asarray(values, float)
            shape = v.shape[1:]
            self.series(f"timeseries/{safe_name(name)}", self.t_steps,
                        v.reshape(len(v), -1), signal_labels(name, shape))

    def checks(self) -> None:
        t = np.array([self.t_states[0], self.t_states[-1]])
        for c in self.result.checks:
            a = np.atleast_1d(np.asarray(c.analytic, float)).ravel()
            s = np.atleast_1d(np.asarray(c.simulated, float)).ravel()
            if a.size == 1:
                names = ["analytic", "simulated"]
            else:
                names = [f"analytic[{i}]" for i in range(a.size)] + \
                        [f"simulated[{i}]" for i in range(s.size)]
            row = np.concatenate([a, s])
            self.series(f"checks/{safe_name(c.name)}", t, np.tile(row, (2, 1)), names)
        table = checks_markdown(self.result.checks)
        failure = getattr(self.result, "failure", None)
        if failure:
            table = f"**simulation failed**: {failure['message']}\n\n{table}"
        if getattr(self.result, "interrupted", False):
            table = f"**interrupted**: the run was cut short, no checks\n\n{table}"
        self.rec.log("checks/table", rr.TextDocument(table, media_type="text/markdown"),
                     static=True)

    def scene(self) -> None:
        m, rec = self.model, self.rec
        rec.log("scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        ee_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        ee_site = ee_site if ee_site >= 0 else None
        rows = scene_rows(len(self.t_states), scene_stride(self.traj.timestep))
        t = self.t_states[rows]
        xpos, xquat, ee = body_poses(m, self.traj.q, rows, ee_site)
        bodies = _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody, "body")
        geoms = _names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom, "geom")
        moving = set()
        for g in range(m.ngeom):
            shape = geom_archetype(m, g)
            if shape is None:
                continue
            b = int(m.geom_bodyid[g])
            if b == 0 or m.body_weldid[b] == 0:
                # Fixed to the world: its world pose, once.
                rec.log(f"scene/world/{safe_name(geoms[g])}", self._world_geom_pose(g), shape,
                        static=True)
            else:
                # On a moving body: its pose in the body's frame, once.
                local = rr.Transform3D(translation=m.geom_pos[g],
                                       quaternion=rr.Quaternion(xyzw=_xyzw(m.geom_quat[g])))
                rec.log(f"scene/robot/{safe_name(bodies[b])}/{safe_name(geoms[g])}", local,
                        shape, static=True)
                moving.add(b)
        index = [rr.TimeColumn(TIMELINE, duration=t)]
        for b in sorted(moving):
            rec.send_columns(
                f"scene/robot/{safe_name(bodies[b])}", indexes=index,
                columns=rr.Transform3D.columns(translation=xpos[:, b],
                                               quaternion=_xyzw(xquat[:, b])))
        if ee is not None:
            rec.log("scene/ee_trace", rr.Points3D.from_fields(
                radii=[0.006], colors=[_OVERLAY_RGBA["ee_trace"]]), static=True)
            rec.send_columns("scene/ee_trace", indexes=index,
                             columns=rr.Points3D.columns(positions=ee))
        self._overlays(ee)
        self._point_signals(rows)

    def _world_geom_pose(self, g: int) -> rr.Transform3D:
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
        return rr.Transform3D(translation=data.geom_xpos[g],
                              quaternion=rr.Quaternion(xyzw=_xyzw(quat)))

    def _overlays(self, ee: np.ndarray | None) -> None:
        s, rec, name = self.result.scenario, self.rec, self.plane_axes
        obstacle = s.section("obstacle")
        if obstacle is not None:
            center = np.asarray(obstacle.center, float)
            rec.log("scene/obstacle", rr.LineStrips3D(
                [plane_to_world(name, _circle(center, obstacle.radius))],
                radii=[0.003], colors=[_OVERLAY_RGBA["obstacle"]],
                labels=[f"obstacle r = {obstacle.radius:g} m"]), static=True)
        ab = _segment_ab(self.result.robot)
        if ab is not None:
            pts = plane_to_world(name, np.stack(ab))
            rec.log("scene/segment_AB", rr.LineStrips3D(
                [pts], radii=[0.004], colors=[_OVERLAY_RGBA["segment_AB"]]), static=True)
            rec.log("scene/segment_AB/ends", rr.Points3D(
                pts, radii=[0.015], labels=["A", "B"],
                colors=[_OVERLAY_RGBA["segment_AB"]]), static=True)
        task = s.section("task")
        if task is not None and ee is not None:
            # p_d(t) = p(0) + pdot_d t over the run (exercise 1's task).
            ax, ay = name
            p0 = np.array([ee[0, ax], ee[0, ay]])
            span = self.t_states[-1] - self.t_states[0]
            end = p0 + np.asarray(task.pdot_d, float) * span
            pts = plane_to_world(name, np.stack([p0, end]))
            pts[:, 3 - ax - ay] = ee[0, 3 - ax - ay]  # at the end effector's height
            rec.log("scene/desired_path", rr.LineStrips3D(
                [pts], radii=[0.003], colors=[_OVERLAY_RGBA["desired_path"]],
                labels=["p_d(t)"]), static=True)

    def _point_signals(self, rows: np.ndarray) -> None:
        steps = rows[rows < self.traj.n_steps]
        if len(steps) == 0:
            return
        index = [rr.TimeColumn(TIMELINE, duration=self.t_steps[steps])]
        for sig, values in self.traj.signals.items():
            v = np.asarray(values, float)
            if not is_point_signal(sig, v.shape[1:]):
                continue
            pts = v[steps].reshape(len(steps), -1, v.shape[-1])  # (F, k, 2|3)
            if pts.shape[-1] == 2:
                pts = plane_to_world(self.plane_axes, pts)
            path = f"scene/{safe_name(sig)}"
            self.rec.log(path, rr.Points3D.from_fields(
                radii=[0.008], colors=[_OVERLAY_RGBA["points"]]), static=True)
            self.rec.send_columns(path, indexes=index, columns=rr.Points3D.columns(
                positions=pts.reshape(-1, 3)).partition(np.full(len(steps), pts.shape[1])))

    def properties(self, yaml_text: str) -> None:
        s = self.result.scenario
        self.rec.send_recording_name(s.name)
        self.rec.send_property(PROPERTIES, rr.AnyValues(
            sdk_version=rr.__version__,
            mujoco_version=mujoco.__version__,
            scenario=s.name,
            model=s.robot_name,
            scenario_yaml=yaml_text,
        ))


def has_own_command(traj: Trajectory) -> bool:
    """Whether the law's recorded command is not simply ctrl (a velocity command)."""
    c = getattr(traj, "command", None)
    return c is not None and c.size > 0 and (c.shape != traj.ctrl.shape
                                              or not np.array_equal(c, traj.ctrl))


def blueprint(result: Any) -> rrb.Blueprint:
    """The default layout: the scene and the checks beside a grid of time-series plots."""
    trace = rrb.VisibleTimeRanges([rr.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative())])
    scene = rrb.Spatial3DView(origin="scene", name="scene",
                              overrides={"scene/ee_trace": trace})
    plots = [rrb.TimeSeriesView(origin="timeseries/q", name="q [rad | m]"),
             rrb.TimeSeriesView(origin="timeseries/ctrl", name="ctrl [N | N m]")]
    if has_own_command(result.trajectory):
        plots.append(rrb.TimeSeriesView(origin="timeseries/command",
                                        name="the law's command q'_r [rad/s | m/s]"))
    for name in result.trajectory.signals:
        plots.append(rrb.TimeSeriesView(origin=f"timeseries/{safe_name(name)}", name=name))
    plots += [rrb.TimeSeriesView(origin="timeseries/qdot", name="qdot [rad/s | m/s]"),
              rrb.TimeSeriesView(origin="timeseries/qacc", name="qacc [rad/s^2 | m/s^2]"),
              rrb.TimeSeriesView(origin="checks", contents=["$origin/**", "- $origin/table"],
                                 name="checks: analytic vs simulated")]
    left = rrb.Vertical(scene, rrb.TextDocumentView(origin="checks/table", name="checks"),
                        row_shares=[3, 1])
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Grid(*plots), column_shares=[1, 1]),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def record(result: Any, path: str | Path, *, yaml_text: str | None = None) -> Path:
    """Write the recording of ``result`` to ``path`` (a ``.rrd`` file) and return it.

    Args:
        result: a finished run (sim.runner.Result).
        path: the file to write; its folder is created. Written as ``path`` plus a
            temporary suffix, renamed to ``path`` when complete.
        yaml_text: the scenario's YAML text (default: read from the scenario's source).
    """
    path = Path(path)
    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4(), send_properties=True)
    with atomic_files.replacing(path) as tmp:
        try:
            rec.save(tmp, default_blueprint=blueprint(result))
            w = _Writer(rec, result)
            w.properties(scenario_yaml(result.scenario) if yaml_text is None else yaml_text)
            w.time_series()
            w.checks()
            w.scene()
            rec.flush()
        finally:
            rec.disconnect()  # the file is complete and closed before it is renamed
    return path


# --- playback -----------------------------------------------------------------------


def has_display() -> bool:
    """A display the viewer can open a window on (always on macOS and Windows)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def viewer_command() -> str | None:
    """The ``rerun`` viewer executable: beside this Python (the venv) or on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun")


def how_to_view(path: str | Path) -> str:
    """Plain instructions to open a recording where this process cannot."""
    exe = viewer_command() or "rerun"
    return (f"no display here: to view {path}, run on a machine with a display\n"
            f"    {exe} {path}\n"
            f"or serve it to a browser (then open the printed address):\n"
            f"    {exe} --web-viewer {path}")


def play(path: str | Path) -> tuple[bool, str]:
    """Open ``path`` in the rerun viewer when there is a display.

    Returns:
        (opened, message): whether a viewer was started, and what to tell the user.
    """
    path = Path(path)
    if not has_display():
        return False, how_to_view(path)
    exe = viewer_command()
    if exe is None:
        return False, "the rerun viewer is not installed: pip install rerun-sdk, then " \
                      f"rerun {path}"
    subprocess.Popen([exe, str(path)], start_new_session=True)  # noqa: S603 (our own viewer)
    return True, f"opened {path} in the rerun viewer"
