"""Exercise 3: the PR held on segment AB, constrained inverse dynamics with zero normal force.

The judge's side of the exercise, one file each: ``exercise.py`` (the config,
experiment, checks and the ``EXERCISE`` record), ``batched.py`` (its batched form),
``env.py`` (testbed/PRSegment-v0), ``vector_env.py`` (its native vector env).
"""

from sim.exercises.ex3.exercise import EXERCISE

__all__ = ["EXERCISE"]
