"""Gymnasium environments over the testbed's one stepping loop.

An environment is a scenario (the same YAML files as ``testbed run``) prepared by
sim.runner.prepare: the same model build, the same initial-state validation, the same
Simulation. ``step(action)`` runs one control period through Simulation.step, so a policy
that writes the exam's command reproduces ``testbed run`` bit for bit.
"""

from __future__ import annotations

import abc
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from sim import runner
from sim.errors import SimulationError
from sim.scenario import Scenario, load, parse

SCENARIOS = Path(__file__).resolve().parent.parent.parent / "scenarios"


def load_scenario(scenario: str | Path | Scenario | None, default: str,
                  overrides: dict[str, Any]) -> Scenario:
    """The scenario of an environment: a file (default: scenarios/<default>) with overrides.

    Overrides are top-level scenario keys (``initial``, ``obstacle``, ``params``,
    ``controller``, ``task``, ``duration``...); a mapping value is merged into the file's.
    """
    if isinstance(scenario, Scenario) and not overrides:
        return scenario
    if isinstance(scenario, Scenario):
        data = scenario.model_dump(exclude={"source"}, exclude_defaults=True)
        source = scenario.source
    else:
        path = Path(scenario) if scenario is not None else SCENARIOS / default
        if not overrides:
            return load(path)
        import yaml

        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        source = str(path)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return parse(data, source=source)


class Command:
    """A controller that writes a given command into data.ctrl (the agent's action)."""

    def __init__(self, nu: int):
        self.value = np.zeros(nu)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Nothing to capture: the agent supplies every command."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Apply the last action."""
        data.ctrl[:] = self.value


