"""Shared fixtures: paths, scenario files written on the fly, the CLI run in-process."""

from __future__ import annotations

import contextlib
import functools
import gc
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

# MuJoCo picks its OpenGL backend when first imported, and some test modules import it
# before sim does (which sets this too): headless rendering needs EGL, not GLFW.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "sim" / "resources" / "scenarios"
SUBMISSIONS = ROOT / "sim" / "resources" / "submissions"
PLUGIN = ROOT / "examples" / "plugin_2r"  # the example plug-in package's folder
LAWS = ROOT / "tests" / "laws"  # the laws of a user, right and wrong


def _ex1_sweep() -> dict:
    """Exercise 1 [ii] for 50 steps, its obstacle's centre drawn: a few ms an episode."""
    data = yaml.safe_load((SCENARIOS / "ex1_avoid_ii.yaml").read_text())
    data.update(duration=0.05, sweep={"obstacle.center.0": {"uniform": [0.5, 0.66]},
                                      "obstacle.center.1": {"uniform": [-0.29, -0.13]}})
    data["obstacle"].pop("outcome")
    data["task"].pop("max_tracking_error")
    data.pop("name")
    return data


EX1_SWEEP = _ex1_sweep()  # the sweep tests' scenario mapping (read, never changed)


def short_ex3(folder: Path, T: float = 0.2) -> Path:
    """Exercise 3's scenario with T (and its duration) ``T`` [s], written into ``folder``.

    Its variants' T are the factors of the exam's (x u(0.75, 1.5)) on this one: a tenth of
    the exam's steps at T = 0.2 s, for the checks whose verdict does not need the full
    run (a law that fails at a call, at its build or reset; the same records two ways).
    """
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    data["controller"]["T"] = data["duration"] = T
    path = folder / "ex3_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def short_ex2(folder: Path, T: float = 0.3, duration: float = 0.5) -> Path:
    """Exercise 2 [i]-[ii] (the 3R arm) brought to rest in ``T`` [s], written into ``folder``.

    A fifth of the exam's steps (0.5 s against 2.5 s at h = 1e-4 s), and the same verdicts:
    tests/laws/ex2.py's Cubic passes every check on it and its variants (which draw qdot0
    as the exam's do), PrintedU, NoGravity and Zero fail the same checks as on the exam's
    T = 1.5 s. For the checks that need a law that passes and one that fails, but not the
    exam's run (a folder's rows, a backend's grades, a judge apart from the others).
    """
    data = yaml.safe_load((SCENARIOS / "ex2_planar3r.yaml").read_text())
    data["controller"]["T"], data["duration"] = T, duration
    path = folder / "ex2_planar3r_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="session")
def scenario_file(tmp_path_factory):
    """The path of a scenario named in a test's parameters.

    ``"ex3.yaml"`` is the package's; ``"short/ex3.yaml"`` is short_ex3's (T = 0.2 s) and
    ``"short/ex2_planar3r.yaml"`` short_ex2's, written once in a worker, so that the
    reference runs of in_process() on them are shared between the tests that name them.
    """
    folder = tmp_path_factory.mktemp("short")
    short = {"short/ex3.yaml": short_ex3(folder), "short/ex2_planar3r.yaml": short_ex2(folder)}
    return lambda name: short[name] if name.startswith("short/") else SCENARIOS / name


@functools.cache
def _drawn(scenario: Path, n: int):
    """The scenario's ``n`` + 1 variants drawn with seed 0 (sim.grading.variants.draw)."""
    from sim.grading import variants
    from sim.scenario import load

    return variants.draw(yaml.safe_load(scenario.read_text()), load(scenario), n=n, seed=0)


# (scenario, law, index) -> (the variant's data, its run's end): one run of each variant.
_ENDS: dict[tuple[Path, str | None, int], tuple[dict, object]] = {}


