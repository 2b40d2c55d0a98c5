"""The one stepping loop: mj_step1 -> controller -> mj_step2, with safety checks.

The CLI, the gymnasium environments and the tests all step through ``Simulation``, so
they cannot drift apart. After mj_step1 the controller sees positions, velocities, the
factorized inertia (for mj_solveM), Jacobians and qfrc_bias of the current state, all
consistent; it writes ``data.ctrl``, and mj_step2 integrates.

Between two steps the data is kept in that "after mj_step1" phase: reset() ends with
mj_forward, and each step runs controller -> mj_step2 -> mj_step1. So a caller that
steps one control period at a time (a gymnasium environment) reads observations that
are consistent with the state, and its policy sees exactly what the loop's controller
sees, at the cost of one mj_step per physics step.

MuJoCo never raises on divergence: by default it resets the state and carries on. Every
model here disables autoreset, and the loop reads MuJoCo's warning counters and the
finiteness of the state, stopping with a SimulationError that names step, time and joint.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NoReturn, Protocol, TypeVar, cast

import mujoco
import numpy as np
import numpy.typing as npt

from sim.errors import SimulationError
from sim.law import LawError
from sim.law_failures import non_finite

_step1, _step2 = mujoco.mj_step1, mujoco.mj_step2
_get_warning_handler, _set_warning_handler = mujoco.get_mju_user_warning, mujoco.set_mju_user_warning

# What every stepping loop shares (this one and sim.batched's):
# steps between two reads of the warning counters; a failure is then located at its
# exact step from the recorded arrays.
CHECK_EVERY = 100
# MuJoCo's own bound on a sane qacc/qvel/qpos magnitude (mjMAXVAL).
MAXVAL = 1e10
# Called with the episodes just finished (a fraction while a batch steps).
Progress = Callable[[float], None]


_Method = TypeVar("_Method", bound=Callable[..., Any])


def _catching_warnings(method: _Method) -> _Method:
    """Run a Simulation method with MuJoCo's warning handler set to the Simulation's own.

    The handler is process-wide. MuJoCo's default one prints to stdout and appends to
    MUJOCO_LOG.TXT in the working directory, and a program embedding the testbed (a
    notebook, a grader) may have its own: the loop installs its handler only while it
    steps, and puts back whatever was there, also when the method raises.
    """

    @functools.wraps(method)
    def wrapper(self: Simulation, *args: Any, **kwargs: Any) -> Any:
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self._on_warning)
        try:
            return method(self, *args, **kwargs)
        finally:
            mujoco.set_mju_user_warning(previous)

    return cast(_Method, wrapper)


_T = TypeVar("_T")


def drive(steps: Generator[Simulation, None, _T]) -> _T:
    """Run a ``Simulation.steps`` generator (or one that yields from it) to its end.

    While it runs, MuJoCo's warning handler is that of the Simulation it last yielded
    (as ``_catching_warnings`` installs it); the previous handler is put back after.
    """
    previous = _get_warning_handler()
    current = None
    try:
        while True:
            try:
                simulation = next(steps)
            except StopIteration as stop:
                return cast(_T, stop.value)
            if simulation is not current:
                current = simulation
                _set_warning_handler(simulation._handler)
    finally:
        _set_warning_handler(previous)


def insane(x: np.ndarray) -> np.ndarray:
    """Rows of ``x`` with a non-finite entry or one beyond mjMAXVAL: the bad-row test."""
    return (np.abs(np.nan_to_num(x, nan=np.inf)) > MAXVAL).any(axis=1)


def warning_names(counts: np.ndarray) -> str | None:
    """The warnings MuJoCo counted (``counts``: mjData.warning.number), comma-joined, or None."""
    names = [mujoco.mjtWarning(i).name.removeprefix("mjWARN_")
             for i in range(len(counts)) if counts[i]]
    return ", ".join(names) or None


def diverged_joint(m: mujoco.MjModel, counts: np.ndarray, infos: np.ndarray,
                   qacc: np.ndarray) -> str | None:
    """The joint where a state diverged, for the failure's message.

    MuJoCo's own index for a warning if it gives one (``infos``: mjData.warning.lastinfo;
    a dof for BADQACC and BADQVEL, an actuator for BADCTRL), else the dof of the largest
    or a non-finite acceleration ``qacc``. None in a model without dofs.
    """
    W = mujoco.mjtWarning
    dof = None
    for i in range(len(counts)):
        if not counts[i]:
            continue
        info = int(infos[i])
        if i in (W.mjWARN_BADQACC, W.mjWARN_BADQVEL) and 0 <= info < m.nv:
            dof = info
        elif i == W.mjWARN_BADCTRL and 0 <= info < m.nu:
            dof = int(m.jnt_dofadr[int(m.actuator_trnid[info, 0])])
    if dof is None or not 0 <= dof < m.nv:
        if not m.nv:
            return None
        dof = int(np.argmax(np.nan_to_num(np.abs(qacc), nan=np.inf)))
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.dof_jntid[dof]))


class Controller(Protocol):
    """What the loop steps: a law and its actuation.

    From the state (after mj_step1) to ``data.ctrl``, returning the command it applied
    (recorded in Trajectory.command).

    A law under test (sim.law) is wrapped in one: sim.actuation.Torque (the command is the
    actuators' ctrl) or sim.actuation.VelocityLoop (the command is q'_r).
    Any state is set in ``reset`` (called once at t = 0, after mj_forward) and kept on
    the object, never global.

    Attributes:
        command_size: number of values in one command.
        law: the law whose command it is (named in failure messages).
    """

    command_size: int
    law: Any

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture what the law needs at t = 0 (e.g. q(0), qdot(0))."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """Write the ctrl of the current state into ``data.ctrl``; return the command."""


class Probe(Protocol):
    """An extra signal recorded once per physics step, into row k of Trajectory.signals.

    When it is called: after mj_step2 of step k, before mj_step1 of step k + 1. So in
    ``data``:

    - ``time``, ``qpos`` and ``qvel`` are already those of step k + 1 (the integrator
      has run): do not read the state there; the trajectory's ``q[k]``, ``qdot[k]`` and
      ``t[k]`` hold state k;
    - everything mj_step1 and mj_step2 computed from state k is still that of state k:
      positions and frames (``xpos``, ``site_xpos``, and a Jacobian from them),
      ``qacc``, ``qfrc_bias``, ``qfrc_constraint``, ``efc_force``, ``actuator_force``,
      ``sensordata``, and the ``ctrl`` applied in step k.

    A probe therefore records what belongs to state k: exercise 3's NormalForce reads
    qfrc_constraint and EndEffector reads site_xpos, row k beside q[k].

    Attributes:
        name: key in Trajectory.signals.
        shape: shape of one sample, at least one dimension: the probe writes into a
            row view ``out[j]``, and a 0-d row would be a copy.
    """

    name: str
    shape: tuple[int, ...]

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> None:
        """Write one sample into ``out`` (shape ``self.shape``)."""


@dataclass
class Trajectory:
    """Time series of one run, as arrays.

    Row k of ``command``, ``ctrl``, ``qacc`` and each signal belongs to the step that
    started from state k; the state arrays have one row more (the final state).

    Attributes:
        timestep: physics timestep [s].
        t: (N+1,) times [s].
        q: (N+1, nq) joint positions.
        qdot: (N+1, nv) joint velocities.
        ctrl: (N, nu) actuator controls applied during each step.
        qacc: (N, nv) acceleration MuJoCo computed in each step.
        command: (N, n_command) the command the law returned for each step (held over a
            control period): q'_r for a velocity command, else the same as ctrl.
        signals: probe name -> ``(N, *shape)``.
        n_steps: number of steps actually taken (N), less than planned if interrupted.
    """

    timestep: float
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    ctrl: np.ndarray
    qacc: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    command: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def n_steps(self) -> int:
        """Number of steps recorded."""
        return len(self.ctrl)

    def index(self, time: float) -> int:
        """Row of the state at ``time`` [s] (rounded to the nearest step)."""
        return int(np.clip(round(time / self.timestep), 0, len(self.t) - 1))

    def truncated(self, n: int) -> Trajectory:
        """The first n steps of this trajectory."""
        return Trajectory(
            timestep=self.timestep,
            t=self.t[: n + 1],
            q=self.q[: n + 1],
            qdot=self.qdot[: n + 1],
            ctrl=self.ctrl[:n],
            qacc=self.qacc[:n],
            signals={k: v[:n] for k, v in self.signals.items()},
            command=self.command[:n],
        )


def row_widths(model: mujoco.MjModel, probes: Sequence[Probe] = (),
               controller: Controller | None = None) -> dict[str, int]:
    """Floats per step of each array of the Trajectory ``run(controller, probes=probes)`` fills.

    One entry per array of ``Trajectory`` (``signals.<name>`` for each probe), so
    ``trajectory_bytes`` counts an array added there once it has its entry here.
    """
    widths = {"t": 1, "q": model.nq, "qdot": model.nv, "ctrl": model.nu, "qacc": model.nv,
              "command": int(getattr(controller, "command_size", model.nu))}
    for p in probes:
        widths[f"signals.{p.name}"] = math.prod(p.shape)
    return widths


def trajectory_bytes(n_steps: int, widths: Mapping[str, int] | Sequence[int]) -> int:
    """Bytes of the Trajectory of an ``n_steps`` run whose rows have these widths.

    Float64 throughout, and every array counted with n_steps + 1 rows (the state arrays
    have them; the others one fewer). A Python int: no overflow for any step count.
    """
    total = sum(widths.values()) if isinstance(widths, Mapping) else sum(widths)
    return 8 * (int(n_steps) + 1) * int(total)


class Simulation:
    """MuJoCo stepping with a control period, safety checks and recording.

    Args:
        model: the compiled model (autoreset must be disabled: sim.model.build does it).
        steps_per_control: physics steps per control period; the command is held
            between two controller calls.
    """

    def __init__(self, model: mujoco.MjModel, *, steps_per_control: int = 1):
        if steps_per_control < 1 or int(steps_per_control) != steps_per_control:
            raise ValueError(f"steps_per_control must be a positive integer, got {steps_per_control}")
        if not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET:
            raise ValueError("the model must disable autoreset, or divergence is hidden")
        self.model = model
        self.data = mujoco.MjData(model)
        self.steps_per_control = int(steps_per_control)
        self._substeps = range(self.steps_per_control - 1)  # made once: step() reuses it
        self._warnings = self.data.warning.number  # live view of MuJoCo's counters
        self._warned = self._warnings.data  # the same as a memoryview: any() skips numpy
        # MuJoCo's first warning text since the run (or the reset) began: the cause, not
        # a consequence, for the error message. Kept per Simulation, by its own handler.
        self.last_warning = ""
        self._handler = self._on_warning  # one bound method: step() installs it per call
        self.interrupted = False  # set by run() when Ctrl-C cut it short

    def _on_warning(self, message: str) -> None:
        if not self.last_warning:
            self.last_warning = message.strip()

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @_catching_warnings
    def reset(self, q: npt.ArrayLike, qdot: npt.ArrayLike | None = None) -> None:
        """Set the state at t = 0, zero the controls, and compute everything derived."""
        m, d = self.model, self.data
        self.last_warning = ""
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q
        d.qvel[:] = 0.0 if qdot is None else qdot
        mujoco.mj_forward(m, d)
        self._check(step=0, full=True)

    def step(self, controller: Controller,
             after_step2: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None) -> None:
        """Advance one control period: the controller is called once, at its start.

        ``after_step2`` (optional) is called after each mj_step2, when constraint forces
        (efc_force) of the step just taken are still in the data: mj_step1 rebuilds them.
        MuJoCo's warning handler is the Simulation's during the step only, as with
        _catching_warnings, swapped here inline: a gymnasium step is a few microseconds,
        and the decorator's wrapper would add as much as the swap itself.
        """
        previous = _get_warning_handler()
        _set_warning_handler(self._handler)
        try:
            m, d = self.model, self.data
            controller(m, d)
            _step2(m, d)
            if after_step2 is not None:
                after_step2(m, d)
            for _ in self._substeps:
                _step1(m, d)
                _step2(m, d)
                if after_step2 is not None:
                    after_step2(m, d)
            _step1(m, d)
            if any(self._warned):  # the step index is worked out only on failure
                self._check(step=int(round(d.time / m.opt.timestep)))
        finally:
            _set_warning_handler(previous)

    def run(
        self,
        controller: Controller,
        n_steps: int,
        *,
        probes: Sequence[Probe] = (),
    ) -> Trajectory:
        """Run ``n_steps`` physics steps from the current state and record them.

        The controller's ``reset`` is called first. Arrays are allocated once; nothing in
        the per-step path allocates.

        Raises:
            SimulationError: a MuJoCo warning or a non-finite state, naming the step (also
                when the controller raised on a state MuJoCo had flagged); its
                ``trajectory`` holds the rows before the failing step.
        """
        return drive(self.steps(controller, n_steps, probes=probes))

    def steps(
        self,
        controller: Controller,
        n_steps: int,
        *,
        probes: Sequence[Probe] = (),
    ) -> Generator[Simulation, None, Trajectory]:
        """``run`` one control period at a time: it yields itself before each law call.

        It yields before the controller's ``reset`` and before each call of the
        controller (the data then holds the state the law is about to see), and returns
        the Trajectory. ``drive`` runs it to its end, as ``run`` does; a caller that steps
        many simulations in lockstep (sim.grading: one round trip to a law process for
        all of them) resumes each in turn, with ``drive``'s warning handler per resume.
        """
        m, d = self.model, self.data
        nq, nv, nu = m.nq, m.nv, m.nu
        nc = int(getattr(controller, "command_size", nu))
        for p in probes:
            if len(p.shape) < 1:
                raise ValueError(f"probe {p.name}: shape must have at least one dimension, got ()")
        traj = Trajectory(
            timestep=m.opt.timestep,
            t=np.empty(n_steps + 1),
            q=np.empty((n_steps + 1, nq)),
            qdot=np.empty((n_steps + 1, nv)),
            ctrl=np.empty((n_steps, nu)),
            qacc=np.empty((n_steps, nv)),
            signals={p.name: np.empty((n_steps, *p.shape)) for p in probes},
            command=np.empty((n_steps, nc)),
        )
        T, Q, V, U, A, C = traj.t, traj.q, traj.qdot, traj.ctrl, traj.qacc, traj.command
        outs = [(p, traj.signals[p.name]) for p in probes]
        qpos, qvel, ctrl, qacc = d.qpos, d.qvel, d.ctrl, d.qacc
        step1, step2 = _step1, _step2
        spc = self.steps_per_control
        h = m.opt.timestep
        t0 = d.time
        law = getattr(controller, "law", controller)
        yield self
        controller.reset(m, d)
        self.interrupted = False
        self.last_warning = ""  # a text left before this run is not this run's
        k = 0
        command: Sequence[float] = ()
        try:
            while k < n_steps:
                end = min(k + CHECK_EVERY, n_steps)
                j = k
                try:
                    for j in range(k, end):
                        Q[j] = qpos
                        V[j] = qvel
                        if j % spc == 0:
                            yield self
                            command = controller(m, d)
                        C[j] = command
                        step2(m, d)
                        U[j] = ctrl
                        A[j] = qacc
                        for probe, out in outs:
                            probe(m, d, out[j])
                        step1(m, d)
                except Exception as exc:
                    # The controller or a probe raised at step j. On a state MuJoCo had
                    # already flagged (the counters are read once a chunk) that is the
                    # divergence showing, reported as such; a law's own failure is placed
                    # at step j; anything else is a bug: re-raise.
                    self._check_commands(traj, law, k, j, t0)
                    self._check_chunk(traj, k, j, failed_at=j)
                    if isinstance(exc, LawError):
                        raise exc.at(j, t0 + j * h) from exc.__cause__
                    raise
                self._check_commands(traj, law, k, end, t0)
                self._check_chunk(traj, k, end)
                k = end
        except KeyboardInterrupt:
            # Keep the whole chunks already checked; row k of the state is recorded.
            self.interrupted = True
            traj = traj.truncated(k)
            traj.t[:] = t0 + h * np.arange(k + 1)
            return traj
        except SimulationError as exc:
            # What was run before the failing step stays available (recording, report).
            exc.trajectory = part = traj.truncated(exc.step)
            part.t[:] = t0 + h * np.arange(exc.step + 1)
            raise
        Q[n_steps] = qpos
        V[n_steps] = qvel
        T[:] = t0 + h * np.arange(n_steps + 1)
        return traj

    def _check_commands(self, traj: Trajectory, law: Any, start: int, end: int,
                        t0: float) -> None:
        """Raise LawError at the first step in [start, end) whose command is not finite.

        Checked before MuJoCo's counters: a NaN command makes MuJoCo warn (BADCTRL), but
        the failure is the law's, unless the state had diverged at an earlier step (the
        law then only met a state MuJoCo had flagged: ``_check_chunk`` reports that).
        """
        rows = traj.command[start:end]
        if np.isfinite(rows).all():
            return
        k = start + int(np.argmax(~np.isfinite(rows).all(axis=1)))
        if insane(traj.qacc[start:k]).any():
            return
        raise non_finite(law, traj.command[k].tolist()).at(k, t0 + k * self.model.opt.timestep)

    # --- safety checks --------------------------------------------------------------

    def _check(self, *, step: int, full: bool = False) -> None:
        """Raise if MuJoCo warned (one step's check).

        MuJoCo's own checks (mj_checkPos, mj_checkVel in mj_step1, mj_checkAcc in
        mj_step2) flag any non-finite or huge qpos, qvel, qacc in the counters; ``full``
        also tests finiteness directly (a state set from outside, before any step).
        """
        d = self.data
        if self._warnings.any() or full and not (np.isfinite(d.qpos).all()
                                                 and np.isfinite(d.qvel).all()):
            self._fail(step=step, qacc=d.qacc, qpos=d.qpos, qvel=d.qvel)

    def _check_chunk(self, traj: Trajectory, start: int, end: int, *,
                     failed_at: int | None = None) -> None:
        """Raise if MuJoCo warned or the state is non-finite after rows [start, end).

        ``failed_at``: the step whose controller call raised (rows up to ``end`` =
        ``failed_at`` are complete); it is the failing step when no recorded row is.
        """
        d = self.data
        finite = np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
        if finite and not self._warnings.any():
            return
        # Locate the first bad step in the recorded rows of the chunk.
        rows = slice(start, end)
        bad = insane(traj.qacc[rows]) | insane(traj.ctrl[rows])
        if not bad.any() and failed_at is not None:
            self._fail(step=failed_at, qacc=d.qacc, qpos=d.qpos, qvel=d.qvel)
        k = start + int(np.argmax(bad)) if bad.any() else end - 1
        self._fail(step=k, qacc=traj.qacc[k], qpos=traj.q[k], qvel=traj.qdot[k])

    def _fail(self, *, step: int, qacc: np.ndarray, qpos: np.ndarray,
              qvel: np.ndarray) -> NoReturn:
        m, d = self.model, self.data
        warning = warning_names(self._warnings)
        joint = diverged_joint(m, self._warnings, d.warning.lastinfo, qacc)
        what = self.last_warning if warning and self.last_warning else "non-finite state"
        raise SimulationError(what, step=step, time=step * m.opt.timestep, joint=joint,
                              warning=warning)
