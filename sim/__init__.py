"""MuJoCo testbed for closed-loop robot controllers: models, loop, scenarios, checks."""

__version__ = "0.1.0"
