"""Pictures of the robots: headless stills with ``mujoco.Renderer``, and live viewing.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported, so each
still is rendered in a child process (``python -m sim.render``) that sets it: EGL first,
then OSMesa (or the backend the user set). Where none works, the stills are skipped with
a message saying so, and nothing else fails.

``replay`` shows a finished run in MuJoCo's passive viewer in real time: the recorded
states, so the picture is the run that was checked.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import mujoco

    from sim.scenario import Scenario

WIDTH, HEIGHT = 640, 480  # [px]
_BACKENDS = ("egl", "osmesa")
_TIMEOUT = 120.0  # [s] per child process


def backends() -> tuple[str, ...]:
    """The GL backends to try, in order: the user's ``MUJOCO_GL`` if set, then EGL, OSMesa."""
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    return ((user,) if user else ()) + tuple(b for b in _BACKENDS if b != user)


def offscreen_gl() -> str:
    """Make in-process off-screen rendering possible; return the GL backend in use.

    Without a display and with no ``MUJOCO_GL`` set by the user, this sets it to EGL (only
    then: a user's choice is kept) and re-reads MuJoCo's GL module, which chose its
    backend when MuJoCo was first imported. Called by the renderers (the environments'
    rgb_array), never on import.
    """
    import importlib

    from mujoco.rendering.classic import gl_context

    if not os.environ.get("DISPLAY") and not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = "egl"
        importlib.reload(gl_context)
    return str(getattr(gl_context, "_MUJOCO_GL", "") or "glfw")


def still_qpos(scenario: Scenario, model: mujoco.MjModel) -> np.ndarray:
    """The configuration to picture: the scenario's initial q, else the ``home`` keyframe."""
    import mujoco

    q = np.array(model.qpos0, dtype=float)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        q[:] = model.key_qpos[key]
    init = getattr(getattr(scenario, "initial", None), "q", None)
    if init is not None and len(init) <= model.nq:
        q[: len(init)] = init
    return q


def render_scenario(scenario_file: str | Path, out: str | Path) -> Path:
    """Render the robot of one scenario file to the PNG ``out`` (in this process's GL).

    Raises:
        ScenarioError: the scenario or its model is invalid.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image
    import mujoco

    from sim.model import build  # mujoco, imported once MUJOCO_GL is set
    from sim.scenario import load  # mujoco, through the robots' records

    s = load(scenario_file)
    robot = build(s.robot, s.robot_params, obstacle=s.section("obstacle"), timestep=s.timestep)
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = still_qpos(s, m)
    mujoco.mj_forward(m, d)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    # Frame the robot as posed (m.stat is of qpos0): the box around its geoms' ends,
    # planes left out.
    ends = []
    for g in range(m.ngeom):
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        half = m.geom_size[g, 1] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        ends += [d.geom_xpos[g] + half * axis, d.geom_xpos[g] - half * axis]
    lo, hi = np.min(ends, axis=0), np.max(ends, axis=0)
    cam.lookat[:] = (lo + hi) / 2
    cam.distance = 1.8 * max(float(np.max(hi - lo)), 0.2)
    m.vis.headlight.ambient[:] = 0.4  # flat planar robots read better evenly lit
    angles = s.robot.camera_angles
    cam.azimuth, cam.elevation = angles["azimuth"], angles["elevation"]
    with mujoco.Renderer(m, HEIGHT, WIDTH) as renderer:
        renderer.update_scene(d, camera=cam)
        image = renderer.render()
    # No skybox in these models: the empty background renders pure black; paper-white
    # reads better in a report (lit geometry is never exactly black).
    image = image.copy()
    image[(image == 0).all(axis=-1)] = 255
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(out, image)
    return out


def render_stills(scenario_files: dict[str, Path], out_dir: str | Path) -> tuple[dict[str, Path], str]:
    """One still per robot, rendered headless in a child process.

    Args:
        scenario_files: robot name -> a scenario file of that robot (its params, obstacle
            and initial q are pictured).
        out_dir: folder of the PNG files (``<robot>.png``).

    Returns:
        (stills, message): robot -> PNG path for each still written, and an empty string,
        or a plain message saying why they were skipped.
    """
    out_dir = Path(out_dir)
    stills: dict[str, Path] = {}
    errors: list[str] = []
    for backend in backends():
        errors.clear()
        for robot, scenario_file in scenario_files.items():
            if robot in stills:
                continue
            out = out_dir / f"{robot}.png"
            env = {**os.environ, "MUJOCO_GL": backend}
            if backend == "egl":
                env.setdefault("PYOPENGL_PLATFORM", "egl")
            elif backend == "osmesa":
                env.setdefault("PYOPENGL_PLATFORM", "osmesa")
            try:
                proc = subprocess.run(  # noqa: S603 (this Python, this module)
                    [sys.executable, "-m", "sim.render", str(scenario_file), str(out)],
                    env=env, capture_output=True, text=True, timeout=_TIMEOUT)
            except subprocess.TimeoutExpired:
                errors.append(f"{robot}: {backend} timed out")
                continue
            if proc.returncode == 0 and out.is_file() and out.stat().st_size > 0:
                stills[robot] = out
            else:
                last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
                errors.append(f"{robot}: {backend}: {last}")
        if len(stills) == len(scenario_files):
            return stills, ""
    missing = sorted(set(scenario_files) - set(stills))
    message = (f"robot stills skipped for {', '.join(missing)}: no OpenGL backend worked "
               f"(tried MUJOCO_GL={', '.join(backends())}; EGL needs libegl1, OSMesa needs "
               f"libosmesa6). Last errors: {'; '.join(errors)}") if missing else ""
    return stills, message


# --- live viewing -------------------------------------------------------------------


def has_display() -> bool:
    """A display MuJoCo's viewer can open a window on (always assumed off Linux)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def replay(result: Any, *, speed: float = 1.0) -> str:
    """Show a finished run in MuJoCo's passive viewer, in real time.

    The viewer poses the recorded states (``result.trajectory.q``) at their times, so
    what is shown is the run that was checked.

    Returns:
        A message for the user (what was shown, or why nothing was).
    """
    if not has_display():
        return ("no display: cannot open MuJoCo's viewer here (set DISPLAY, or view the "
                "recording with `testbed play`); the run was done headless")
    import mujoco
    import mujoco.viewer

    model = result.robot.model
    traj = result.trajectory
    data = mujoco.MjData(model)
    rate = 60.0  # [Hz] frames shown
    stride = max(1, int(round(1.0 / (rate * traj.timestep))))
    with mujoco.viewer.launch_passive(model, data) as viewer:
        start = time.perf_counter()
        for k in range(0, len(traj.t), stride):
            if not viewer.is_running():
                break
            data.qpos[:] = traj.q[k]
            data.qvel[:] = traj.qdot[k]
            data.time = traj.t[k]
            mujoco.mj_forward(model, data)
            viewer.sync()
            lag = (traj.t[k] - traj.t[0]) / speed - (time.perf_counter() - start)
            if lag > 0:
                time.sleep(lag)
    return f"shown {traj.t[-1] - traj.t[0]:.3g} s of {result.scenario.name} in MuJoCo's viewer"


def _main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m sim.render SCENARIO.yaml OUT.png", file=sys.stderr)
        return 2
    render_scenario(argv[0], argv[1])
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
