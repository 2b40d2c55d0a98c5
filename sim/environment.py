"""Gymnasium environments over the testbed's one stepping loop.

An environment is a scenario (the same YAML files as ``testbed run``) prepared by
sim.runner.prepare: the same model build, the same initial-state validation, the same
Simulation. ``step(action)`` runs one control period through Simulation.step, so a policy
that writes the exam's command reproduces ``testbed run`` bit for bit.
"""

from __future__ import annotations

import abc
import math
import struct
from collections.abc import Callable
from operator import le, mul
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from sim import resources, runner
from sim.render import offscreen_gl
from sim.scenario import Scenario, load, parse

SCENARIOS = resources.scenarios()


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
    """The loop's controller for an agent's torques: it writes the last action into data.ctrl.

    ``value`` holds the command (nu floats, physical units); the write packs them into
    data.ctrl's buffer (bound at reset) with one struct call, no numpy call in the step.

    Attributes:
        command_size: nu.
        law: the command's author, here the agent (this object).
    """

    def __init__(self, nu: int):
        self.command_size = nu
        self.law = self
        self.value: list[float] = [0.0] * nu
        self._data: mujoco.MjData | None = None
        self._pack = struct.Struct(f"{nu}d").pack_into  # nu doubles, native order
        self._ctrl: Any = bytearray(8 * nu)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Bind data.ctrl; the agent supplies every command."""
        self._data = data
        self._ctrl = data.ctrl

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[float]:
        """Apply the last action; return it."""
        if data is not self._data:
            self.reset(model, data)
        self._pack(self._ctrl, 0, *self.value)
        return self.value


ACTION_SPACES = ("normalized", "physical")
OBSERVATION_SCALES = ("physical", "unit")


class TestbedEnv(gym.Env, abc.ABC):
    """Base of the testbed's environments.

    Actions: by default ``Box(-1, 1, float32)``, mapped affinely onto the physical
    bounds [lo, hi] of the command (u = (lo + hi) / 2 + (hi - lo) / 2 * a, a clipped to
    [-1, 1] first); ``action_space="physical"`` takes the command itself, float64 in its
    units, clipped to [lo, hi].

    Observations: float64 in SI units within finite bounds; ``observation_scale="unit"``
    divides each component by its typical magnitude (the subclass's ``obs_unit``, listed
    in its docstring), so that the values are about [-1, 1] (the bounds are divided too).

    Episodes are truncated at the scenario's ``duration``. An observation that leaves
    its bounds (a speed or workspace limit) ends the episode: terminated, reward
    ``-failure_penalty`` (so that ending an episode early never pays), the observation
    clipped into the space, and ``info["failure"]`` naming the component, its value and
    its bound (``info["observation"]`` is the unclipped one).
    A MuJoCo warning or a non-finite state raises sim.errors.SimulationError: the
    physics diverged and there is no observation to return.

    Subclasses set ``default_scenario``, call ``_set_spaces`` in their ``__init__`` and
    implement ``_observe`` and ``_outcome``; they may replace ``self.command`` by a
    controller that turns the action into joint torques (a low-level loop), and set
    ``self.action_target`` to the object whose ``value`` takes the physical command.

    Args:
        scenario: a scenario file or Scenario (default: the subclass's).
        action_space: "normalized" (default) or "physical".
        observation_scale: "physical" (default) or "unit".
        failure_penalty: minus the reward of the step whose observation left its bounds.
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
                 action_space: str = "normalized", observation_scale: str = "physical",
                 failure_penalty: float = 100.0, render_mode: str | None = None,
                 width: int = 480, height: int = 360, **overrides: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if action_space not in ACTION_SPACES:
            raise ValueError(f"action_space must be one of {ACTION_SPACES}, got {action_space!r}")
        if observation_scale not in OBSERVATION_SCALES:
            raise ValueError(f"observation_scale must be one of {OBSERVATION_SCALES}, "
                             f"got {observation_scale!r}")
        self.action_mode = action_space
        self.failure_penalty = float(failure_penalty)
        self.observation_scale = observation_scale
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
        self.action_target: Any = self.command  # its ``value``: the physical command
        self._t_end = self.scenario.duration - 0.5 * self.model.opt.timestep  # [s]
        # Live views of the state, bound once (MjData's arrays are views of its buffer).
        self._qpos, self._qvel = self.data.qpos.data, self.data.qvel.data

    def _set_spaces(self, *, command_low: Any, command_high: Any, obs_low: Any, obs_high: Any,
                    obs_unit: Any, obs_names: list[str]) -> None:
        """Build both spaces and the per-step constants from the physical bounds.

        Args:
            command_low: (na,) lower bounds of the physical command.
            command_high: (na,) upper bounds of the physical command.
            obs_low: (no,) finite lower bounds of the physical observation.
            obs_high: (no,) finite upper bounds of the physical observation.
            obs_unit: (no,) typical magnitude of each component (observation_scale="unit").
            obs_names: (no,) component names, for the failure message.
        """
        c_lo = np.asarray(command_low, np.float64)
        c_hi = np.asarray(command_high, np.float64)
        o_lo = np.asarray(obs_low, np.float64)
        o_hi = np.asarray(obs_high, np.float64)
        unit = np.asarray(obs_unit, np.float64)
        if not (np.isfinite(o_lo).all() and np.isfinite(o_hi).all() and (unit > 0).all()):
            raise ValueError("observation bounds must be finite and units positive")
        if not (c_lo < c_hi).all():
            raise ValueError(f"expected command bounds lo < hi, got {c_lo}, {c_hi}")
        self.command_low, self.command_high = c_lo, c_hi
        self.obs_unit = unit
        self.obs_names = list(obs_names)
        self._command_of = command_map(c_lo.tolist(), c_hi.tolist(),
                                       normalized=self.action_mode == "normalized")
        if self.action_mode == "normalized":
            na = len(c_lo)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (na,), dtype=np.float32)
        else:
            self.action_space = box(c_lo, c_hi)
        self._a_shape = self.action_space.shape
        self._o_lo, self._o_hi = o_lo.tolist(), o_hi.tolist()
        if self.observation_scale == "unit":
            self.observation_space = box(o_lo / unit, o_hi / unit)
            self._inv_unit: list[float] | None = (1.0 / unit).tolist()
        else:
            self.observation_space = box(o_lo, o_hi)
            self._inv_unit = None

    # --- what each environment defines ------------------------------------------

    @abc.abstractmethod
    def _observe(self, t: float) -> list[float]:
        """The observation of the current state at time t [s], physical units, as floats."""

    @abc.abstractmethod
    def _outcome(self, t: float) -> tuple[float, bool, dict[str, Any]]:
        """Reward, goal reached, and a new info dict (as ``_info(t)``) of the last step.

        Called after ``_observe``.
        """

    def _info(self, t: float) -> dict[str, Any]:
        """A new info dict at time t [s] (after ``_observe``)."""
        return {"time": t}

    def joint_bounds(self) -> tuple[list[float], list[float]]:
        """Observation bounds of the robot's joints.

        A limited joint's range widened by 5 % of it on each side (MuJoCo's limits are
        soft: a joint pressed on its limit goes slightly past it); +/- 2 pi where a joint
        is unlimited.
        """
        lo, hi = [], []
        for i in range(self.robot.n):
            r = self.robot.joint_range(i)
            if r is None:
                lo.append(-2 * np.pi)
                hi.append(2 * np.pi)
            else:
                margin = 0.05 * (r[1] - r[0])
                lo.append(r[0] - margin)
                hi.append(r[1] + margin)
        return lo, hi

    def _advance(self) -> None:
        """One control period of the stepping loop."""
        self.sim.step(self.command)

    def to_command(self, action: Any) -> list[float]:
        """The physical command of an action of the action space (clipped to it)."""
        x = action.tolist() if type(action) is np.ndarray and action.shape == self._a_shape \
            else self._as_action(action)
        u = self._command_of(x)
        if u is None:
            raise ValueError(f"action must be finite, got {action}")
        return u

    def _as_action(self, action: Any) -> list[float]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._a_shape:
            raise ValueError(f"expected an action of shape {self._a_shape}, got {a.shape}")
        return a.tolist()

    def observation_of(self, values: list[float]) -> np.ndarray:
        """The observation array of physical values (scaled if observation_scale="unit")."""
        inv = self._inv_unit
        return np.array(values if inv is None else list(map(mul, values, inv)))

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
        t = self.data.time
        return self.observation_of(self._observe(t)), self._info(t)

    def step(self, action: Any):
        """Apply ``action`` (clipped to the action space) for one control period.

        Raises:
            ValueError: an action of the wrong shape or not finite.
            SimulationError: the physics diverged (a MuJoCo warning or a non-finite state).
        """
        self.action_target.value = self.to_command(action)
        self._advance()
        t = self.data.time  # [s] read once: each read is a call into the bindings
        values = self._observe(t)
        # Plain floats: on a handful of numbers this beats numpy's comparisons and any().
        if not (all(map(le, self._o_lo, values)) and all(map(le, values, self._o_hi))):
            return self._left_bounds(values)
        inv = self._inv_unit
        obs = np.array(values if inv is None else list(map(mul, values, inv)))
        reward, terminated, info = self._outcome(t)
        return obs, reward, terminated, t >= self._t_end, info

    def _left_bounds(self, values: list[float]):
        """End the episode on an observation outside its bounds, saying which and why."""
        raw = np.array(values)
        lo, hi = np.array(self._o_lo), np.array(self._o_hi)
        i = int(np.argmax((raw < lo) | (raw > hi)))
        side = f"< {lo[i]:g}" if raw[i] < lo[i] else f"> {hi[i]:g}"
        info = self._info(self.data.time)
        info["failure"] = (f"observation {self.obs_names[i]} = {raw[i]:.6g} {side} left its bound "
                           f"at t = {self.data.time:.6g} s (speed or workspace limit)")
        info["observation"] = self.observation_of(values)
        clipped = np.clip(raw, lo, hi).tolist()
        return self.observation_of(clipped), -self.failure_penalty, True, False, info

    def render(self):
        """An RGB image (H, W, 3) of the current state, with MuJoCo's Renderer."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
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


def command_map(lo: list[float], hi: list[float], *,
                normalized: bool) -> Callable[[list[float]], list[float] | None]:
    """The physical command of an action's floats, clipped; None if one is not finite.

    Normalized: u = mid + half * clip(a, -1, 1), with mid = (lo + hi) / 2 and
    half = (hi - lo) / 2; physical: u = clip(a, lo, hi). Unrolled for the environments'
    2 and 3 components: right after MuJoCo's step, a comprehension's call (and map's)
    costs several times the arithmetic.

    Args:
        lo: (na,) lower bounds of the physical command.
        hi: (na,) upper bounds.
        normalized: whether the action is in [-1, 1] (else in the command's units).
    """
    isfinite = math.isfinite
    mid = [0.5 * (a + b) for a, b in zip(lo, hi, strict=True)]
    half = [0.5 * (b - a) for a, b in zip(lo, hi, strict=True)]
    n = len(lo)
    if normalized and n == 2:
        (m0, m1), (h0, h1) = mid, half

        def normalized2(x: list[float]) -> list[float] | None:
            a0, a1 = x
            if not isfinite(a0 + a1):
                return None
            return [m0 + h0 * (1.0 if a0 > 1.0 else -1.0 if a0 < -1.0 else a0),
                    m1 + h1 * (1.0 if a1 > 1.0 else -1.0 if a1 < -1.0 else a1)]
        return normalized2
    if normalized and n == 3:
        (m0, m1, m2), (h0, h1, h2) = mid, half

        def normalized3(x: list[float]) -> list[float] | None:
            a0, a1, a2 = x
            if not isfinite(a0 + a1 + a2):
                return None
            return [m0 + h0 * (1.0 if a0 > 1.0 else -1.0 if a0 < -1.0 else a0),
                    m1 + h1 * (1.0 if a1 > 1.0 else -1.0 if a1 < -1.0 else a1),
                    m2 + h2 * (1.0 if a2 > 1.0 else -1.0 if a2 < -1.0 else a2)]
        return normalized3
    if normalized:
        def normalized_n(x: list[float]) -> list[float] | None:
            if not isfinite(sum(x)):
                return None
            return [m + h * (1.0 if a > 1.0 else -1.0 if a < -1.0 else a)
                    for m, h, a in zip(mid, half, x, strict=True)]
        return normalized_n

    def physical(x: list[float]) -> list[float] | None:
        if not isfinite(sum(x)):
            return None
        return [b if a > b else c if a < c else a for a, c, b in zip(x, lo, hi, strict=True)]
    return physical


def box(low: Any, high: Any) -> gym.spaces.Box:
    """A float64 Box."""
    return gym.spaces.Box(np.asarray(low, np.float64), np.asarray(high, np.float64), dtype=np.float64)
