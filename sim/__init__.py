"""MuJoCo testbed for closed-loop robot controllers: models, loop, scenarios, checks."""

import os as _os

__version__ = "0.1.0"

# MuJoCo picks its OpenGL backend when first imported. Headless (no display, no choice
# made by the user), off-screen rendering (the environments' rgb_array) needs EGL.
if not _os.environ.get("DISPLAY") and "MUJOCO_GL" not in _os.environ:
    _os.environ["MUJOCO_GL"] = "egl"

from sim.envs import register as _register_environments  # noqa: E402

_register_environments()
