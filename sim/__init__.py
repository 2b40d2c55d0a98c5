"""MuJoCo testbed for closed-loop robot controllers: models, loop, scenarios, checks."""

__version__ = "0.1.0"

from sim.envs import register as _register_environments  # noqa: E402

_register_environments()
