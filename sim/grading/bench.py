"""Benchmark figures of ``testbed grade`` (sim.bench prints them).

The per-step round trip to the law process, a grade's runs with the law apart (in its
sandbox, the default) against the same runs in-process, and a class's grading time.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml

from sim import runner
from sim.grading import grade as g
from sim.grading import variants
from sim.grading import worker as w
from sim.grading.remote import LawProcess, Limits
from sim.scenario import load

# A law that costs nothing: its round trip is the hand-off, the state copies and the
# law process's own mj_step1.
_CONSTANT = """
    class Law:
        def __init__(self, model, setup):
            self.command = [0.0] * model.nu

        def reset(self, model, data):
            pass

        def __call__(self, model, data):
            return self.command
"""


def round_trip(scenario_file: Path, *, n_calls: int, rounds: int, variants: int = 20
               ) -> dict[str, float]:
    """[us] per call of a constant law: apart, alone and in lockstep; in-process; mj_step1.

    ``apart``: one variant, one round trip per call (RemoteLaw alone). ``lockstep``: per
    variant-step of ``variants`` variants in one law process, one round trip for all of
    them per step (LawProcess.exchange); of that, ``forward`` is the worker's mj_step1
    of each variant (measured here). ``here``: the law called in-process.
    """
    from sim.bench import interleaved

    prepared = runner.prepare(load(scenario_file))
    m = prepared.robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = prepared.experiment.q0
    mujoco.mj_forward(m, d)
    setup = prepared.experiment.setup
    datas = [d] * variants
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "constant.py"
        path.write_text(textwrap.dedent(_CONSTANT))
        namespace: dict[str, Any] = {}
        exec(compile(path.read_text(), str(path), "exec"), namespace)  # noqa: S102 (the bench's own law)
        here = namespace["Law"](m, setup)
        with LawProcess(f"{path}:Law") as alone, LawProcess(f"{path}:Law") as many:
            apart = alone.factory(m, setup)
            apart.reset(m, d)
            laws = [many.build(k, m, setup, clear=k == 0) for k in range(variants)]
            many.begin(variants)
            many.exchange(laws, datas)  # the resets
            for law in laws:
                law.reset(m, d)
            lockstep_calls = max(1, n_calls // variants)

            def calls(law: Any) -> Any:
                def go() -> None:
                    for _ in range(n_calls):
                        law(m, d)
                return go

            def rounds_of_all() -> None:
                exchange = many.exchange
                for _ in range(lockstep_calls):
                    exchange(laws, datas)
                for law in laws:  # the answers of the last round, taken
                    law(m, d)

            def forwards() -> None:
                for _ in range(n_calls):
                    mujoco.mj_step1(m, d)

            t = interleaved({"apart": calls(apart), "here": calls(here), "forward": forwards,
                             "lockstep": rounds_of_all}, rounds)
    per = {k: v / n_calls * 1e6 for k, v in t.items()}
    per["lockstep"] = t["lockstep"] / (lockstep_calls * variants) * 1e6
    return per


def grade_ratio(scenario_file: Path, law: str, *, n: int, rounds: int) -> dict[str, float]:
    """[s] the runs of a grade (the scenario and ``n`` variants), apart and in-process.

    ``law``: a FILE.py law (a module law would run trusted, outside the sandbox).
    Apart: as ``testbed grade`` runs them, in lockstep in one law process in its sandbox,
    started once (its start is timed too, as ``start``). What the time per variant is
    made of: ``law`` [s], the law's own calls in-process (so ``here - law`` is the
    judge's stepping, recording and checks), and ``forward`` [s], the state's copies
    (mj_getState, mj_setState) and the worker's mj_step1 before every call;
    ``apart - here - forward`` is the rest of the hand-off (the slots' status and
    commands, the rounds' bookkeeping, the two processes waking each other) and the
    law's calls running slower in another process than in-process.
    """
    from sim.bench import interleaved

    scenario = load(scenario_file)
    data = yaml.safe_load(Path(scenario_file).read_text(encoding="utf-8"))
    drawn = variants.draw(data, scenario, n=n, seed=0)
    group = list(zip(range(len(drawn.data)), drawn.scenarios, drawn.data, strict=True))

    def here() -> None:
        for s in drawn.scenarios:
            runner.run(s, law=law, diagnosis=False)

    def apart() -> None:
        t0 = time.perf_counter()
        with LawProcess(law) as process:
            timings["start"] = time.perf_counter() - t0
            g.run_lockstep(process, group)

    timings: dict[str, float] = {}
    t = interleaved({"here": here, "apart": apart}, rounds)
    law_time, forward_time, calls = _law_and_forward(drawn.scenarios, law)
    return {**t, **timings, "law": law_time, "forward": forward_time, "calls": calls}


def _law_and_forward(scenarios: list[Any], law: str) -> tuple[float, float, int]:
    """[s] the law's calls in-process over these runs, [s] the state's work per call, calls.

    The state's work: the judge's mj_getState, the worker's mj_setState into its own
    MjData, and its mj_step1.
    """
    from sim.law import load_class

    cls = load_class(law, base=Path.cwd())
    spent = [0.0, 0.0]
    calls = [0]

    class Timed:
        def __init__(self, model: mujoco.MjModel, setup: dict[str, Any]):
            self.law = cls(model, setup)
            self.scratch = mujoco.MjData(model)
            self.state = np.zeros(mujoco.mj_stateSize(model, w.STATE))

        def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
            self.law.reset(model, data)

        def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Any:
            t0 = time.perf_counter()
            command = self.law(model, data)
            t1 = time.perf_counter()
            scratch = self.scratch  # what the judge and the worker do for each call
            mujoco.mj_getState(model, data, self.state, w.STATE)
            mujoco.mj_setState(model, scratch, self.state, w.STATE)
            mujoco.mj_step1(model, scratch)
            spent[0] += t1 - t0
            spent[1] += time.perf_counter() - t1
            calls[0] += 1
            return command

    for s in scenarios:
        runner.run(s, law=Timed, diagnosis=False)
    return spent[0], spent[1], calls[0]


def class_minutes(scenario_file: Path, law_file: Path, *, submissions: int, n: int,
                  jobs: int, class_size: int = 300) -> dict[str, float]:
    """[min] grading ``class_size`` copies of ``law_file`` (``n`` hidden variants each).

    Measured on ``submissions`` copies graded as ``testbed grade FOLDER --jobs JOBS``
    grades them (a judge process and a sandboxed law process each), then scaled.
    """
    with tempfile.TemporaryDirectory() as tmp:
        laws = []
        for k in range(submissions):
            path = Path(tmp) / f"student{k:03d}.py"
            shutil.copy(law_file, path)
            laws.append(f"{path}:Law")
        t0 = time.perf_counter()
        rows = g.grade_many(laws, scenario_file, n=n, seed=0, limits=Limits(), jobs=jobs)
        seconds = time.perf_counter() - t0
    scores = [r["grade"].score if "grade" in r else 0.0 for r in rows]
    return {"minutes": seconds / submissions * class_size / 60.0, "seconds": seconds,
            "per_submission": seconds / submissions, "min_score": min(scores)}


def cores() -> int:
    """Cores this process may use (the grade's ``--jobs`` default)."""
    return max(1, len(os.sched_getaffinity(0)))
