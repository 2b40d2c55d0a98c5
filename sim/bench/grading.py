"""Benchmark figures of ``testbed grade`` (sim.bench.suite prints them).

The per-step round trip to the law process, a grade's runs with the law apart (in its
sandbox, the default) against the same runs in-process, and a class's grading time.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml

import controllers.stop_to_rest
from sim import resources, runner
from sim.bench.timing import Figure, interleaved, interleaved_rounds, per_round
from sim.grading import grade as g
from sim.grading import variants
from sim.grading import worker as w
from sim.grading.remote import Lane, LawProcess, Limits
from sim.law_loading import load_class
from sim.scenario import load

SCENARIOS = resources.scenarios()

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

    ``apart``: one variant, one round trip per call (RemoteLaw alone). ``batched``: per
    variant-step of ``variants`` variants in one law process, one round trip for all of
    them per step as the batched judge makes it (``LawProcess.answer_rows``: the states of
    a batch's rows in, the commands out); ``lockstep``: the same through one Lane's post
    and collect (the per-variant judge's round trip). Of either, ``forward`` is the
    worker's mj_step1 of each variant (measured here). ``here``: the law called in-process.
    """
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
            lane = Lane(many, 0, laws, datas)  # one lane: each round trip waits for its answer
            many.post(lane)  # the resets
            many.collect(lane)
            for law in laws:
                law.reset(m, d)
            lockstep_calls = max(1, n_calls // variants)

            def calls(law: Any) -> Any:
                def go() -> None:
                    for _ in range(n_calls):
                        law(m, d)
                return go

            def rounds_of_all() -> None:
                post, collect = many.post, many.collect
                for _ in range(lockstep_calls):
                    post(lane)
                    collect(lane)
                for law in laws:  # the answers of the last round, taken
                    law(m, d)

            nq, nv, na = m.nq, m.nv, m.na
            states = (np.full(variants, d.time), np.tile(d.qpos, (variants, 1)),
                      np.tile(d.qvel, (variants, 1)), np.zeros((variants, na)))
            assert states[1].shape == (variants, nq) and states[2].shape == (variants, nv)
            rows = slice(laws[0].slot, laws[-1].slot + 1)

            def batched_rounds() -> None:
                answer = many.answer_rows
                for _ in range(lockstep_calls):
                    _, failures = answer(laws, rows, w.STEP, *states)
                    if failures:
                        raise AssertionError(f"the constant law failed: {failures}")

            def forwards() -> None:
                for _ in range(n_calls):
                    mujoco.mj_step1(m, d)

            t = interleaved({"apart": calls(apart), "here": calls(here), "forward": forwards,
                             "lockstep": rounds_of_all, "batched": batched_rounds}, rounds)
    per = {k: v / n_calls * 1e6 for k, v in t.items()}
    for k in ("lockstep", "batched"):
        per[k] = t[k] / (lockstep_calls * variants) * 1e6
    return per


def grade_ratio(scenario_file: Path, law: str, *, n: int, rounds: int) -> dict[str, Any]:
    """[s] the runs of a grade (the scenario and ``n`` variants), apart and in-process.

    ``ratio``: the median over ``rounds`` interleaved rounds of the round's apart /
    in-process (``per_round``: each round's); ``here`` and ``apart`` are the medians.

    ``law``: a FILE.py law (a module law would run trusted, outside the sandbox).
    Apart: as ``testbed grade`` runs one submission (``run_variants`` with its default
    lanes: two batches, the judge stepping one while the law answers the other's
    request; exercise 1, in lockstep, the same with per-variant loops), the laws in one
    law process in its sandbox, started once (its start is timed too, as ``start``).
    What the time per variant is made of: ``law`` [s], the law's own calls in-process
    (so ``here - law`` is the judge's stepping, recording and checks), and ``forward`` [s], the state's copies
    (mj_getState, mj_setState) and the worker's mj_step1 before every call;
    ``apart - here - forward`` is the rest of the hand-off (the slots' status and
    commands, the rounds' bookkeeping, the two processes waking each other) and the
    law's calls running slower in another process than in-process, less what the two
    lanes overlap. On the batched path, ``rounds`` [s] is the judge's wall time in the
    round trips (``LawProcess.post_rows``: states out; ``collect_rows``: the wait for
    the law process's answer, commands back) and ``judged`` [s] its own work of the same
    run (``apart_wall - start - rounds``: building, stepping the batches, recording,
    the checks). The CPU time [s] of
    each side (``judge_cpu``, ``law_cpu``, against ``here_cpu``) tells the work from the
    waiting on a loaded machine.
    """
    scenario = load(scenario_file)
    data = yaml.safe_load(Path(scenario_file).read_text(encoding="utf-8"))
    drawn = variants.draw(data, scenario, n=n, seed=0)
    group = list(zip(range(len(drawn.data)), drawn.scenarios, drawn.data, strict=True))

    def here() -> None:
        c0 = time.process_time()
        for s in drawn.scenarios:
            runner.run(s, law=law, diagnosis=False)
        timings["here_cpu"] = time.process_time() - c0

    def apart() -> None:
        t0 = time.perf_counter()
        with LawProcess(law) as process:
            timings["start"] = time.perf_counter() - t0
            inside = [0.0]

            def timed(call: Any) -> Any:  # the batched judge's round trips, timed
                def go(*args: Any) -> Any:
                    r0 = time.perf_counter()
                    try:
                        return call(*args)
                    finally:
                        inside[0] += time.perf_counter() - r0
                return go

            process.post_rows = timed(process.post_rows)  # type: ignore[method-assign]
            process.collect_rows = timed(process.collect_rows)  # type: ignore[method-assign]
            c0, l0 = time.process_time(), process.cpu_time()
            g.run_variants(process, group)
            timings["judge_cpu"] = time.process_time() - c0
            timings["law_cpu"] = process.cpu_time() - l0
        timings["apart_wall"] = time.perf_counter() - t0
        timings["rounds"] = inside[0]
        timings["judged"] = timings["apart_wall"] - timings["start"] - inside[0]

    timings: dict[str, float] = {}
    times = interleaved_rounds({"here": here, "apart": apart}, rounds)
    t = {k: statistics.median(v) for k, v in times.items()}
    # Round by round (the two a few seconds apart share the machine's spell).
    ratios = per_round(times, lambda here, apart: apart / here, "here", "apart")
    law_time, forward_time, calls = _law_and_forward(drawn.scenarios, law)
    return {**t, **timings, "ratio": statistics.median(ratios), "per_round": ratios, "law": law_time,
            "forward": forward_time, "calls": calls}


def _law_and_forward(scenarios: list[Any], law: str) -> tuple[float, float, int]:
    """[s] the law's calls in-process over these runs, [s] the state's work per call, calls.

    The state's work: the judge's mj_getState, the worker's mj_setState into its own
    MjData, and its mj_step1.
    """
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


def grading_figures(*, quick: bool) -> list[Figure]:
    """Figures of ``testbed grade``: the per-step round trip, a grade's time, a class's.

    The round trip to the law process (in its sandbox) of a constant law, per
    variant-step of 20 variants in lockstep; a grade's runs (the scenario and 20 hidden
    variants, in lockstep) with the law apart against the same runs in-process (target:
    at most 1.5x), both with FILE.py laws (a module law runs trusted), and what a
    variant-step apart is made of; 300 submissions of ex3 x 20 hidden variants, measured
    on 10 (2 with --quick) and scaled (goal: 20 min).
    """
    calls = 2000 if quick else 20000
    rt = round_trip(SCENARIOS / "ex3.yaml", n_calls=calls, rounds=5, variants=20)
    figures = [Figure("grade_round_trip_us", rt["batched"], 5.0, "us",
                      detail=f"per variant-step of a constant law, 20 variants of one batch "
                             f"in one round trip (their states out, the worker's mj_step1 "
                             f"{rt['forward']:.2f} us each, commands back); through the "
                             f"per-variant lanes {rt['lockstep']:.1f} us; one variant alone "
                             f"{rt['apart']:.1f} us per call; {rt['here']:.2f} us in-process")]
    # The exam's law of ex2 (controllers.stop_to_rest), graded as a student's file.
    correct = resources.submissions() / "correct.py"
    with tempfile.TemporaryDirectory() as tmp:
        stop = Path(tmp) / "stop_to_rest.py"  # the law's own file: numpy and MuJoCo only
        stop.write_text(Path(controllers.stop_to_rest.__file__).read_text())
        for file, law in (("ex3.yaml", f"{correct}:Law"),
                          ("ex2_planar3r.yaml", f"{stop}:StopToRest")):
            # A grade's runs: the scenario and 20 hidden variants (grade's default).
            name = Path(file).stem  # the figure is named for its scenario file
            t = grade_ratio(SCENARIOS / file, law, n=20, rounds=3 if quick else 5)
            per = 1e6 / t["calls"]  # [us] per variant-step
            if t["rounds"] > 0:  # the batched judge: the parts measured in the run
                parts = (f"judge {t['judged'] * per:.1f} (building, the batches' stepping, "
                         f"recording, checks) + its wait in the round trips "
                         f"{t['rounds'] * per:.1f} (the law process's side, in-process: "
                         f"law {t['law'] * per:.1f}, the worker's state set and mj_step1 "
                         f"{t['forward'] * per:.1f}; what the two batches overlap is "
                         f"not waited for)")
            else:
                parts = (f"judge {(t['here'] - t['law']) * per:.1f} + law "
                         f"{t['law'] * per:.1f} + state copies and the worker's mj_step1 "
                         f"{t['forward'] * per:.1f} + hand-off "
                         f"{(t['apart'] - t['here'] - t['forward']) * per:.1f}")
            figures.append(Figure(
                f"grade_time_ratio_{name}", t["ratio"], 1.5, "x",
                detail=f"median over {len(t['per_round'])} rounds of the round's ratio ("
                       + ", ".join(f"{r:.2f}" for r in t["per_round"])
                       + f"); medians {t['apart']:.2f} s apart (law process start {t['start']:.2f} s) vs "
                       f"{t['here']:.2f} s in-process; per variant-step "
                       f"{t['apart'] * per:.1f} us apart, of the last run's "
                       f"{t['apart_wall'] * per:.1f}: start {t['start'] * per:.1f} + {parts}; "
                       f"CPU per variant-step: judge {t['judge_cpu'] * per:.1f} + law process "
                       f"{t['law_cpu'] * per:.1f} apart vs {t['here_cpu'] * per:.1f} "
                       f"in-process"))
    k, jobs = (2 if quick else 10), cores()
    c = class_minutes(SCENARIOS / "ex3.yaml", correct, submissions=k, n=20, jobs=jobs)
    figures.append(Figure("grade_class_minutes_ex3", c["minutes"], 20.0, "min",
                          detail=f"300 x (1 + 20 variants) of ex3, from {k} graded in "
                                 f"{c['seconds']:.1f} s with --jobs {jobs} "
                                 f"({c['per_submission']:.1f} s each, lowest score "
                                 f"{c['min_score']:g})"))
    return figures
