"""The testbed's gymnasium environments, registered as ``testbed/<Name>-v0`` on ``import sim.envs``.

Example::

    import gymnasium, sim
    env = gymnasium.make("testbed/StopToRest-v0", scenario="scenarios/ex2_planar3r.yaml")
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium

from sim import registry

if TYPE_CHECKING:
    from sim.registry import Environment

def environments() -> dict[str, Environment]:
    """Gymnasium id -> sim.exercises.Environment, from every registered exercise."""
    return {env_id: env for e in registry.all_exercises() for env_id, env in e.environments.items()}


def register() -> None:
    """Register every exercise's environments with gymnasium (idempotent).

    Episodes are truncated at the scenario's duration by the env itself.
    """
    for env_id, env in environments().items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=env.entry_point,
                               vector_entry_point=env.vector_entry_point)


register()  # importing sim.envs registers the environments (gymnasium's "module:id" too)
