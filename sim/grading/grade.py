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

The scenario file, its plug-ins and the hidden variants are read, hashed and drawn once
(``prepare``), before any law runs; a law never makes the judge read a file again. In
folder mode (``grade_many``) each submission is judged in a process of its own, forked
from the one that prepared the scenario: whatever happens to it becomes that
submission's row (score 0 and the reason), and the others are graded as if it were
not there.
"""

from __future__ import annotations

import hashlib
import math
import multiprocessing
import os
import pickle
import shutil
import tempfile
import time
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, cast

import mujoco
import yaml

from sim import plugins, runner
from sim.errors import ScenarioError, SimulationError
from sim.grading import batched_judge
from sim.grading import variants as hidden
from sim.grading import worker as w
from sim.grading.remote import (
    SPIN_US,
    Lane,
    LawProcess,
    Limits,
    LoadError,
    RemoteLaw,
    SandboxError,
    ended,
    lane_parts,
)
from sim.law import LawError
from sim.scenario import Scenario, loads
from sim.sweep import backends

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
        isolation: how the law ran ("sandbox (...)" or "none (trusted ...)").
        scenario_sha256: the hash of the scenario file's text, read once.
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
    isolation: str = ""
    scenario_sha256: str = ""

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
            "score": self.score, "isolation": self.isolation,
            "scenario_sha256": self.scenario_sha256,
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


def run_variant(process: LawProcess, index: int, scenario: Scenario, data: dict[str, Any]) -> Variant:
    """Run one variant alone with the law in ``process`` and judge it."""
    return run_lockstep(process, [(index, scenario, data)])[0]


def run_lockstep(process: LawProcess, variants: Sequence[tuple[int, Any, dict[str, Any]]],
                 *, lanes: int = w.LANES) -> list[Variant]:
    """Run variants together, each law instance in a slot of ``process``, and judge each.

    Each variant is ``sim.runner.stepwise``. The variants are split into ``lanes`` lanes
    (sim.grading.remote.Lane, at most worker.LANES): the judge steps the variants of one
    lane to their next control step while the law process answers the other lane's
    request (one round trip per lane and control step), so that on two cores the judge
    and the law run at once. A variant whose law fails stops alone; a process that fails
    fails the variants it held, each with the reason. At most MAX_SLOTS variants at once:
    more run in groups, one after the other.
    """
    if len(variants) > w.MAX_SLOTS:
        return [v for k in range(0, len(variants), w.MAX_SLOTS)
                for v in run_lockstep(process, variants[k:k + w.MAX_SLOTS], lanes=lanes)]
    runs: dict[int, Generator[Any, None, runner.Result]] = {}
    sims: dict[int, Any] = {}
    laws: dict[int, RemoteLaw] = {}
    out: dict[int, Variant] = {}

    def built(k: int) -> Any:
        factory = process.slot_factory(k)

        def build(model: mujoco.MjModel, setup: dict[str, Any]) -> RemoteLaw:
            laws[k] = factory(model, setup)
            return laws[k]

        return build

    for k, (index, scenario, data) in enumerate(variants):
        # No diagnosis: a Variant keeps the checks alone (the worst variant's file reruns it).
        run = runner.stepwise(scenario, law=built(k), diagnosis=False)
        try:
            sims[k] = next(run)  # prepared, its law built in slot k: before its reset
            runs[k] = run
        except SimulationError as exc:
            out[k] = Variant(index, False, {}, _reason(exc), data)
    process.begin(len(variants))
    order = sorted(runs)
    groups = lane_parts(order, lanes)
    # MuJoCo's warning handler is process-wide: one handler for the run, which hands a
    # warning to the Simulation being stepped (as sim.loop.drive installs that one's).
    stepping: list[Any] = [lambda message: None]

    def on_warning(message: str) -> None:
        stepping[0](message)

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(on_warning)
    try:
        pipeline = [(Lane(process, i, [laws[k] for k in part], [sims[k].data for k in part]),
                     part) for i, part in enumerate(groups)]
        for lane, _ in pipeline:
            process.post(lane)
        while pipeline:
            for entry in list(pipeline):
                lane, part = entry
                process.collect(lane)
                for k in list(part):
                    stepping[0] = sims[k]._handler
                    try:
                        sims[k] = next(runs[k])
                        continue
                    except StopIteration as stop:
                        out[k] = _judged(variants[k][0], stop.value, variants[k][2])
                    except SimulationError as exc:
                        out[k] = Variant(variants[k][0], False, {}, _reason(exc), variants[k][2])
                    del runs[k]
                    part.remove(k)
                    lane.drop(laws[k])
                if part:
                    process.post(lane)
                else:
                    pipeline.remove(entry)
    finally:
        mujoco.set_mju_user_warning(previous)
        for run in runs.values():
            run.close()
    return _output_checked(process, [out[k] for k in range(len(variants))])


def run_variants(process: LawProcess, variants: Sequence[tuple[int, Any, dict[str, Any]]],
                 *, lanes: int = w.LANES) -> list[Variant]:
    """Judge a submission's variants with the law in ``process``: the faster way here.

    Where every variant's exercise has a batched form taking commands
    (sim.grading.batched_judge), the variants are stepped on mujoco.batch: with one lane
    (``lanes=1``: every core is busy grading another submission) on one batch, one
    round trip per control step for all of them, the least CPU per variant-step; with
    two (a grade alone), on two batches, the judge stepping one while the law process
    answers the other's request on a core left free. Else ``run_lockstep`` in ``lanes``
    lanes, the same overlap with per-variant loops. All give the same records.
    """
    if not batched_judge.batchable(variants):
        return run_lockstep(process, variants, lanes=lanes)
    ends = batched_judge.run_batched(process, variants, lanes=lanes)
    out = [_judged(index, end, data) if isinstance(end, runner.Result) else
           Variant(index, False, {}, _reason(end), data)
           for (index, _, data), end in zip(variants, ends, strict=True)]
    return _output_checked(process, out)


def _output_checked(process: LawProcess, variants: list[Variant]) -> list[Variant]:
    """The variants, failed if the law's output passed its cap (it printed past it)."""
    if not process.output_full():  # a law that caught its failed writes and went on
        return variants
    process.close()
    why = f"its output passed {process.limits.output} bytes (stdout, stderr)"
    return [v if v.reason is not None else Variant(v.index, False, {}, why, v.data)
            for v in variants]


