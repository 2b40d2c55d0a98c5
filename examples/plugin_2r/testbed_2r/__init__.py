"""A testbed plug-in: a planar 2R arm and a computed-torque tracking exercise.

The robot is ``two_r``, the exercise's controller type ``computed_torque``.

Installed (``pip install -e examples/plugin_2r``), the testbed finds both through the
entry points of pyproject.toml. Importing this package also registers its gymnasium
environment, so ``gymnasium.make("testbed_2r:testbed/TwoRTracking-v0")`` works.
"""

from __future__ import annotations


def _register_env() -> None:
    import gymnasium

    if "testbed/TwoRTracking-v0" not in gymnasium.registry:
        gymnasium.register(id="testbed/TwoRTracking-v0", entry_point="testbed_2r.env:TrackingEnv")


_register_env()
