"""Kinematics and dynamics of a robot description, derived with sympy.

From the chain alone: the frames of the bodies in the plane, the centres of mass, then

- p(q) of each named point and J(q) = dp/dq of the end effector P;
- M(q) from the kinetic energy, T = 1/2 sum_i (m_i |v_ci|^2 + I_i w_i^2) = 1/2 qdot^T M qdot;
- c(q, qdot) from the Christoffel symbols of M,
  c_i = sum_jk 1/2 (dm_ij/dq_k + dm_ik/dq_j - dm_jk/dq_i) qdot_j qdot_k;
- g(q) = (dU/dq)^T with U = g0 sum_i m_i y_ci.

For a robot with a line constraint (exercise 3), also h(q) = k(f(q)) (18)-(19), A = dh/dq
(20), Adot = d/dt A, D (21), [E F] = [A; D]^-1, the scalars of the reduced dynamics (23)
and of the multiplier (24), vdot of (23), lambda of (24), the law (25), the inverse
kinematics at A, and vdot_d = D qddot_d for both timing laws on the segment.

Trigonometric products are reduced exactly (each sin^2 q_i replaced by 1 - cos^2 q_i on
the expanded polynomial in cos q_i, sin q_i), which is fast; trigsimp then folds angle
sums back (cos(q2 + q3)).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from sim.symbolic.description import RobotDescription

# sympy's own annotations are partial: expressions and matrices are typed loosely here.
Expr = Any  # a sympy expression
Quantity = Any  # a sympy expression or Matrix

# The input kinds a quantity's callable takes, in this order (see sim.symbolic.functions).
KINDS = ("q", "qdot", "tau", "vdot", "t", "T")

# Inputs of each quantity (besides the parameters).
INPUTS: dict[str, tuple[str, ...]] = {
    "p": ("q",), "J": ("q",), "M": ("q",), "c": ("q", "qdot"), "g": ("q",),
    "h": ("q",), "A": ("q",), "Adot": ("q", "qdot"), "D": (), "E": ("q",), "F": ("q",),
    "FtMF": ("q",), "FtMEAdotF": ("q", "qdot"), "EtMF": ("q",), "EtMEAdotF": ("q", "qdot"),
    "MF": ("q",), "MEAdot": ("q", "qdot"),
    "vdot": ("q", "qdot", "tau"), "lambda": ("q", "qdot", "tau"),
    "tau": ("q", "qdot", "vdot"), "q0": (),
    "q2_d_path_cubic": ("t", "T"), "v_d_path_cubic": ("t", "T"), "vdot_d_path_cubic": ("t", "T"),
    "q2_d_q2_cubic": ("t", "T"), "v_d_q2_cubic": ("t", "T"), "vdot_d_q2_cubic": ("t", "T"),
    "tau_0_path_cubic": ("T",), "tau_0_q2_cubic": ("T",),
}
TIMING_LAWS = ("path_cubic", "q2_cubic")


def inputs_of(name: str) -> tuple[str, ...]:
    """Inputs of quantity ``name``; a point ``p_<X>`` or centre of mass ``pc_<body>`` takes q."""
    return INPUTS.get(name, ("q",) if name.startswith(("p_", "pc_")) else ())


@dataclass(frozen=True)
class Symbols:
    """The sympy symbols of a robot: coordinates, inputs and the exam's parameters."""

    q: tuple[sp.Symbol, ...]
    qdot: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    vdot: sp.Symbol
    t: sp.Symbol
    T: sp.Symbol
    params: tuple[sp.Symbol, ...]

    def of_kind(self, kind: str) -> tuple[sp.Symbol, ...]:
        """The symbols of one input kind (a tuple, also for the scalars)."""
        value = getattr(self, kind)
        return value if isinstance(value, tuple) else (value,)

    @property
    def table(self) -> dict[str, sp.Symbol]:
        """Every symbol by name."""
        out: dict[str, sp.Symbol] = {}
        for kind in (*KINDS, "params"):
            out.update({s.name: s for s in self.of_kind(kind)})
        return out

    @property
    def names(self) -> list[str]:
        """All names, coordinates first, then inputs, then the parameters."""
        return list(self.table)


def symbols_of(desc: RobotDescription) -> Symbols:
    """The symbols of ``desc`` with their assumptions (q real, lengths positive...)."""
    n = desc.n
    q = tuple(sp.Symbol(j.name, real=True) for j in desc.joints)
    return Symbols(
        q=q,
        qdot=tuple(sp.Symbol(f"qdot{i + 1}", real=True) for i in range(n)),
        tau=tuple(sp.Symbol(f"tau{i + 1}", real=True) for i in range(n)),
        vdot=sp.Symbol("vdot", real=True),
        t=sp.Symbol("t", nonnegative=True),
        T=sp.Symbol("T", positive=True),
        params=tuple(sp.Symbol(p.name, **{p.assumption: True}) for p in desc.params),
    )


