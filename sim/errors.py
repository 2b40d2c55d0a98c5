"""The project's one exception family, and the exit status each member maps to."""

from __future__ import annotations

from typing import Any

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_SIMULATION_FAILED = 3
EXIT_INTERRUPTED = 130


class TestbedError(Exception):
    """Base of every error the testbed raises on purpose."""

    __test__ = False  # not a pytest test class, despite the name
    exit_code = EXIT_CHECK_FAILED

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickled whole whatever its __init__ requires (the keyword-only step, time,
        # where...), so that a worker process can send it back: the default, which calls
        # __init__ with the message alone, raised TypeError on unpickling, and a
        # multiprocessing pool whose result could not be unpickled waits for ever.
        return (_rebuilt, (type(self), self.args, self.__dict__))


def _rebuilt(cls: type[TestbedError], args: tuple[Any, ...],
             state: dict[str, Any]) -> TestbedError:
    """A pickled TestbedError made again: its message (args) and attributes, no __init__."""
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class ScenarioError(TestbedError):
    """Bad input: a file, its YAML, the schema, a parameter or an infeasible set-up.

    The message names the file and the key path, e.g.
    ``scenarios/ex3.yaml: params.B: expected 2 numbers, got 3``.
    """

    exit_code = EXIT_BAD_INPUT

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        parts = [p for p in (source, key) if p]
        # One line: MuJoCo's own messages span several.
        message = "; ".join(line.strip() for line in message.splitlines() if line.strip())
        self.message = message  # without the file and key
        super().__init__(": ".join([*parts, message]))


class SimulationError(TestbedError):
    """The physics went wrong during a run: a MuJoCo warning or a non-finite state.

    Attributes:
        step: the failing step (its state is the last sane one recorded).
        time: its time [s].
        joint: the joint MuJoCo or the largest acceleration points at.
        warning: names of the MuJoCo warnings raised, comma-separated.
        trajectory: the rows before the failing step (a sim.loop.Trajectory), set by
            the stepping loop; None where a run keeps no trajectory (the batched sweep).
        result: the failed run as a sim.runner.Result (no checks, ``failure`` set), set
            by the runner, so that the CLI can record and report what was run.
    """

    exit_code = EXIT_SIMULATION_FAILED

    def __init__(
        self,
        message: str,
        *,
        step: int,
        time: float,
        joint: str | None = None,
        warning: str | None = None,
    ):
        self.step = step
        self.time = time
        self.joint = joint
        self.warning = warning
        self.trajectory: Any = None
        self.result: Any = None
        where = f"step {step} (t = {time:.6g} s)"
        if joint:
            where += f", joint {joint}"
        if warning:
            where += f", MuJoCo warning {warning}"
        super().__init__(f"simulation failed at {where}: {message}")
