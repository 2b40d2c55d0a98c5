"""``testbed derive``: forms a reader parses with sympy, which agree with MuJoCo."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import sympy as sp

from sim.model import build
from tests.conftest import forward


def test_derive_json_parses_with_plain_sympy_and_agrees_with_mujoco(cli):
    for model in ("rpr", "pr_segment"):
        r = cli("derive", model, "--json")
        assert r.code == 0 and r.err == ""
        obj = json.loads(r.out)
        assert obj["model"] == model
        syms = {n: sp.Symbol(n) for n in obj["symbols"]}
        M = sp.Matrix([[sp.sympify(e, locals=syms) for e in row] for row in obj["quantities"]["M"]])
        J = sp.Matrix([[sp.sympify(e, locals=syms) for e in row] for row in obj["quantities"]["J"]])
        g = sp.Matrix([sp.sympify(e, locals=syms) for e in obj["quantities"]["g"]])
        robot = build(model)
        n = robot.n
        q = np.linspace(0.3, 0.9, n)
        values = {syms[f"q{i + 1}"]: q[i] for i in range(n)}
        from sim.symbolic.description import DESCRIPTIONS

        values.update({syms[k]: v for k, v in DESCRIPTIONS[model].values(robot.params).items()})
        m = robot.model
        if model == "pr_segment":
            m.eq_active0[:] = 0
        qf = np.zeros(m.nq)
        qf[:n] = q
        m, d = forward(robot, qf)
        Mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, Mj)
        np.testing.assert_allclose(np.array(M.subs(values), float), Mj[:n, :n], atol=1e-9)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, None, m.site("ee").id)
        plane = [0, 1] if model == "rpr" else [0, 2]
        np.testing.assert_allclose(np.array(J.subs(values), float), jacp[plane][:, :n], atol=1e-9)
        gj = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, gj)
        np.testing.assert_allclose(np.array(g.subs(values), float).ravel(), gj[:n], atol=1e-9)


def test_derive_latex_and_text(cli):
    r = cli("derive", "pr_segment", "--latex")
    assert r.code == 0 and r"M = \left[\begin{matrix}" in r.out
    r = cli("derive", "planar3r")
    assert r.code == 0 and r.out.startswith("p_P = Matrix(")


def test_derive_unknown_model_exits_2_with_one_line(cli):
    r = cli("derive", "scara")
    assert r.code == 2 and r.out == ""
    assert r.err == "testbed: model: unknown model 'scara'; expected one of rpr, planar3r, pr_segment\n"
