"""The on-disk cache of derivations, one JSON file per robot description.

The key hashes the description, the source of the derivation (sim/symbolic/derive.py)
and sympy's version, so that changing any of them derives anew. The file is the object
``testbed derive MODEL --json`` prints: every quantity as a sympy-parsable string.

Folder: $TESTBED_CACHE_DIR if set, else $XDG_CACHE_HOME/testbed, else
~/.cache/testbed; derivations go in its ``symbolic/`` subfolder. A folder that cannot
be written is not an error: the derivation is then simply not cached.

The same folder keeps two more kinds of entry, each under a key that hashes what it
depends on (``source_key``): the errata facts of sim.symbolic.printed (a pickle, keyed by
the source of the modules that compute them, the robot descriptions and the versions of
sympy, numpy and Python) and the formula images of the report (PNG files, keyed by
their text and matplotlib's version). A missing, stale or unreadable entry is computed
anew; the cache is the user's own folder, read only by the user's own processes.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import sympy as sp

import sim.symbolic.derive as _derive
from sim import atomic_files
from sim.symbolic.description import RobotDescription

ENV = "TESTBED_CACHE_DIR"


def cache_dir() -> Path:
    """The folder of cached derivations."""
    root = os.environ.get(ENV)
    if root:
        return Path(root) / "symbolic"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "testbed" / "symbolic"


def key(desc: RobotDescription) -> str:
    """Cache key of ``desc``: description, derivation source and sympy version."""
    h = hashlib.sha256()
    h.update(desc.digest().encode())
    h.update(Path(_derive.__file__).read_bytes())
    h.update(sp.__version__.encode())
    return h.hexdigest()[:32]


def path_of(desc: RobotDescription) -> Path:
    """Where the derivation of ``desc`` is cached."""
    return cache_dir() / f"{desc.name}-{key(desc)}.json"


def source_key(files: list[Path], extra: list[str]) -> str:
    """A key of the contents of ``files`` (in the order given) and the strings ``extra``."""
    h = hashlib.sha256()
    for path in files:
        h.update(path.name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    for text in extra:
        h.update(text.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def read_bytes(path: Path) -> bytes | None:
    """The bytes of a cache entry, or None (missing or unreadable)."""
    try:
        return path.read_bytes()
    except OSError:
        return None


def write_bytes(path: Path, data: bytes) -> Path | None:
    """Write a cache entry atomically; None when the folder cannot be written."""
    try:
        atomic_files.write_bytes(path, data)
    except OSError:
        return None
    return path


def to_json(d: _derive.Derivation) -> dict[str, Any]:
    """The derivation as plain data: strings that sympy parses back (``sympify``)."""
    quantities: dict[str, Any] = {}
    shapes: dict[str, list[int]] = {}
    for name, value in d.quantities.items():
        if isinstance(value, sp.MatrixBase):
            shapes[name] = list(value.shape)
            if 1 in value.shape:
                quantities[name] = [str(e) for e in value]
            else:
                quantities[name] = [[str(e) for e in row] for row in value.tolist()]
        else:
            quantities[name] = str(value)
    return {"model": d.model, "digest": d.digest, "symbols": d.symbols.names,
            "inputs": {k: list(_derive.inputs_of(k)) for k in d.quantities},
            "shapes": shapes, "quantities": quantities}


def from_json(obj: dict[str, Any], desc: RobotDescription) -> _derive.Derivation:
    """A Derivation read back from ``to_json``'s object."""
    s = _derive.symbols_of(desc)
    table = s.table
    quantities: dict[str, _derive.Quantity] = {}
    for name, value in obj["quantities"].items():
        if name in obj["shapes"]:
            rows, cols = obj["shapes"][name]
            flat = [e for row in value for e in row] if rows > 1 and cols > 1 else value
            quantities[name] = sp.Matrix(rows, cols, [sp.sympify(e, locals=table) for e in flat])
        else:
            quantities[name] = sp.sympify(value, locals=table)
    return _derive.Derivation(model=obj["model"], digest=obj["digest"], symbols=s,
                              quantities=quantities)


def load(desc: RobotDescription) -> _derive.Derivation | None:
    """The cached derivation of ``desc``, or None (missing or unreadable)."""
    path = path_of(desc)
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
        return from_json(obj, desc)
    except (OSError, ValueError, KeyError, TypeError, sp.SympifyError):
        return None


def store(d: _derive.Derivation, desc: RobotDescription) -> Path | None:
    """Write ``d`` to the cache (atomically); None when the folder cannot be written."""
    path = path_of(desc)
    try:
        atomic_files.write_text(path, json.dumps(to_json(d)))
    except OSError:
        return None
    return path
