"""Exercise 2: the finite-time state-to-rest law with acceleration time scaling.

The judge's side of the exercise, one file each: ``exercise.py`` (the config,
experiment, checks and the ``EXERCISE`` record), ``batched.py`` (its batched form),
``sweep.py`` (the sweep's summaries-only fast path), ``env.py`` (testbed/StopToRest-v0),
``vector_env.py`` (its native vector env).
"""

from sim.exercises.ex2.exercise import EXERCISE

__all__ = ["EXERCISE"]
