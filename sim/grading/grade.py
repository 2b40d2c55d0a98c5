"""``testbed grade``: a law scored on its scenario and on hidden variants, run apart.

For each variant (index 0 the scenario itself, then the hidden ones of
sim.grading.variants) the judge runs ``sim.runner.run(variant, law=process.factory)``:
the law answers each control step from its own process (sim.grading.remote), and the
exercise's own checks judge the recorded run. A variant passes when the run went to its
end and every check passed; one that failed without checks (a time-out, a crash, a
limit) says why in ``reason``.

The score is passed variants / variants; each check has its pass rate over all variants
(a variant without checks counts as failing each). For each failing check the worst
variant (largest error over tolerance, else the first that failed it) is written as a
scenario file that reruns it: ``testbed run FILE --law LAW``.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sim import runner
from sim.errors import ScenarioError, SimulationError
from sim.grading import variants as hidden
from sim.grading.remote import LawProcess, Limits, LoadError, bwrap_usable
from sim.law import LawError
from sim.scenario import load

COMPLETED = "completed"  # the pseudo-check: the run went to its end within the limits


@dataclass
class Variant:
    """One graded run.

    Attributes:
        index: 0 for the scenario itself, then the hidden variants.
        passed: the run ended and every check passed.
        checks: the exercise's checks (name -> (passed, badness)), empty without a run.
        reason: why it failed without checks (None when it has them).
        data: the variant's scenario mapping.
        kinds: the checks' kinds (name -> "requirement", "design", "model", "answer").
    """

    index: int
    passed: bool
    checks: dict[str, tuple[bool, float]]
    reason: str | None
    data: dict[str, Any]
    kinds: dict[str, str] = field(default_factory=dict)

    @property
    def failed_checks(self) -> list[str]:
        """Names of the checks that failed."""
        return [k for k, (ok, _) in self.checks.items() if not ok]


@dataclass
class Grade:
    """A law's grade on a scenario.

    Attributes:
        law: the law's spec.
        scenario: the scenario file.
        n: hidden variants.
        seed: their seed.
        variants: the runs, the scenario's first.
        rejected: infeasible draws (drawn again).
        wall_time: [s] of the whole grade.
        output: what the law printed (capped).
        worst: check -> the scenario file written for its worst variant.
    """

    law: str
    scenario: str
    n: int
    seed: int
    variants: list[Variant]
    rejected: int = 0
    wall_time: float = 0.0
    output: str = ""
    worst: dict[str, str] = field(default_factory=dict)

    @property
    def check_names(self) -> list[str]:
        """The checks, in the exercise's order, after the ``completed`` pseudo-check."""
        names: dict[str, None] = {COMPLETED: None}
        for v in self.variants:
            names.update(dict.fromkeys(v.checks))
        return list(names)

    def pass_rate(self, name: str) -> float:
        """Share of the variants that passed check ``name`` (0 for one without it)."""
        if name == COMPLETED:
            good = sum(v.reason is None for v in self.variants)
        else:
            good = sum(v.checks.get(name, (False, 0.0))[0] for v in self.variants)
        return good / len(self.variants)

    @property
    def score(self) -> float:
        """Passed variants / variants, in [0, 1]."""
        return sum(v.passed for v in self.variants) / len(self.variants)

    def as_dict(self) -> dict[str, Any]:
        """The object of ``testbed grade --json``."""
        return {
            "law": self.law, "scenario": self.scenario, "n": self.n, "seed": self.seed,
            "score": self.score,
            "checks": [{"name": c, "pass_rate": self.pass_rate(c)} for c in self.check_names],
            "variants": [{"index": v.index, "passed": v.passed, "failed_checks": v.failed_checks,
                          "reason": v.reason, "data": v.data} for v in self.variants],
        }


def _badness(check: Any) -> float:
    """How far a check failed: error over tolerance (the error itself for a bound)."""
    err = check.error if math.isfinite(check.error) else math.inf
    return err / check.tol if check.tol > 0 else err


def _reason(exc: SimulationError) -> str:
    """One line: what failed, and at which step."""
    where = f"at step {exc.step} (t = {exc.time:.6g} s)"
    if isinstance(exc, LawError):
        text = f"{exc.detail} {where}, {exc.where}"
        if exc.returned:
            text += f"; it returned {exc.returned}"
        return text
    return f"the simulation failed {where}: {str(exc).split(': ', 1)[-1]}"


