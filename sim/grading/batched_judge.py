"""A submission's variants judged on one mujoco.batch, the commands from its law process.

``run_batched(process, variants)`` gives the Variant records of sim.grading.grade's
``run_lockstep`` (the same checks, reasons and verdicts), but the judge does not step
each variant in its own sim.runner.stepwise loop: every variant is a row of one
persistent ``mujoco.batch.Batch`` (sim.batched.commanded), recorded as the loop
records it, and each control step makes one round trip to the law process for all the
running variants of the batch (``LawProcess.post_rows`` and ``collect_rows``: their
states written into the shared memory in one pass, their commands read in one copy).
A grade alone (``lanes=2``) steps two batches, one per lane of the law process, the
judge stepping one while the law process answers the other's request. A variant whose law raises,
answers a bad command or diverges fails alone with the loop's reason; a law process
that fails fails every variant it held.

Only where every variant's exercise has a batched form that takes commands
(sim.batched.commanded.takes_commands: a torque law, no joint ranges for exercise 3):
``batchable``. Elsewhere (a plug-in exercise, exercise 1's velocity loop) the grade
keeps ``run_lockstep``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from sim import runner
from sim.batched import commanded
from sim.errors import SimulationError
from sim.grading import worker as w
from sim.grading.remote import LawProcess, RemoteLaw, lane_parts
from sim.law import LawError
from sim.law_failures import law_raised
from sim.loop import Trajectory

if TYPE_CHECKING:
    from mujoco.batch import Batch

# A variant to judge: its index, its scenario, its mapping.
Item = tuple[int, Any, dict[str, Any]]


def batchable(variants: Sequence[Item]) -> bool:
    """Every variant's exercise has a batched form taking commands, and it takes the variant."""
    return bool(variants) and all(commanded.takes_commands(s) for _, s, _ in variants)


class Exchange:
    """The command source of a commanded batch: the law process, one round trip per step.

    Episode e of the batch is ``laws[e]`` (its RemoteLaw, in a slot of ``process``); its
    requests go on lane ``lane`` of the process (two Exchanges in flight at once each
    have a lane of their own, and slots apart).
    """

    def __init__(self, process: LawProcess, laws: Sequence[RemoteLaw], *, lane: int = 0):
        if any(b.slot <= a.slot for a, b in zip(laws, laws[1:], strict=False)):
            raise ValueError("expected the laws in slot order")
        if len({law.generation for law in laws}) > 1:
            raise ValueError("expected the laws of one law process")
        if not 0 <= lane < w.LANES:
            raise ValueError(f"expected a lane of 0 to {w.LANES - 1}, got {lane}")
        self.process = process
        self.laws = list(laws)
        self.lane = lane
        self._views: tuple[np.ndarray, ...] = ()
        self._bound: Any = None
        self._asked: tuple[Any, ...] = ()  # the running episodes last asked, their laws, slots
        self._posted: tuple[Any, ...] = ()  # the request in flight: running, laws, slots,
        # kind, its number

    def _state(self, batch: Batch) -> tuple[np.ndarray, ...]:
        if batch is not self._bound:
            self._bound = batch
            self._views = tuple(batch.bind(f) for f in ("time", "qpos", "qvel", "act"))
        return self._views

    def _slots(self, running: np.ndarray) -> tuple[list[RemoteLaw], np.ndarray | slice]:
        """The laws of the running episodes and their slots (a slice when consecutive)."""
        if not self._asked or not np.array_equal(self._asked[0], running):
            laws = [self.laws[e] for e in running.tolist()]
            slots = np.array([law.slot for law in laws], dtype=np.int64)
            consecutive = bool(len(slots)) and slots[-1] - slots[0] + 1 == len(slots)
            self._asked = (running.copy(), laws,
                           slice(int(slots[0]), int(slots[-1]) + 1) if consecutive else slots)
        return self._asked[1], self._asked[2]

    def post(self, batch: Batch, running: np.ndarray, reset: bool) -> None:
        """Send the request of the running episodes at their state (or their reset)."""
        time, qpos, qvel, act = self._state(batch)
        laws, slots = self._slots(running)
        kind = w.RESET if reset else w.STEP
        if len(running) == len(self.laws):
            seq = self.process.post_rows(self.lane, laws, slots, kind, time, qpos, qvel, act)
        else:
            seq = self.process.post_rows(self.lane, laws, slots, kind, time[running],
                                         qpos[running], qvel[running], act[running])
        self._posted = (self._asked[0], laws, slots, kind, seq)  # _slots' own copy of running

    def collect(self) -> tuple[np.ndarray, dict[int, LawError]]:
        """The answer of the request in flight: commands by episode, failures by episode."""
        running, laws, slots, kind, seq = self._posted
        got, failures = self.process.collect_rows(self.lane, laws, slots, kind, seq)
        if len(running) == len(self.laws):
            commands = got
        else:
            commands = np.zeros((len(self.laws), got.shape[1]))
            commands[running] = got
        # A law's failure as sim.actuation.Torque words it (law_raised), by episode.
        out = {int(running[i]): law_raised(exc, laws[i]) for i, exc in failures.items()}
        return commands, out


def run_batched(process: LawProcess, variants: Sequence[Item], *, nthread: int = 1,
                lanes: int = 1) -> list[runner.Result | SimulationError]:
    """Run ``variants`` (``batchable``) on batches, each law in a slot of ``process``.

    ``lanes``: 1, every group of variants on one batch, one round trip per control step
    (the least CPU: every core is busy grading another submission); 2 (a core is free),
    each group split in two batches on the process's two lanes, the judge stepping one
    while the law process answers the other (``commanded.run_together``).

    Returns, in the order of ``variants``, each one's checked Result (it went to its end)
    or the SimulationError it failed with (sim.law.LawError: its law failed, in its
    __init__ too), as ``sim.runner.stepwise`` ends or raises for it.
    """
    if len(variants) > w.MAX_SLOTS:
        return [v for k in range(0, len(variants), w.MAX_SLOTS)
                for v in run_batched(process, variants[k:k + w.MAX_SLOTS], nthread=nthread,
                                     lanes=lanes)]
    prepared: dict[int, runner.Prepared] = {}
    out: dict[int, runner.Result | SimulationError] = {}
    for k, (_, scenario, _) in enumerate(variants):
        try:
            prepared[k] = runner.prepare(scenario, law=process.slot_factory(k))
        except SimulationError as exc:  # its law's __init__ raised, or the process failed
            out[k] = exc
    process.begin(len(variants))
    order = sorted(prepared)
    for members in commanded.groups([prepared[k].experiment for k in order]):
        parts = lane_parts([order[i] for i in members], lanes)
        sources = []
        for lane, part in enumerate(parts):
            experiments = [prepared[k].experiment for k in part]
            laws = [e.controller.law for e in experiments]
            sources.append((experiments, Exchange(process, laws, lane=lane)))
        for part, ends in zip(parts, commanded.run_together(sources, nthread=nthread),
                              strict=True):
            for k, end in zip(part, ends, strict=True):
                out[k] = (runner.judged(prepared[k], end, diagnosis=False)
                          if isinstance(end, Trajectory) else end)
    return [out[k] for k in range(len(variants))]
