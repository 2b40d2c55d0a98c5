"""Exercise 1: the RPR's velocity command of least kinetic energy, and its obstacle term.

The judge's side of the exercise, one file each: ``exercise.py`` (the config, sections,
experiment, checks and the ``EXERCISE`` record), ``batched.py`` (its batched form),
``env.py`` (testbed/RPRVelocity-v0), ``vector_env.py`` (its native vector env).
"""

from sim.exercises.ex1.exercise import EXERCISE

__all__ = ["EXERCISE"]
