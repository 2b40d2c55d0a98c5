"""The testbed's gymnasium environments, registered as ``testbed/<Name>-v0`` on ``import sim.envs``.

Example::

    import gymnasium, sim
    env = gymnasium.make("testbed/StopToRest-v0", scenario="scenarios/ex2_planar3r.yaml")
"""

from __future__ import annotations

import gymnasium

# id -> entry point; episodes are truncated at the scenario's duration by the env itself.
ENVIRONMENTS = {
    "testbed/RPRVelocity-v0": "sim.envs.rpr_velocity:RPRVelocityEnv",
    "testbed/PRSegment-v0": "sim.envs.pr_segment:PRSegmentEnv",
    "testbed/StopToRest-v0": "sim.envs.stop_to_rest:StopToRestEnv",
}
# id -> the native vector env (mujoco.batch), for vectorization_mode="vector_entry_point".
VECTOR_ENVIRONMENTS = {
    "testbed/RPRVelocity-v0": "sim.envs.vector:RPRVelocityVectorEnv",
    "testbed/PRSegment-v0": "sim.envs.vector:PRSegmentVectorEnv",
    "testbed/StopToRest-v0": "sim.envs.vector:StopToRestVectorEnv",
}


def register() -> None:
    """Register every environment with gymnasium (idempotent)."""
    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point,
                               vector_entry_point=VECTOR_ENVIRONMENTS[env_id])


register()  # importing sim.envs registers the environments (gymnasium's "module:id" too)