class TestbedEnv(gym.Env, abc.ABC):
    """Base of the testbed's environments (float64 observations and actions).

    Episodes are truncated at the scenario's ``duration``.

    Subclasses set ``default_scenario`` and implement ``_observation``, ``_reward``,
    ``_terminated`` and the spaces; they may replace ``self.command`` by a controller
    that turns the action into joint torques (a low-level loop).

    Args:
        scenario: a scenario file or Scenario (default: the subclass's).
        render_mode: None or "rgb_array".
        width, height: image size of rgb_array renders [px].
        **overrides: scenario keys to override (see load_scenario).
    """

    __test__ = False
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    default_scenario = ""
    observation_space: gym.spaces.Box
    action_space: gym.spaces.Box

    def __init__(self, scenario: str | Path | Scenario | None = None, *,
                 render_mode: str | None = None, width: int = 480, height: int = 360,
                 **overrides: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.scenario = load_scenario(scenario, self.default_scenario, overrides)
        prepared = runner.prepare(self.scenario)
        self.robot = prepared.robot
        self.experiment = prepared.experiment
        self.sim = prepared.simulation
        self.model, self.data = self.sim.model, self.sim.data
        self.dt = self.model.opt.timestep * self.sim.steps_per_control  # [s] control period
        self.render_mode = render_mode
        self._size = (height, width)
        self._renderer: Any = None
        self.command: Any = Command(self.model.nu)
        self.failure = ""
        self._action: np.ndarray | None = None
        self._t_end = self.scenario.duration - 0.5 * self.model.opt.timestep  # [s]
        self._bounds: tuple[Any, ...] = ()

    # --- what each environment defines ------------------------------------------

    @abc.abstractmethod
    def _observation(self) -> np.ndarray:
        """The observation of the current state (float64)."""

    @abc.abstractmethod
    def _reward(self, action: np.ndarray) -> float:
        """The reward of the step just taken with ``action``."""

    @abc.abstractmethod
    def _terminated(self) -> bool:
        """Whether the episode reached its goal (failures are handled by step)."""

    def _info(self) -> dict[str, Any]:
        return {"time": float(self.data.time)}

    def joint_bounds(self) -> tuple[list[float], list[float]]:
        """Lower and upper bounds of the robot's joints (+/- pi where unlimited)."""
        ranges = [self.robot.joint_range(i) or (-np.pi, np.pi) for i in range(self.robot.n)]
        return [r[0] for r in ranges], [r[1] for r in ranges]

    def _advance(self) -> None:
        """One control period of the stepping loop."""
        self.sim.step(self.command)

    def _apply_action(self, action: np.ndarray) -> None:
        """Hand the (clipped) action to ``self.command`` before the control period."""
        self.command.value[:] = action

    # --- gymnasium API -----------------------------------------------------------

    def initial_state(self, options: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """The scenario's initial state, or one drawn with self.np_random if asked.

        options: {"q": ..., "qdot": ...} to set it, or {"randomize": True} to draw q
        uniformly within the joint ranges and qdot within +/- options["qdot_max"].
        """
        q = np.array(options.get("q", self.experiment.q0), dtype=np.float64)
        qdot = np.array(options.get("qdot", self.experiment.qdot0), dtype=np.float64)
        if options.get("randomize"):
            for i in range(self.robot.n):
                rng = self.robot.joint_range(i) or (-np.pi, np.pi)
                q[i] = self.np_random.uniform(*rng)
            vmax = float(options.get("qdot_max", 1.0))
            qdot[: self.robot.n] = self.np_random.uniform(-vmax, vmax, self.robot.n)
        return q, qdot

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode at the scenario's initial state (see initial_state)."""
        super().reset(seed=seed)
        q, qdot = self.initial_state(options or {})
        self.sim.reset(q, qdot)
        self.command.reset(self.model, self.data)
        self.failure = ""
        return self._observation(), self._info()

    def step(self, action: Any):
        """Apply ``action`` (clipped to the action space) for one control period."""
        a = self._action
        if a is None:  # allocated once: the spaces are set by the subclass's __init__
            a = self._action = np.zeros(self.action_space.shape)
            self._bounds = (self.action_space.low, self.action_space.high,
                            tuple(zip(self.observation_space.low.tolist(),
                                      self.observation_space.high.tolist(), strict=True)))
        a_lo, a_hi, o_bounds = self._bounds
        a[...] = action
        if not math.isfinite(a.dot(a)):
            raise ValueError(f"action must be finite, got {a}")
        np.minimum(np.maximum(a, a_lo, out=a), a_hi, out=a)
        self._apply_action(a)
        try:
            self._advance()
        except SimulationError as exc:
            self.failure = str(exc)
        obs = self._observation()
        # Plain floats: on a handful of numbers this beats numpy's comparisons and any().
        if not self.failure and not all(lo <= x <= hi for x, (lo, hi)
                                        in zip(obs.tolist(), o_bounds, strict=True)):
            self.failure = "the observation left its bounds (speed or workspace limit)"
        space = self.observation_space
        info = self._info()
        if self.failure:
            obs = np.clip(np.nan_to_num(obs, nan=0.0), space.low, space.high)
            info["failure"] = self.failure
            return obs, 0.0, True, False, info
        truncated = self.data.time >= self._t_end
        return obs, float(self._reward(a)), bool(self._terminated()), bool(truncated), info

    def render(self):
        """An RGB image (H, W, 3) of the current state, with MuJoCo's Renderer."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from sim.render import offscreen_gl

            offscreen_gl()
            _check_gl_backend()
            try:
                self._renderer = mujoco.Renderer(self.model, *self._size)
            except Exception as exc:  # MuJoCo raises FatalError or RuntimeError without GL
                raise RuntimeError(
                    "rgb_array rendering needs an OpenGL backend: set MUJOCO_GL=egl (libegl1) "
                    f"or osmesa (libosmesa6) before importing mujoco ({exc})") from None
        self._renderer.update_scene(self.data)
        return self._renderer.render()

    def close(self):
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _check_gl_backend() -> None:
    """Refuse to render where MuJoCo would abort the process (GLFW without a display)."""
    import os

    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # another MuJoCo layout: let the Renderer report
        return
    backend = getattr(gl_context, "_MUJOCO_GL", "egl")
    if backend in ("", "glfw", "enable", "enabled", "on", "true", "1") and not os.environ.get("DISPLAY"):
        raise RuntimeError(
            "rgb_array rendering without a display needs MUJOCO_GL=egl or osmesa, set before "
            "mujoco is first imported (import sim first, or set it in the environment)")


def box(low: Any, high: Any) -> gym.spaces.Box:
    """A float64 Box."""
    return gym.spaces.Box(np.asarray(low, np.float64), np.asarray(high, np.float64), dtype=np.float64)
