"""MuJoCo testbed for closed-loop robot controllers: models, loop, scenarios, checks.

The house reads robots → exercises → loop → outputs:

- ``sim.robots``: the robot registry (one RobotDefinition per robot; the planar R/P
  chain builder), compiled by ``sim.model`` with a scenario's ``sim.params``;
- ``sim.exercises``: the exercise registry (one Exercise per exercise: its controller
  types, sections, Experiment and checks); ``sim.scenario`` assembles the schema from it;
  ``sim.plugins`` brings robots and exercises from outside the package;
- ``sim.law`` (the contract of a law under test), ``sim.loop`` (the one stepping loop)
  and ``sim.runner`` (a scenario prepared and run, its Result);
- outputs: ``sim.table``, ``sim.recording`` (rerun), ``sim.report``, ``sim.sweep``,
  ``sim.grading``, ``sim.envs`` (gymnasium), ``sim.bench``; closed forms in
  ``sim.analytic``, derivations in ``sim.symbolic``.

For notebooks and scripts::

    from sim import run, load, Result

    result = run("scenarios/ex2_planar3r.yaml", law="my_law.py:MyLaw",
                 overrides={"controller.T": 2.0})
    print(result.table())
    result.check("qdot_T").passed

Importing ``sim`` or any part of it has no side effect: it loads neither MuJoCo nor
gymnasium by itself (``run``, ``load`` and ``Result`` are imported on first use), and
sets no environment variable (the off-screen renderer picks an OpenGL backend, when it
renders, if the user set none). When gymnasium is already imported, ``import sim``
registers the testbed's environments; ``import sim.envs`` always does, and so does
``gymnasium.make("sim.envs:testbed/PRSegment-v0")``.
"""

from __future__ import annotations

import sys as _sys
from typing import Any

__version__ = "0.1.0"
__all__ = ["Result", "load", "prepare", "run"]

_LAZY = {"run": "sim.runner", "prepare": "sim.runner", "Result": "sim.runner",
         "load": "sim.scenario"}


def __getattr__(name: str) -> Any:
    """``sim.run`` and the rest of the API, imported on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


if "gymnasium" in _sys.modules:  # `import gymnasium as gym; import sim; gym.make(...)`
    from sim.envs import register as _register_environments

    _register_environments()
