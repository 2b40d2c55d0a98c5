"""The contract of a control law under test: what the exam's laws and a user's law are.

A law maps the state in MjData to a command; the testbed does everything else (stepping,
actuation, recording, checks)::

    class MyLaw:
        def __init__(self, model: mujoco.MjModel, setup: dict): ...
        def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None: ...
        def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]: ...

- ``setup`` is the scenario's data as plain dicts, lists and floats: the keys of
  ``SETUP_KEYS``, and each of the exercise's own sections (exercise 1: ``task`` and
  ``obstacle``, None when absent).
- ``reset`` is called once at t = 0, after mj_forward.
- ``__call__`` is called at the start of each control period, after mj_step1 (positions,
  velocities, the factorized inertia, ``qfrc_bias`` and Jacobians are those of the
  current state). It returns the command: q'_r (one number per dof) for exercise 1,
  which the testbed's velocity loop realizes; one torque or force per actuator, in
  actuator order, for exercises 2 and 3.
- A law that raises, or returns a wrong or non-finite command, stops the run with a
  ``LawError`` (exit status 3).

A law is named ``"FILE.py:Class"`` (FILE relative to the scenario file, or absolute) or
``"package.module:Class"``, in the scenario's ``controller.law`` or on the command line
(``--law``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import mujoco

from sim.errors import SimulationError
from sim.untrusted_text import one_line

__all__ = ["SETUP_KEYS", "Law", "LawError"]

#: The keys of every law's ``setup`` and what each holds, beside the exercise's own sections.
SETUP_KEYS: Mapping[str, str] = {
    "model": "the robot's name",
    "params": "every exam symbol of the robot, defaults filled",
    "controller": "the scenario's controller section, defaults filled",
    "initial": "{q, qdot}: the robot's joints' state the run starts from",
    "timestep": "[s] MuJoCo's timestep",
    "control_period": "[s] the law is called once per control period",
    "duration": "[s] how long the run lasts",
}


@runtime_checkable
class Law(Protocol):
    """A control law: the state after mj_step1 -> a command (a sequence of floats)."""

    def __init__(self, model: mujoco.MjModel, setup: dict[str, Any]) -> None:
        """Build the law for ``model`` with the scenario's ``setup`` (SETUP_KEYS)."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture what the law needs at t = 0 (after mj_forward)."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """The command of the current state."""


class LawError(SimulationError):
    """The law under test failed: it raised, or returned a wrong or non-finite command.

    Exit status 3, like a diverged run; the message names the law's file and line, the
    step and time, and what the law returned. ``step`` is set by the stepping loop.

    Attributes:
        where: ``file:line`` in the law's source (the frame that raised, or its
            ``__call__``).
        returned: repr of what the law returned ("" when it raised).
    """

    def __init__(self, message: str, *, where: str, returned: str = "", step: int = 0,
                 time: float = 0.0):
        # The law's own text (its exception, its repr): one printable line, capped, as
        # testbed grade shows it, so that it cannot forge a line of a table or a log.
        self.detail = one_line(message)
        self.where = one_line(where)
        self.returned = one_line(returned)
        super().__init__(message, step=step, time=time)
        self.at(step, time)

    def at(self, step: int, time: float) -> LawError:
        """Place the failure at ``step`` (time [s]); returns self."""
        self.step, self.time = step, time
        text = f"law failed at step {step} (t = {time:.6g} s), {self.where}: {self.detail}"
        if self.returned:
            text += f"; it returned {self.returned}"
        self.args = (text,)
        return self
