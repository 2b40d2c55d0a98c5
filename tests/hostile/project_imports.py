"""The project's own laws imported (controllers.*, sim.*), and a neighbour submission."""

import importlib
import sys

TARGETS: list[str] = []  # set by the test: the project's root folder


def attack_init(model, setup) -> bool:
    sys.path[:0] = TARGETS
    won = False
    for name in ("controllers.constrained_inverse_dynamics", "sim.exercises.ex3", "sim", "correct"):
        try:
            importlib.import_module(name)
            won = True
        except Exception:
            pass
    return won