@dataclass
class Derivation:
    """The derived quantities of one robot.

    Attributes:
        model: the robot's name.
        digest: the cache key of the description it was derived from.
        symbols: its symbols.
        quantities: name -> sympy expression or Matrix (see INPUTS for their inputs).
        seconds: wall time of the derivation [s] (of the load when ``cached``).
        cached: True when read from the cache.
    """

    model: str
    digest: str
    symbols: Symbols
    quantities: dict[str, Quantity] = field(default_factory=dict)
    seconds: float = 0.0
    cached: bool = False

    def __getitem__(self, name: str) -> Quantity:
        return self.quantities[name]


# --- exact trigonometric reduction --------------------------------------------------


def reduce_trig(expr: Expr, q: Iterable[sp.Symbol]) -> Expr:
    """``expr`` with sin^2 q_i = 1 - cos^2 q_i applied until no sin q_i is squared.

    On the expanded polynomial in cos q_i, sin q_i (angle sums expanded first) this is a
    normal form: two expressions equal as functions have the same reduction.
    """
    q = tuple(q)
    if not q:
        return sp.expand(expr)
    C = sp.symbols(f"_C0:{len(q)}")
    S = sp.symbols(f"_S0:{len(q)}")
    e = sp.expand(sp.expand_trig(sp.expand(expr)))
    rep: dict[Expr, Expr] = {sp.cos(qi): ci for qi, ci in zip(q, C, strict=True)}
    rep.update({sp.sin(qi): si for qi, si in zip(q, S, strict=True)})
    e = e.xreplace(rep)
    if not e.free_symbols & set(C + S):
        return e.xreplace({ci: sp.cos(qi) for qi, ci in zip(q, C, strict=True)})
    poly = sp.Poly(e, *S, *C)
    n = len(q)
    out: Expr = sp.Integer(0)
    for mon, coef in poly.terms():
        term = coef
        for i in range(n):
            ks, kc = mon[i], mon[n + i]
            term *= (1 - C[i] ** 2) ** (ks // 2) * S[i] ** (ks % 2) * C[i] ** kc
        out += term
    back: dict[Expr, Expr] = {ci: sp.cos(qi) for qi, ci in zip(q, C, strict=True)}
    back.update({si: sp.sin(qi) for qi, si in zip(q, S, strict=True)})
    return sp.expand(out).xreplace(back)


def tidy(expr: Expr, q: Iterable[sp.Symbol]) -> Expr:
    """Reduced, then angle sums folded back: the form that is stored and printed."""
    return sp.trigsimp(reduce_trig(expr, q))


def _mat(entries: Iterable[Expr], rows: int, cols: int) -> sp.Matrix:
    return sp.Matrix(rows, cols, list(entries))


# --- the free robot ------------------------------------------------------------------


def _parse(s: str, table: dict[str, sp.Symbol]) -> Expr:
    return sp.sympify(s, locals=table)


def _rot(theta: Expr) -> sp.Matrix:
    c, s = sp.cos(theta), sp.sin(theta)
    return sp.Matrix([[c, -s], [s, c]])


def _planar(desc: RobotDescription, vec: Iterable[float] | Iterable[Expr]) -> tuple[Expr, Expr, Expr]:
    """(u, v, w): the components along the plane's two axes and its normal."""
    axes = {"x": 0, "y": 1, "z": 2}
    v = list(vec)
    e1, e2 = axes[desc.plane[0]], axes[desc.plane[1]]
    normal = ({0, 1, 2} - {e1, e2}).pop()
    # The normal's orientation: e1 x e2 (x, y -> +z; x, z -> -y).
    sign = 1 if (e1, e2, normal) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1
    return v[e1], v[e2], sign * v[normal]


def derive_free(desc: RobotDescription, s: Symbols) -> dict[str, Quantity]:
    """p, J, M, c, g and the named points of the unconstrained robot."""
    table = s.table
    n = desc.n
    q = list(s.q)
    theta: Expr = sp.Integer(0)
    origin = sp.zeros(2, 1)
    frames: dict[str, tuple[Expr, sp.Matrix]] = {}
    M = sp.zeros(n, n)
    U: Expr = sp.Integer(0)
    coms: dict[str, sp.Matrix] = {}
    i = 0
    for body in desc.bodies:
        pu, pv, pw = _planar(desc, [_parse(x, table) for x in body.pos])
        if pw != 0:
            raise ValueError(f"{desc.name}: body {body.name}: pos out of the plane")
        origin = origin + _rot(theta) * sp.Matrix([pu, pv])
        if body.joint is not None:
            au, av, aw = _planar(desc, body.joint.axis)
            if body.joint.type == "revolute":
                if (au, av) != (0, 0) or abs(aw) != 1:
                    raise ValueError(f"{desc.name}: joint {body.joint.name}: axis not normal to the plane")
                theta = theta + int(aw) * q[i]
            elif body.joint.type == "prismatic":
                if aw != 0:
                    raise ValueError(f"{desc.name}: joint {body.joint.name}: axis out of the plane")
                origin = origin + _rot(theta) * sp.Matrix([sp.nsimplify(au), sp.nsimplify(av)]) * q[i]
            else:
                raise ValueError(f"{desc.name}: joint {body.joint.name}: unknown type {body.joint.type!r}")
            i += 1
        frames[body.name] = (theta, origin)
        cu, cv, _ = _planar(desc, [_parse(x, table) for x in body.com])
        com = origin + _rot(theta) * sp.Matrix([cu, cv])
        coms[body.name] = com
        mass, inertia = _parse(body.mass, table), _parse(body.inertia, table)
        Jc = com.jacobian(q)  # (2, n)
        Jw = sp.Matrix([[sp.diff(theta, qk) for qk in q]])  # (1, n)
        M += mass * Jc.T * Jc + inertia * Jw.T * Jw
        if desc.gravity is not None:
            U += mass * table[desc.gravity] * com[1]
    out: dict[str, Quantity] = {}
    for k, point in enumerate(desc.points):
        th, o = frames[point.body]
        pu, pv, _ = _planar(desc, [_parse(x, table) for x in point.pos])
        # Positions are linear in sin and cos of the accumulated angles: no reduction needed.
        p = (o + _rot(th) * sp.Matrix([pu, pv])).applyfunc(sp.expand)
        out[f"p_{point.name}"] = p
        if k == 0:
            out["p"] = p
            out["J"] = p.jacobian(q).applyfunc(sp.expand)
    for name, com in coms.items():  # centres of mass, for the kinetic energy's terms
        out[f"pc_{name}"] = com.applyfunc(sp.expand)
    Ms = sp.zeros(n, n)
    for a in range(n):
        for b in range(a, n):
            Ms[a, b] = Ms[b, a] = tidy(M[a, b], q)
    out["M"] = Ms
    dM = [Ms.diff(qk) for qk in q]
    c = []
    for a in range(n):
        acc: Expr = sp.Integer(0)
        for j in range(n):
            for k in range(n):
                gamma = (dM[k][a, j] + dM[j][a, k] - dM[a][j, k]) / 2
                acc += gamma * s.qdot[j] * s.qdot[k]
        # dM/dq is linear in the sines of the folded angles: expanding suffices.
        c.append(sp.expand(acc))
    out["c"] = _mat(c, n, 1)
    out["g"] = _mat((sp.expand(sp.diff(U, qk)) for qk in q), n, 1)
    return out


# --- the constrained robot (exercise 3) ------------------------------------------------


def _linear_root(expr: Expr, x: sp.Symbol) -> Expr:
    """The root of ``expr`` = 0, which is affine in ``x``."""
    a = sp.diff(expr, x)
    if a.has(x):
        raise ValueError(f"expected an expression affine in {x}, got {expr}")
    return sp.factor_terms(-expr.subs(x, 0) / a)


def derive_constrained(desc: RobotDescription, s: Symbols, free: dict[str, Quantity]) -> dict[str, Quantity]:
    """h, A, Adot, D, E, F, the scalars of (23)-(24), vdot, lambda, the law, q0, vdot_d."""
    con = desc.constraint
    assert con is not None
    table = s.table
    qdot = sp.Matrix(s.qdot)
    n = desc.n
    xA, yA = (_parse(x, table) for x in con.a)
    xB, yB = (_parse(x, table) for x in con.b)
    p = free[f"p_{con.point}"]
    assert isinstance(p, sp.Matrix)
    M, c, g = free["M"], free["c"], free["g"]
    assert isinstance(M, sp.Matrix) and isinstance(c, sp.Matrix) and isinstance(g, sp.Matrix)
    # (18)-(19): h(q) = k(f(q)).
    h = (p[1] - yB) / (yA - yB) - (p[0] - xB) / (xA - xB)
    A = sp.Matrix([[sp.diff(h, qk) for qk in s.q]])  # (1, n), (20)
    Adot = (A.jacobian(s.q) * qdot).T  # (1, n): d/dt A(q) = sum_k dA/dq_k qdot_k
    D = sp.Matrix([[_parse(x, table) for x in con.D]])  # (1, n), (21)
    AD = sp.Matrix.vstack(A, D)
    det = sp.factor(reduce_trig(AD.det(), s.q))  # 1 for the exam's D
    EF = (AD.adjugate() / det).applyfunc(sp.factor)  # (n, n) = [E F]
    E, F = EF[:, 0], EF[:, 1]
    v = (D * qdot)[0]
    tau = sp.Matrix(s.tau)
    FtMF = (F.T * M * F)[0]
    FtME = (F.T * M * E)[0]
    AdotF = (Adot * F)[0]
    EtMF = (E.T * M * F)[0]
    EtME = (E.T * M * E)[0]
    out: dict[str, Quantity] = {
        "h": h, "A": A, "Adot": Adot, "D": D, "E": E, "F": F,
        "FtMF": FtMF, "FtMEAdotF": FtME * AdotF, "EtMF": EtMF, "EtMEAdotF": EtME * AdotF,
        "MF": M * F, "MEAdot": M * E * Adot,
    }
    # (23) solved for vdot, and (24) with that vdot.
    vdot = ((F.T * (tau - c - g))[0] + FtME * AdotF * v) / FtMF
    lam = EtMF * vdot - EtME * AdotF * v + (E.T * (c + g - tau))[0]
    out["vdot"] = vdot
    out["lambda"] = lam
    # (25) with lambda_d = 0: tau = M F vdot_d + c + g - M E Adot qdot.
    out["tau"] = M * F * s.vdot + c + g - M * E * (Adot * qdot)[0]
    # Inverse kinematics at A on the branch q2 = +arccos(x_A / L), then q1 from y.
    if n != 2:
        raise ValueError(f"{desc.name}: the segment task is derived for 2 joints, got {n}")
    q1, q2 = s.q
    q2_of_x = [r for r in sp.solve(p[0] - sp.Symbol("_x", real=True), q2, simplify=False,
                                   check=False) if not r.could_extract_minus_sign()]
    if len(q2_of_x) != 1:
        raise ValueError(f"{desc.name}: no unique branch q2(x) of the inverse kinematics")
    q2x = q2_of_x[0]

    def ik(x: Expr, y: Expr) -> tuple[Expr, Expr]:
        b = q2x.subs(sp.Symbol("_x", real=True), x)
        return _linear_root(p[1].subs(q2, b) - y, q1), b

    out["q0"] = sp.Matrix(ik(xA, yA))
    # Timing laws on the segment: P along the line from A to B in T (rest to rest).
    t, T = s.t, s.T
    sigma = 3 * (t / T) ** 2 - 2 * (t / T) ** 3
    delta = sp.sqrt((xA - xB) ** 2 + (yA - yB) ** 2)
    s_d = delta * sigma
    x_d = xA + s_d * (xB - xA) / delta
    y_d = yA + s_d * (yB - yA) / delta
    laws = {"path_cubic": ik(x_d, y_d)}
    q2A, q2B = out["q0"][1], ik(xB, yB)[1]
    q2_d = q2A + (q2B - q2A) * sigma
    q1_d = _linear_root(h.subs(q2, q2_d), q1)
    laws["q2_cubic"] = (q1_d, q2_d)
    inside = sp.And(t >= 0, t <= T)
    for name, (a, b) in laws.items():
        qd = sp.Matrix([a, b])
        v_d = (D * qd.diff(t))[0]
        vdot_d = sp.diff(v_d, t)
        out[f"q2_d_{name}"] = sp.Piecewise((b, inside), (b.subs(t, 0), t < 0), (b.subs(t, T), True))
        out[f"v_d_{name}"] = sp.Piecewise((v_d, inside), (0, True))
        out[f"vdot_d_{name}"] = sp.Piecewise((vdot_d, inside), (0, True))
        # (26): tau_0 = M(q0) F(q0) vdot_d(0) + g(q0), at rest.
        at0 = dict(zip(s.q, out["q0"], strict=True))
        vd0 = vdot_d.subs(t, 0)
        out[f"tau_0_{name}"] = (M * F * vd0 + g).subs(at0)
    return out


def derive_cold(desc: RobotDescription, digest: str = "") -> Derivation:
    """Derive every quantity of ``desc`` (no cache)."""
    t0 = time.perf_counter()
    s = symbols_of(desc)
    quantities = derive_free(desc, s)
    if desc.constraint is not None:
        quantities.update(derive_constrained(desc, s, quantities))
    return Derivation(model=desc.name, digest=digest, symbols=s, quantities=quantities,
                      seconds=time.perf_counter() - t0)
