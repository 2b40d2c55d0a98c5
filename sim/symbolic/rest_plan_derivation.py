"""Exercise 2 derived: the cubic state-to-rest plan from its boundary conditions (11).

Per joint (the exam's formulas hold joint by joint), in time t with sigma = t/T:
q_d(t) = a sigma^3 + b sigma^2 + c sigma + d (12); the four conditions q_d(0) = q0,
qdot_d(0) = qdot0, qdot_d(T) = 0, qddot_d(T) = 0 are imposed on the derivatives *in t*
and solved for a, b, c, d. Then q_f = q_d(T), qddot_0 = qddot_d(0), u(t) = qddot_d(t) on
[0, T] (15), the peak |u| over [0, T] (u is affine in t), and the minimum time scale k
with the peak of the plan over k T equal to A_max (16), for the worst joint i*, whose
|qdot0| and A_max the symbols then denote.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

q0 = sp.Symbol("q0", real=True)
qdot0 = sp.Symbol("qdot0", real=True)
T = sp.Symbol("T", positive=True)
t = sp.Symbol("t", nonnegative=True)
A_max = sp.Symbol("A_max", positive=True)
k = sp.Symbol("k", positive=True)

SYMBOLS: dict[str, sp.Symbol] = {s.name: s for s in (q0, qdot0, T, t, A_max)}
"""The symbols of exercise 2's quantities, by name."""


@cache
def derive() -> dict[str, sp.Expr | sp.Matrix]:
    """Coefficients (a, b, c, d), q_d(t), q_f, qddot_0, u(t), k."""
    a, b, c, d = sp.symbols("a b c d")
    sigma = t / T
    q = a * sigma**3 + b * sigma**2 + c * sigma + d
    qd, qdd = sp.diff(q, t), sp.diff(q, t, 2)
    sol = sp.solve([q.subs(t, 0) - q0, qd.subs(t, 0) - qdot0, qd.subs(t, T), qdd.subs(t, T)],
                   [a, b, c, d], dict=True)[0]
    q_d = sp.expand(q.subs(sol))
    u = sp.factor(sp.diff(q_d, t, 2))
    assert sp.simplify(u.subs(t, T)) == 0  # affine in t and zero at T: the peak is at t = 0
    peak = sp.Abs(u.subs(t, 0))
    ks = sp.solve(sp.Eq(peak.subs(T, k * T), A_max), k)
    if len(ks) != 1:
        raise ValueError(f"expected one time scale k, got {ks}")
    return {
        "coefficients": sp.Matrix([sol[a], sol[b], sol[c], sol[d]]),
        "q_d": q_d,
        "q_f": sp.factor(q_d.subs(t, T)).expand(),
        "qddot_0": sp.factor(u.subs(t, 0)),
        "u": u,
        "peak": peak,
        "k": ks[0],
    }
