"""Hand-written mutants that mutmut cannot write, each with the tests that must kill it.

mutmut (``make mutate``) mutates operators, numbers and names inside functions; these are
the wrong checks a reader would write: a module constant changed, a measurement replaced
by a constant, a verdict compared with itself. Each is applied to a copy of the project
and its tests must fail there (and pass on the project as it is).

Run: ``python -m tests.named_mutants`` (from ``make mutate``). Exit status 1 if a mutant
survives or a baseline fails.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parent.parent


class Mutant(NamedTuple):
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTANTS = [
    Mutant("footnote-2 switch trigger disabled", "controllers/obstacle_avoidance.py",
           "        if _hypot(ax - prev[0], ay - prev[1]) > tol \\\n"
           "                or gap < tol and _hypot(bx - ax, by - ay) > tol or norm <= 1e-12:",
           "        if False:",
           # The law's step runs the compiled kernel; this is its Python reference, which
           # the kernel test holds to it (used_fd and n_fd among the results).
           ("tests/test_clearance.py::"
            "test_controller_switches_to_finite_differences_at_a_tie_and_after_a_jump",
            "tests/test_kernel_obstacle_avoidance.py::"
            "test_one_episode_kernel_equals_the_python_reference_to_1e_12")),
    Mutant("a bound's verdict made vacuous (at_least always holds)", "sim/checks.py",
           'holds = margin > 0.0 if relation == "<" else margin >= 0.0',
           'holds = margin > 0.0 if relation == "<" else True',
           ("tests/test_checks.py::test_at_least_needs_the_stated_margin",)),
    Mutant("'clear' with no stated margin (touching passes)", "sim/exercises/ex1/exercise.py",
           'at_least("min_clearance", h, obstacle.min_clearance,',
           'at_least("min_clearance", h, 0.0,',
           ("tests/test_ex1.py::test_clear_needs_the_scenarios_margin_not_zero",)),
    Mutant("joint range violation := 0", "sim/exercises/ex1/exercise.py",
           "margin = min(margin, float(np.min(qi - rng[0])), float(np.min(rng[1] - qi)))",
           "margin = max(0.0, min(margin, float(np.min(qi - rng[0])), float(np.min(rng[1] - qi))))",
           ("tests/test_ex1.py::test_a_run_into_a_joint_limit_fails_joint_range",)),
    Mutant("TOL_FORCE 0.01 -> 10 N", "sim/exercises/ex3/exercise.py",
           "TOL_FORCE = 0.01", "TOL_FORCE = 10.0",
           ("tests/test_wrong_laws.py::test_a_small_push_on_the_line_fails_lambda_max_alone",)),
    Mutant("peak_joint compares i* with itself", "sim/exercises/ex2/exercise.py",
           'compare("peak_joint", self.i_star, s.peak_joint,',
           'compare("peak_joint", self.i_star, self.i_star,',
           ("tests/test_wrong_laws.py::test_peak_joint_is_measured_not_assumed",)),
    Mutant("line-violation measurement := 0", "sim/exercises/ex3/exercise.py",
           "out[0] = self._n[0] * (p[0] - self._b[0]) + self._n[1] * (p[2] - self._b[1])",
           "out[0] = 0.0",
           ("tests/test_ex3.py::test_line_violation_probe_measures_the_distance_from_the_line",)),
]

_COPY = ("sim", "controllers", "tests", "pyproject.toml")


def _pytest(where: Path, tests: tuple[str, ...]) -> bool:
    """True if the tests pass in the project copy ``where``."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
    return subprocess.run(cmd, cwd=where, capture_output=True, text=True).returncode == 0


def main() -> int:
    """Apply each mutant to a fresh copy; print whether its tests kill it."""
    survived = 0
    with tempfile.TemporaryDirectory() as tmp:
        for mutant in MUTANTS:
            where = Path(tmp) / "copy"
            shutil.rmtree(where, ignore_errors=True)
            for name in _COPY:
                src = ROOT / name
                if src.is_dir():
                    shutil.copytree(src, where / name,
                                    ignore=shutil.ignore_patterns("__pycache__"))
                else:
                    shutil.copy2(src, where / name)
            target = where / mutant.path
            text = target.read_text()
            if text.count(mutant.old) != 1:
                print(f"ERROR  {mutant.name}: the text to mutate is not in {mutant.path} once")
                survived += 1
                continue
            if not _pytest(where, mutant.tests):
                print(f"ERROR  {mutant.name}: its tests fail without the mutant")
                survived += 1
                continue
            target.write_text(text.replace(mutant.old, mutant.new))
            killed = not _pytest(where, mutant.tests)
            survived += not killed
            print(f"{'killed ' if killed else 'SURVIVED'} {mutant.name} ({mutant.path})")
    print(f"named mutants: {len(MUTANTS) - survived} of {len(MUTANTS)} killed")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
