"""The derived quantities as numeric functions (sympy.lambdify), for checks.

``functions("pr_segment").M(q, params)`` evaluates the derived M(q). Each callable takes
its inputs in the order of sim.symbolic.derive.INPUTS, then the parameters:

| quantity | call | returns |
|---|---|---|
| p, p_<X>, J, M, g | f(q, params) | (2,), (2,), (2, n), (n, n), (n,) |
| c | f(q, qdot, params) | (n,) |
| h, A, E, F, D (pr_segment) | f(q, params) (D: f(params)) | scalar, (n,), (n,), (n,), (n,) |
| Adot | f(q, qdot, params) | (n,) |
| vdot, lambda (eq. 23, 24) | f(q, qdot, tau, params) | scalar |
| tau (law 25, lambda_d = 0) | f(q, qdot, vdot_d, params) | (n,) |
| q0 (inverse kinematics at A) | f(params) | (n,) |
| vdot_d_path_cubic, vdot_d_q2_cubic, v_d_..., q2_d_... | f(t, T, params) | scalar |
| tau_0_path_cubic, tau_0_q2_cubic (eq. 26) | f(T, params) | (n,) |

``params`` is the robot's sim.params instance, or a mapping of symbols or fields to
values (missing ones keep the exam's data). These functions are computed from the
robot description alone, by a path that shares no code with sim/analytic or with the
control laws: a check that needs an analytic side independent of a law uses them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp

import sim.symbolic.derive as _derive
from sim.symbolic.description import RobotDescription


class Function:
    """One lambdified quantity: call with its inputs, then the parameters.

    Attributes:
        name: the quantity's name.
        inputs: the input kinds before the parameters ("q", "qdot", "tau", "vdot", "t", "T").
        shape: the result's shape (() for a scalar; vectors are 1-D).
    """

    def __init__(self, name: str, expr: _derive.Quantity, symbols: _derive.Symbols,
                 desc: RobotDescription):
        self.name = name
        self.inputs = _derive.inputs_of(name)
        self._desc = desc
        self._param_names = [p.name for p in desc.params]
        args: list[Any] = []
        for kind in self.inputs:
            syms = symbols.of_kind(kind)
            args.append(list(syms) if kind in ("q", "qdot", "tau") else syms[0])
        args.append(list(symbols.params))
        if isinstance(expr, sp.MatrixBase):
            rows, cols = expr.shape
            self.shape: tuple[int, ...] = (rows * cols,) if 1 in (rows, cols) else (rows, cols)
            body: Any = sp.Matrix(expr).reshape(rows * cols, 1) if 1 in (rows, cols) else expr
        else:
            self.shape = ()
            body = expr
        # Scalars through the math module: its Piecewise is a lazy conditional, so the
        # branch outside [0, T] of a timing law is never evaluated.
        modules = ["math"] if self.shape == () else ["numpy"]
        self._f: Callable[..., Any] = sp.lambdify(args, body, modules=modules, cse=True)

    def __call__(self, *args: Any) -> Any:
        """The quantity at (inputs..., params): a float or an array of ``shape``."""
        if len(args) != len(self.inputs) + 1:
            raise TypeError(f"{self.name}: expected ({', '.join([*self.inputs, 'params'])}), "
                            f"got {len(args)} arguments")
        *inputs, params = args
        values = self._desc.values(params)
        pv = [values[n] for n in self._param_names]
        vals = [np.asarray(x, dtype=float) if k in ("q", "qdot", "tau") else float(x)
                for k, x in zip(self.inputs, inputs, strict=True)]
        out = np.asarray(self._f(*vals, pv), dtype=float)
        if self.shape == ():
            return float(out)
        return out.reshape(self.shape)

    def __repr__(self) -> str:
        return f"<derived {self.name}({', '.join([*self.inputs, 'params'])}) -> {self.shape}>"


class Functions:
    """The lambdified quantities of one robot, as attributes (``fns.M``) or by name.

    Attributes:
        model: the robot's name.
        names: the quantities available.
    """

    def __init__(self, derivation: _derive.Derivation, desc: RobotDescription):
        self.model = derivation.model
        self._derivation = derivation
        self._desc = desc
        self._cache: dict[str, Function] = {}
        self.names = tuple(derivation.quantities)

    def __getitem__(self, name: str) -> Function:
        if name not in self._cache:
            if name not in self._derivation.quantities:
                raise KeyError(f"{self.model} has no derived quantity {name!r}; "
                               f"expected one of {', '.join(self.names)}")
            self._cache[name] = Function(name, self._derivation.quantities[name],
                                         self._derivation.symbols, self._desc)
        return self._cache[name]

    def __getattr__(self, name: str) -> Function:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self[name]
        except KeyError as exc:
            raise AttributeError(str(exc)) from None

    def values(self, params: Any) -> dict[str, float]:
        """The symbol values of ``params`` (see RobotDescription.values)."""
        return self._desc.values(params)