def _judged(index: int, result: runner.Result, data: dict[str, Any]) -> Variant:
    """The Variant of a run that went to its end: its checks."""
    checks = {c.name: (bool(c.passed), _badness(c)) for c in result.checks}
    reason = None if result.failure is None else str(result.failure.get("message"))
    return Variant(index, result.passed, checks, reason, data,
                   kinds={c.name: c.kind for c in result.checks})


@dataclass(frozen=True)
class Prepared:
    """A scenario read once, before any law runs: what every grade of it uses.

    Attributes:
        path: the scenario file.
        sha256: the hash of its text (as read).
        scenario: the validated scenario (its plug-ins imported).
        data: its mapping.
        drawn: the scenario and the hidden variants (None until drawn for ``n``, ``seed``).
        n: hidden variants drawn.
        seed: their seed.
    """

    path: str
    sha256: str
    scenario: Scenario
    data: dict[str, Any]
    drawn: hidden.Variants
    n: int
    seed: int


def prepare(scenario_file: str | Path, *, n: int, seed: int) -> Prepared:
    """Read the scenario file once (its plug-ins too), hash it, draw its variants.

    Raises:
        ScenarioError: the file cannot be read, is not a valid scenario, or its draws fail.
    """
    path = Path(scenario_file)
    source = str(path)
    try:
        raw = path.read_bytes()
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError("no such file", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read: {exc}", source=source) from None
    scenario = loads(text, source=source)
    data = yaml.safe_load(text)
    drawn = hidden.draw(data, scenario, n=n, seed=seed)
    return Prepared(source, hashlib.sha256(raw).hexdigest(), scenario, data, drawn, n, seed)


def grade(law: str, scenario_file: str | Path, *, n: int = 20, seed: int = 0,
          limits: Limits | None = None, trusted: bool = False, isolate: bool = False,
          prepared: Prepared | None = None, share_folder: bool = True,
          lanes: int = w.LANES) -> Grade:
    """Grade ``law`` on the scenario and ``n`` hidden variants.

    ``prepared``: the scenario read and drawn once (``prepare``) for many laws; else it
    is read here. ``trusted``: run the law without the sandbox. ``isolate`` is accepted
    and ignored (the sandbox is the default). ``share_folder``: the law sees its folder
    (else its file alone: a folder of submissions). ``lanes``: the lanes of the lockstep
    run (``run_lockstep``; 1 when every core is busy grading another submission).

    Raises:
        ScenarioError: bad scenario, bad draws, a law that cannot be loaded (LoadError),
            or a machine that cannot make the sandbox (SandboxError).
    """
    del isolate
    t0 = time.perf_counter()
    if prepared is None or (prepared.n, prepared.seed) != (n, seed):
        prepared = prepare(scenario_file, n=n, seed=seed)
    drawn = prepared.drawn
    # One lane: every core grades a submission, and a judge and its law take turns on
    # one (so neither polls for the other); two: a core each, polling while they last.
    with LawProcess(law, limits=limits or Limits(), trusted=trusted,
                    share_folder=share_folder, spin_us=SPIN_US if lanes > 1 else 0) as process:
        runs = run_variants(process, list(zip(range(len(drawn.data)), drawn.scenarios,
                                              drawn.data, strict=True)), lanes=lanes)
        process.close()
        output = process.output()
    return Grade(law=law, scenario=prepared.path, n=n, seed=seed, variants=runs,
                 rejected=drawn.rejected, wall_time=time.perf_counter() - t0, output=output,
                 isolation=process.isolation, scenario_sha256=prepared.sha256)


def failed_grade(law: str, prepared: Prepared, reason: str, wall_time: float = 0.0) -> Grade:
    """The grade of a submission whose judging failed: every variant failed, with why."""
    drawn = prepared.drawn
    runs = [Variant(k, False, {}, reason, d) for k, d in enumerate(drawn.data)]
    return Grade(law=law, scenario=prepared.path, n=prepared.n, seed=prepared.seed,
                 variants=runs, rejected=drawn.rejected, wall_time=wall_time,
                 scenario_sha256=prepared.sha256)


# --- many laws -----------------------------------------------------------------------


def submissions(folder: Path, cls: str) -> list[str]:
    """The law specs of a folder: ``FILE.py:cls`` for each ``*.py`` (hidden files out).

    Every ``*.py`` entry is listed, links and FIFOs too: each is refused when its judge
    opens it (sim.grading.remote.read_law_file), as that submission's row.
    """
    return [f"{p}:{cls}" for p in sorted(folder.glob("*.py")) if not p.name.startswith(".")]


# A submission to judge: its law, the scenario prepared, the limits, trusted, the lanes.
Item = tuple[str, Prepared, Limits, bool, int]


def _grade_one(args: Item) -> dict[str, Any]:
    law, prepared, limits, trusted, lanes = args
    try:
        g = grade(law, prepared.path, n=prepared.n, seed=prepared.seed, limits=limits,
                  trusted=trusted, prepared=prepared, share_folder=False, lanes=lanes)
    except SandboxError as exc:
        return {"law": law, "refused": str(exc)}
    except LoadError as exc:
        return {"law": law, "error": str(exc)}
    return {"law": law, "grade": g}


def _ray_grade_one(args: tuple[str, str, str, dict[str, bytes], int, int, Limits, bool]
                   ) -> dict[str, Any]:
    """A Ray task: the scenario and its plug-ins, as the caller read them once, graded.

    No file of the scenario is read again here: its text and its plug-ins' come with the
    task.
    """
    law, path, text, plugin_texts, n, seed, limits, trusted = args
    data = yaml.safe_load(text)
    plugins.load_files(data.get("plugins", ()), source=path, texts=plugin_texts)
    scenario = loads(text, source=path)
    drawn = hidden.draw(data, scenario, n=n, seed=seed)
    sha = hashlib.sha256(text.encode()).hexdigest()
    # One CPU per task (num_cpus=1): one lane, the judge and its law taking turns.
    return _grade_one((law, Prepared(path, sha, scenario, data, drawn, n, seed), limits, trusted,
                       1))


def _judge(conn: Connection, item: Item, tmp: str) -> None:
    """A submission's judge process: its grade (or why none), pickled to ``conn``.

    Its temporary files go in ``tmp``, which the parent deletes however this ends.
    """
    tempfile.tempdir = tmp
    try:
        result = _grade_one(item)
    except Exception as exc:  # noqa: BLE001 (any failure of this judge is its row)
        result = {"law": item[0], "failed": f"the judge failed: {type(exc).__name__}: "
                                            f"{str(exc)[:300]}"}
    conn.send_bytes(pickle.dumps(result))
    conn.close()


_SLACK = 30.0  # [s] a judge's own time beyond its law's limits (scenario runs, output)


def _deadline(limits: Limits, prepared: Prepared) -> float:
    """[s] the longest a submission's judge may take: every variant at its limits."""
    return 3 * limits.load + (prepared.n + 1) * (limits.variant + 2 * limits.load) + _SLACK


def _judge_apart(items: list[Item], jobs: int
                 ) -> list[dict[str, Any]]:
    """Each item judged in a forked process of its own, ``jobs`` at once, with a deadline.

    A judge that dies, hangs or sends nothing readable gives its submission a failed
    grade that says so; a sandbox the machine refuses stops the run (SandboxError).
    """
    ctx = multiprocessing.get_context("fork")  # the prepared scenario, plug-ins included
    results: list[dict[str, Any] | None] = [None] * len(items)
    running: dict[Connection, tuple[int, Any, float, float]] = {}
    folders: dict[int, str] = {}
    todo = list(range(len(items)))
    try:
        while todo or running:
            while todo and len(running) < jobs:
                k = todo.pop(0)
                mine, theirs = ctx.Pipe(duplex=False)
                tmp = tempfile.mkdtemp(prefix="testbed-judge-")
                proc = ctx.Process(target=_judge, args=(theirs, items[k], tmp), daemon=True)
                proc.start()
                theirs.close()
                now = time.monotonic()
                running[mine] = (k, proc, now, now + _deadline(items[k][2], items[k][1]))
                folders[k] = tmp
            left = min(end for _, _, _, end in running.values()) - time.monotonic()
            for ready in wait(list(running), timeout=max(0.0, min(left, 1.0))):
                conn = cast(Connection, ready)
                k, proc, start, _ = running.pop(conn)
                results[k] = _collect(conn, proc, items[k], time.monotonic() - start)
            for conn, (k, proc, start, end) in list(running.items()):
                if time.monotonic() > end:
                    running.pop(conn)
                    proc.kill()
                    proc.join()
                    conn.close()
                    law, prepared = items[k][0], items[k][1]
                    results[k] = {"law": law, "grade": failed_grade(
                        law, prepared, f"its judge passed {end - start:.0f} s and was stopped",
                        end - start)}
            refused = next((r for r in results if r is not None and "refused" in r), None)
            if refused is not None:
                raise SandboxError(refused["refused"], key="law")
    finally:
        for _, proc, _, _ in running.values():
            proc.kill()
            proc.join()
        for tmp in folders.values():  # a judge killed in a run leaves its law's folder
            shutil.rmtree(tmp, ignore_errors=True)
    return [r for r in results if r is not None]


def _collect(conn: Connection, proc: Any, item: Item,
             wall: float) -> dict[str, Any]:
    """The result a judge sent, or a failed grade saying how it ended."""
    law, prepared = item[0], item[1]
    try:
        result: dict[str, Any] = pickle.loads(conn.recv_bytes())
    except (EOFError, OSError, pickle.UnpicklingError):
        result = {}
    finally:
        conn.close()
    proc.join(timeout=10.0)
    if proc.is_alive():
        proc.kill()
        proc.join()
    if "failed" in result:
        return {"law": law, "grade": failed_grade(law, prepared, result["failed"], wall)}
    if not result:
        code = proc.exitcode if proc.exitcode is not None else -9
        why = ended(code, item[2].output).replace("the law process", "its judge")
        return {"law": law, "grade": failed_grade(law, prepared, why, wall)}
    return result


def grade_many(laws: list[str], scenario: str | Path, *, n: int, seed: int, limits: Limits,
               jobs: int, trusted: bool = False, isolate: bool = False,
               backend: str = "local", address: str | None = None) -> list[dict[str, Any]]:
    """Grade each law, ``jobs`` at once: each in a judge process of its own, or as Ray tasks.

    The scenario is read once, here, before any law runs. ``backend="ray"`` runs one task
    per law on the Ray cluster at ``address``, or on a local Ray of ``jobs`` CPUs
    (sim.sweep.backends); each task judges as a local judge process does (the law in its
    sandbox), from the scenario's text and its plug-ins' sent with it, as read here.

    Returns per law ``{"law", "grade"}``, or ``{"law", "error"}`` for a law that cannot be
    loaded.

    Raises:
        ScenarioError: a bad scenario, ray not installed for the ray backend, or a
            machine that cannot make the sandbox (SandboxError).
    """
    del isolate
    prepared = prepare(scenario, n=n, seed=seed)  # bad input, before any law runs
    if backend == "ray":
        ray = backends.ray_module()
        path = str(Path(scenario).resolve())  # a Ray worker may run in another folder
        text = Path(scenario).read_bytes()
        if hashlib.sha256(text).hexdigest() != prepared.sha256:
            raise ScenarioError("the file changed while it was read", source=str(scenario))
        plugin_texts = plugins.sources(prepared.scenario.plugins, source=prepared.path)
        work = [(_absolute_law(law), path, text.decode(), plugin_texts, n, seed, limits, trusted)
                for law in laws]
        started = backends.start_ray(address=address, workers=max(1, jobs))
        try:
            task = ray.remote(num_cpus=1)(_ray_grade_one)
            done = ray.get([task.remote(w) for w in work])
        finally:
            if started:
                ray.shutdown()
        refused = next((d for d in done if "refused" in d), None)
        if refused is not None:
            raise SandboxError(refused["refused"], key="law")
        return [{**d, "law": law} for d, law in zip(done, laws, strict=True)]
    # A lane each when the jobs take every core (a judge and its law take turns on one);
    # two when cores are left for the judge and its law to run at once.
    lanes = 1 if jobs >= default_jobs() else w.LANES
    items = [(law, prepared, limits, trusted, lanes) for law in laws]
    return _judge_apart(items, max(1, jobs))


def _absolute_law(law: str) -> str:
    target, sep, cls = law.rpartition(":")
    return f"{Path(target).resolve()}:{cls}" if sep and target.endswith(".py") else law


def default_jobs() -> int:
    """Laws graded at once: one per core (a law and its judge take turns, one core)."""
    return max(1, len(os.sched_getaffinity(0)))
