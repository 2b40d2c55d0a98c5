"""Symbolic kinematics and dynamics (sympy), derived from robot descriptions.

``derive("rpr")`` gives the sympy forms of p(q), J(q), M(q), c(q, qdot), g(q) (and, for
the constrained ``pr_segment``, h, A, Adot, D, E, F, the reduced dynamics (23), lambda
(24), the law (25), q0 and vdot_d of both timing laws), in the exam's symbols. The first
derivation of a description is cached on disk (sim.symbolic.cache); within a process
each robot is derived or loaded once. ``functions("rpr")`` lambdifies them.
"""

from __future__ import annotations

import time

import sim.symbolic.cache as cache
from sim.symbolic.derive import Derivation, derive_cold
from sim.symbolic.description import DESCRIPTIONS, RobotDescription, description
from sim.symbolic.functions import Functions

__all__ = ["DESCRIPTIONS", "Derivation", "Functions", "RobotDescription", "derive",
           "description", "functions"]

_MEMO: dict[str, Derivation] = {}
_FUNCTIONS: dict[str, Functions] = {}


def derive(model: str | RobotDescription, *, use_cache: bool = True) -> Derivation:
    """The derivation of robot ``model`` (a name of DESCRIPTIONS or a description).

    Args:
        model: robot name or description.
        use_cache: read and write the on-disk cache (and this process's memo).

    Raises:
        ScenarioError: unknown robot name (key ``model``).
    """
    desc = description(model) if isinstance(model, str) else model
    key = cache.key(desc)
    memo_key = f"{cache.cache_dir()}:{key}"
    if use_cache and memo_key in _MEMO:
        return _MEMO[memo_key]
    t0 = time.perf_counter()
    d = cache.load(desc) if use_cache else None
    if d is not None:
        d.cached = True
        d.seconds = time.perf_counter() - t0
    else:
        d = derive_cold(desc, key)
        if use_cache:
            cache.store(d, desc)
    if use_cache:
        _MEMO[memo_key] = d
    return d


def functions(model: str | RobotDescription) -> Functions:
    """The derived quantities of ``model`` as numeric functions (see sim.symbolic.functions)."""
    desc = description(model) if isinstance(model, str) else model
    memo_key = f"{cache.cache_dir()}:{cache.key(desc)}"
    if memo_key not in _FUNCTIONS:
        _FUNCTIONS[memo_key] = Functions(derive(desc), desc)
    return _FUNCTIONS[memo_key]
