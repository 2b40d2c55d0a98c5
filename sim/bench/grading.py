"""Benchmark figures of ``testbed grade`` (sim.bench.suite prints them).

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
import yaml

import controllers.stop_to_rest
from sim import resources, runner
from sim.bench.timing import Figure, interleaved
from sim.grading import grade as g
from sim.grading import variants
from sim.grading.remote import LawProcess, Limits
from sim.scenario import load

SCENARIOS = resources.scenarios()

# A law that costs nothing: its round trip is the hand-off, the state copies and the
# law process's own mj_forward.
_CONSTANT = """
    class Law:
        def __init__(self, model, setup):
            self.command = [0.0] * model.nu

        def reset(self, model, data):
            pass

        def __call__(self, model, data):
            return self.command
"""


def round_trip(scenario_file: Path, *, n_calls: int, rounds: int) -> dict[str, float]:
    """[us] per call of a constant law: apart (RemoteLaw), in-process, and mj_forward."""
    prepared = runner.prepare(load(scenario_file))
    m = prepared.robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = prepared.experiment.q0
    mujoco.mj_forward(m, d)
    setup = prepared.experiment.setup
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "constant.py"
        path.write_text(textwrap.dedent(_CONSTANT))
        namespace: dict[str, Any] = {}
        exec(compile(path.read_text(), str(path), "exec"), namespace)  # noqa: S102 (the bench's own law)
        here = namespace["Law"](m, setup)
        with LawProcess(f"{path}:Law") as process:
            apart = process.factory(m, setup)
            apart.reset(m, d)

            def calls(law: Any) -> Any:
                def go() -> None:
                    for _ in range(n_calls):
                        law(m, d)
                return go

            def forwards() -> None:
                for _ in range(n_calls):
                    mujoco.mj_forward(m, d)

            t = interleaved({"apart": calls(apart), "here": calls(here), "forward": forwards},
                            rounds)
    return {k: v / n_calls * 1e6 for k, v in t.items()}


def grade_ratio(scenario_file: Path, law: str, *, n: int, rounds: int) -> dict[str, float]:
    """[s] the runs of a grade (the scenario and ``n`` variants), apart and in-process.

    ``law``: a FILE.py law (a module law would run trusted, outside the sandbox).
    Apart: one law process in its sandbox, started once (its start is timed too, as
    ``start``).
    """
    scenario = load(scenario_file)
    data = yaml.safe_load(Path(scenario_file).read_text(encoding="utf-8"))
    drawn = variants.draw(data, scenario, n=n, seed=0)

    def here() -> None:
        for s in drawn.scenarios:
            runner.run(s, law=law)

    def apart() -> None:
        t0 = time.perf_counter()
        with LawProcess(law) as process:
            timings["start"] = time.perf_counter() - t0
            for s in drawn.scenarios:
                runner.run(s, law=process.factory)

    timings: dict[str, float] = {}
    t = interleaved({"here": here, "apart": apart}, rounds)
    return {**t, **timings}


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

    The round trip to the law process (in its sandbox) of a constant law; a grade's runs
    with the law apart against the same runs in-process (target: at most 1.5x), both with
    FILE.py laws (a module law runs trusted); 300 submissions of ex3 x 20 hidden variants,
    measured on 10 (2 with --quick) and scaled (goal: 20 min).
    """
    calls = 2000 if quick else 20000
    rt = round_trip(SCENARIOS / "ex3.yaml", n_calls=calls, rounds=5)
    figures = [Figure("grade_round_trip_us", rt["apart"], 5.0, "us",
                      detail=f"a constant law's call apart (state out, its mj_forward "
                             f"{rt['forward']:.2f} us, command back) vs {rt['here']:.2f} us "
                             "in-process")]
    # The exam's law of ex2 (controllers.stop_to_rest), graded as a student's file.
    correct = resources.submissions() / "correct.py"
    with tempfile.TemporaryDirectory() as tmp:
        stop = Path(tmp) / "stop_to_rest.py"  # the law's own file: numpy and MuJoCo only
        stop.write_text(Path(controllers.stop_to_rest.__file__).read_text())
        for name, law, n in (("ex3", f"{correct}:Law", 2),
                             ("ex2_planar3r", f"{stop}:StopToRest", 1)):
            t = grade_ratio(SCENARIOS / f"{name}.yaml", law, n=n if quick else 4 * n,
                                    rounds=1 if quick else 3)
            figures.append(Figure(f"grade_time_ratio_{name}", t["apart"] / t["here"], 1.5, "x",
                                  detail=f"{t['apart']:.2f} s apart (law process start "
                                         f"{t['start']:.2f} s) vs {t['here']:.2f} s in-process"))
    k, jobs = (2 if quick else 10), cores()
    c = class_minutes(SCENARIOS / "ex3.yaml", correct, submissions=k, n=20, jobs=jobs)
    figures.append(Figure("grade_class_minutes_ex3", c["minutes"], 20.0, "min",
                          detail=f"300 x (1 + 20 variants) of ex3, from {k} graded in "
                                 f"{c['seconds']:.1f} s with --jobs {jobs} "
                                 f"({c['per_submission']:.1f} s each, lowest score "
                                 f"{c['min_score']:g})"))
    return figures
