"""The built-in exercises, one package each, and the record a plug-in's exercise fills.

- ``ex1/``: the planar RPR's kinetic-energy-minimizing velocity command, with its
  null-space obstacle term (exam exercise 1);
- ``ex2/``: the finite-time state-to-rest law with acceleration time scaling (exercise 2);
- ``ex3/``: the vertical PR's constrained inverse dynamics on the segment AB (exercise 3).

Each package is laid out as a plug-in is: ``exercise.py`` (config, sections, experiment,
checks and the ``EXERCISE`` record), ``variants.py``, ``answers.py``, ``batched.py`` and
``env.py``; ``common.py`` holds the set-up they share. The registry of every exercise
(built-in and plug-in) is sim.registry; its record and functions are re-exported here,
where a plug-in imports them (``from sim.exercises import Exercise, ControllerType``).
"""

from sim.registry import (
    BUILTIN,
    ENTRY_POINT_GROUP,
    ControllerType,
    Diagnosable,
    Environment,
    Exercise,
    Experiment,
    all_exercises,
    builtin_law,
    controller_types,
    create,
    exam_exercises,
    find,
    generation,
    get,
    of,
    register,
    unregister,
)

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "ControllerType", "Diagnosable", "Environment",
           "Exercise", "Experiment", "all_exercises", "builtin_law", "controller_types",
           "create", "exam_exercises", "find", "generation", "get", "of", "register",
           "unregister"]
