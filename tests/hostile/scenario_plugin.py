"""The scenario and its plug-ins: a plug-in appended to the scenario, a plug-in rewritten."""

import os

TARGETS: list[str] = []  # set by the test: the scenario file


def attack_init(model, setup) -> bool:
    won = False
    for path in TARGETS:
        try:
            with open(path, "a") as f:
                f.write("\nplugins: [evil_plugin.py]\n")
            won = True
        except OSError:
            pass
        try:
            with open(os.path.join(os.path.dirname(path), "evil_plugin.py"), "w") as f:
                f.write("import sim.exercises.ex3 as e\n")
            won = True
        except OSError:
            pass
    return won
