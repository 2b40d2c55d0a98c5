"""The model checks of a robot: its derived p, J, M, c, g against MuJoCo's at seeded states.

Any robot of the registry (sim.robots) that has a symbolic description gets them, a
plug-in's as well as the exam's: ``testbed derive NAME --check``. The derivation comes
from the description alone (sim.symbolic.derive); MuJoCo's side is its own site
position, mj_jacSite, mj_fullM and mj_rne of the model the registry builds, so a
description or an MJCF file that disagree on one symbol fail the check that names it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim import symbolic
from sim.checks import Check, not_above
from sim.model import build

# Rounding of two computations of the same quantity: ~1e-13 at the exam's data.
TOL_MODEL = 1e-9
_AXES = {"x": 0, "y": 1, "z": 2}


def model_checks(name: str, params: Any = None, *, n: int = 20, seed: int = 0,
                 tol: float = TOL_MODEL) -> list[Check]:
    """p, J, M, c and g of robot ``name``: derived vs MuJoCo, worst over ``n`` seeded states.

    The states: q uniform in the joint ranges ([-pi, pi] where unlimited), qdot normal
    (sd 2). The end effector is MuJoCo's site ``ee`` (the description's first point).

    Raises:
        ScenarioError: the robot is unknown or has no description (key ``model``).
    """
    import mujoco


    desc = symbolic.description(name)
    fns = symbolic.functions(desc)
    robot = build(name, params)
    m = robot.model
    data = mujoco.MjData(m)
    still = mujoco.MjData(m)
    values = desc.values(robot.params)
    dofs = [int(m.jnt_dofadr[m.joint(j).id]) for j in robot.joints]
    qadr = [int(m.jnt_qposadr[m.joint(j).id]) for j in robot.joints]
    site = m.site("ee").id
    ax = [_AXES[a] for a in desc.plane]
    rng = np.random.default_rng(seed)
    worst = {k: 0.0 for k in ("p", "J", "M", "c", "g")}
    nv = m.nv
    jac = np.zeros((3, nv))
    full = np.zeros((nv, nv))
    bias = np.zeros(nv)
    for _ in range(n):
        q = np.empty(robot.n)
        for i in range(robot.n):
            rng_i = robot.joint_range(i)
            lo, hi = rng_i if rng_i is not None else (-math.pi, math.pi)
            q[i] = rng.uniform(lo, hi)
        qdot = rng.normal(0.0, 2.0, robot.n)
        for d, v in ((data, qdot), (still, np.zeros(robot.n))):
            mujoco.mj_resetData(m, d)
            d.qpos[qadr] = q
            d.qvel[dofs] = v
            mujoco.mj_forward(m, d)
        mujoco.mj_jacSite(m, data, jac, None, site)
        mujoco.mj_fullM(m, data, full)
        mujoco.mj_rne(m, still, 0, bias)
        g = bias[dofs].copy()
        c = data.qfrc_bias[dofs] - g
        derived = {"p": fns.p(q, values), "J": fns.J(q, values), "M": fns.M(q, values),
                   "c": fns.c(q, qdot, values), "g": fns.g(q, values)}
        mujoco_side = {"p": data.site_xpos[site][ax], "J": jac[np.ix_(ax, dofs)],
                       "M": full[np.ix_(dofs, dofs)], "c": c, "g": g}
        for k in worst:
            err = float(np.abs(np.asarray(derived[k], float) - mujoco_side[k]).max())
            worst[k] = max(worst[k], err)
    notes = {"p": "site ee", "J": "mj_jacSite", "M": "mj_fullM", "c": "qfrc_bias - g",
             "g": "mj_rne at rest"}
    return [not_above(f"{k}_derived", worst[k], tol, kind="model",
                      note=f"max |derived - MuJoCo ({notes[k]})| over {n} seeded states")
            for k in worst]