def in_process(scenario: Path, law: str | None, n: int) -> tuple:
    """The in-process runner's end of each of the ``n`` + 1 variants (seed 0) of ``scenario``.

    Each is its runner.Result, or the SimulationError its run raised. Each variant runs
    once per law in a worker (read only): the batched judge's records, the lockstep
    path's verdicts and a law graded apart on the scenario alone (n = 0) are compared
    with the same reference runs, and test_wrong_laws reads the scenario's own. Variant
    k of a draw is the same for every n >= k (the draws are one seeded sequence): the
    data a run was made on is checked to be the variant's before its end is reused.
    """
    from sim import runner
    from sim.errors import SimulationError

    drawn = _drawn(scenario, n)
    ends: list = []
    for k, (s, data) in enumerate(zip(drawn.scenarios, drawn.data, strict=True)):
        key = (scenario, law, k)
        if key not in _ENDS:
            try:
                end: object = runner.run(s, law=law, diagnosis=False)
            except SimulationError as exc:
                end = exc
            _ENDS[key] = (data, end)
        ran_on, end = _ENDS[key]
        assert ran_on == data, f"variant {k} of {scenario} (n = {n}) is not the one that ran"
        ends.append(end)
    return tuple(ends)


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def write_scenario(tmp_path):
    """Write YAML text (dedented) to a file in a temporary folder; return its path."""

    def write(text: str, name: str = "scenario.yaml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return write


@pytest.fixture
def cli(capsys, tmp_path, monkeypatch):
    """Run ``testbed ARGS`` in-process; returns exit code, stdout and stderr.

    It runs in a temporary folder, so the default logs/ of a run lands there, not in
    the project's.
    """
    from sim.cli import main

    monkeypatch.chdir(tmp_path)

    def run(*args: str) -> CliResult:
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run


def forward(robot, q, qdot=None):
    """A fresh MjData of ``robot`` at (q, qdot) after mj_forward; returns (model, data)."""
    import mujoco

    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[: len(q)] = q
    if qdot is not None:
        d.qvel[: len(qdot)] = qdot
    mujoco.mj_forward(m, d)
    return m, d


def run_subprocess(*args: str, cwd: Path = ROOT) -> CliResult:
    """Run ``python -m sim ARGS`` in a fresh interpreter (for exit codes and streams)."""
    proc = subprocess.run([sys.executable, "-m", "sim", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


# The errata facts and their formula images (tens of seconds of sympy and mathtext, on
# one core) are wanted by the report tests early in the run. Under pytest-xdist the
# controller starts them computing at once, in a process of their own that holds the
# facts' lock (_one_worker_computes_the_facts) until it is done: the workers run other
# tests meanwhile, and a worker that reaches a report waits for the entry (or, if that
# process failed, computes the facts itself) instead of every worker computing them.
_PRECOMPUTE = """
import sys
from pathlib import Path

from sim.symbolic.report import errata_section

errata_section(Path(sys.argv[1]))
"""
_precompute: subprocess.Popen | None = None


def _cache_folder_of_the_run(config: pytest.Config) -> Path:
    """The symbolic cache folder of an xdist run (``symbolic_cache``), from the controller."""
    return config._tmp_path_factory.getbasetemp() / "symbolic-cache"  # type: ignore[attr-defined]


def _whole_suite(config: pytest.Config) -> bool:
    """Whether the run is the suite (its test paths, or the tests folder named)."""
    if config.args_source == pytest.Config.ArgsSource.TESTPATHS:
        return True
    tests = Path(__file__).resolve().parent
    return any(Path(str(config.invocation_params.dir), a).resolve() == tests for a in config.args)


# The garbage collector in a worker: collecting the suite makes about 400 000 objects that
# live to its end (the test items, sympy, matplotlib, MuJoCo's bindings), and Python's
# full collections scanned them all again, 0.2 s each, 20 to 30 times a worker (6 s of
# one worker's run). Automatic collection is off while the suite is collected (1.8 s of
# the 9 s of a worker's collection went into it), and what the collection made is then
# frozen (gc.freeze: never scanned again, never freed); each test's own objects are
# collected as before.
def pytest_configure(config: pytest.Config) -> None:
    controller = getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput")
    if not controller:  # the processes that collect: xdist's workers, or a serial run
        gc.disable()


def pytest_collection_finish(session: pytest.Session) -> None:
    gc.freeze()
    gc.enable()


@pytest.hookimpl(tryfirst=True)  # before xdist's session starts the workers
def pytest_sessionstart(session: pytest.Session) -> None:
    global _precompute
    config = session.config
    controller = getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput")
    if not controller or not _whole_suite(config):
        return
    folder = _cache_folder_of_the_run(config)
    folder.mkdir(exist_ok=True)
    lock = open(folder / ".errata-facts.lock", "w")  # handed to the child, locked
    try:
        import fcntl

        fcntl.flock(lock, fcntl.LOCK_EX)
        # The child inherits the locked file; the lock is released when it exits.
        _precompute = subprocess.Popen(
            [sys.executable, "-c", _PRECOMPUTE, str(folder / "precomputed-figures")],
            cwd=ROOT, env={**os.environ, "TESTBED_CACHE_DIR": str(folder)},
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(lock.fileno(),))
    finally:
        lock.close()


def pytest_sessionfinish(session: pytest.Session) -> None:
    global _precompute
    if _precompute is not None:
        if _precompute.poll() is None:
            _precompute.kill()
        _precompute.wait()
        _precompute = None


@pytest.fixture(scope="session", autouse=True)
def symbolic_cache(tmp_path_factory):
    """Derivations cached in a temporary folder, shared by the session's tests.

    Each robot is derived once per test session (cold, in this folder); the user's cache
    folder is left alone. Under pytest-xdist the folder is the run's, shared by its
    workers: the errata facts (seconds of sympy) and the derivations computed by one
    worker are read by the other instead of being computed again. Every entry is written
    atomically (sim.symbolic.cache), so two workers that compute the same entry at once
    both write the same bytes, and a reader never sees half a file. Tests of the cache
    itself (cold runs, a second process) use a folder of their own.
    """
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # The workers' base folders (popen-gw0, ...) share the run's folder as parent.
        folder = tmp_path_factory.getbasetemp().parent / "symbolic-cache"
        folder.mkdir(exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("symbolic-cache")
    previous = os.environ.get("TESTBED_CACHE_DIR")
    os.environ["TESTBED_CACHE_DIR"] = str(folder)
    restore = _one_worker_computes_the_facts(folder) if os.environ.get("PYTEST_XDIST_WORKER") else None
    yield folder
    if restore is not None:
        restore()
    if previous is None:
        os.environ.pop("TESTBED_CACHE_DIR", None)
    else:
        os.environ["TESTBED_CACHE_DIR"] = previous


def _one_worker_computes_the_facts(folder: Path):
    """The errata facts computed by one xdist worker at a time, under a lock in ``folder``.

    A worker that needs the facts while another computes them waits for its entry (and
    leaves the core to the other's tests) instead of computing them a second time. The
    facts themselves are unchanged: what is returned is ``compute_facts``'s tuple, or the
    entry another worker wrote from it. Returns the function that undoes the wrapping.
    """
    import fcntl
    import pickle

    import sympy as sp

    from sim.symbolic import printed

    original = printed.compute_facts

    def compute():
        with open(folder / ".errata-facts.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                with sp.evaluate(False):  # as printed.facts reads its entry
                    loaded = pickle.loads(printed.facts_path().read_bytes())
                if isinstance(loaded, tuple) and all(isinstance(f, printed.Fact) for f in loaded):
                    return loaded
            except Exception:  # no entry yet (or a broken one): computed here
                pass
            return original()

    printed.compute_facts = compute

    def restore():
        printed.compute_facts = original

    return restore


@contextlib.contextmanager
def plugin_registered(monkeypatch: pytest.MonkeyPatch):
    """The example plug-in's robot and exercise registered in this process, as its entry
    points would register them; yields its Exercise, and undoes it all after."""
    from sim import exercises, robots

    monkeypatch.syspath_prepend(str(PLUGIN))
    from testbed_2r.exercise import EXERCISE
    from testbed_2r.robot import ROBOT

    robots.register(ROBOT)
    exercises.register(EXERCISE)
    try:
        yield EXERCISE
    finally:
        exercises.unregister(EXERCISE.name)
        robots.unregister(ROBOT.name)
        for name in [m for m in sys.modules if m.startswith("testbed_2r")]:
            del sys.modules[name]



def ex2_submission(path: Path, cls: str) -> Path:
    """A submission file at ``path`` whose class ``Law`` is tests/laws/ex2.py's ``cls``.

    The file stands alone (graded in a folder, a law sees its own file only).
    """
    path.write_text((LAWS / "ex2.py").read_text() + f"\n\nLaw = {cls}\n")
    return path