def run_variant(process: LawProcess, index: int, scenario: Any, data: dict[str, Any]) -> Variant:
    """Run one variant with the law in ``process`` and judge it."""
    try:
        result = runner.run(scenario, law=process.factory)
    except SimulationError as exc:
        return Variant(index, False, {}, _reason(exc), data)
    if process.output_full():  # a law that caught its failed writes and went on
        process.close()
        return Variant(index, False, {}, f"its output passed {process.limits.output} bytes "
                       "(stdout, stderr)", data)
    checks = {c.name: (bool(c.passed), _badness(c)) for c in result.checks}
    reason = None if result.failure is None else str(result.failure.get("message"))
    return Variant(index, result.passed, checks, reason, data,
                   kinds={c.name: c.kind for c in result.checks})


def grade(law: str, scenario_file: str | Path, *, n: int = 20, seed: int = 0,
          limits: Limits | None = None, isolate: bool = False) -> Grade:
    """Grade ``law`` on the scenario and ``n`` hidden variants.

    Raises:
        ScenarioError: bad scenario, bad draws, ``--isolate`` without a usable bwrap, or
            a law that cannot be loaded (LoadError).
    """
    t0 = time.perf_counter()
    path = Path(scenario_file)
    scenario = load(path)
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if isolate:
        why = bwrap_usable()
        if why is not None:
            raise ScenarioError(f"--isolate: {why}", key="--isolate")
    with LawProcess(law, limits=limits or Limits(), isolate=isolate) as process:
        drawn = hidden.draw(data, scenario, n=n, seed=seed)
        runs = [run_variant(process, k, s, d)
                for k, (s, d) in enumerate(zip(drawn.scenarios, drawn.data, strict=True))]
        process.close()
        output = process.output()
    return Grade(law=law, scenario=str(path), n=n, seed=seed, variants=runs,
                 rejected=drawn.rejected, wall_time=time.perf_counter() - t0, output=output)


# --- many laws -----------------------------------------------------------------------


def submissions(folder: Path, cls: str) -> list[str]:
    """The law specs of a folder: ``FILE.py:cls`` for each ``*.py`` (hidden files out)."""
    return [f"{p}:{cls}" for p in sorted(folder.glob("*.py")) if not p.name.startswith(".")]


def _grade_one(args: tuple[str, str, int, int, Limits, bool]) -> dict[str, Any]:
    law, scenario, n, seed, limits, isolate = args
    try:
        g = grade(law, scenario, n=n, seed=seed, limits=limits, isolate=isolate)
    except LoadError as exc:
        return {"law": law, "error": str(exc)}
    return {"law": law, "grade": g}


def grade_many(laws: list[str], scenario: str | Path, *, n: int, seed: int, limits: Limits,
               isolate: bool, jobs: int, backend: str = "local",
               address: str | None = None) -> list[dict[str, Any]]:
    """Grade each law, ``jobs`` at once: here in a process pool, or as Ray tasks.

    ``backend="ray"`` runs one task per law on the Ray cluster at ``address``, or on a
    local Ray of ``jobs`` CPUs (sim.sweep.backends); each task grades as a pool's
    process does (the judge there, the law in a process of its own).

    Returns per law ``{"law", "grade"}``, or ``{"law", "error"}`` for a law that cannot be
    loaded.

    Raises:
        ScenarioError: a bad scenario, or ray not installed for the ray backend.
    """
    load(scenario)  # a bad scenario is bad input, before any law runs
    work = [(law, str(scenario), n, seed, limits, isolate) for law in laws]
    if backend == "ray":
        from sim.sweep import backends

        ray = backends.ray_module()
        # A Ray worker may run in another folder: the files by absolute path.
        work = [(_absolute_law(law), str(Path(scenario).resolve()), n, seed, limits, isolate)
                for law in laws]
        started = backends.start_ray(address=address, workers=max(1, jobs))
        try:
            task = ray.remote(num_cpus=1)(_grade_one)
            done = ray.get([task.remote(w) for w in work])
        finally:
            if started:
                ray.shutdown()
        return [{**d, "law": law} for d, law in zip(done, laws, strict=True)]
    if jobs <= 1 or len(work) <= 1:
        return [_grade_one(w) for w in work]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_grade_one, work))


def _absolute_law(law: str) -> str:
    target, sep, cls = law.rpartition(":")
    return f"{Path(target).resolve()}:{cls}" if sep and target.endswith(".py") else law


def default_jobs() -> int:
    """Laws graded at once: one per core (a law and its judge take turns, one core)."""
    return max(1, len(os.sched_getaffinity(0)))
