"""Files written whole or not at all: a temporary file beside the target, then renamed.

A reader (another process, the next run) sees the old file or the new one, never half of
one; an interrupted write (Ctrl-C, a full disk) leaves no temporary behind. The rename is
atomic because the temporary is in the target's folder (the same filesystem).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def replacing(path: str | Path, *, suffix: str = "") -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed onto ``path`` when the block ends.

    Its folder is created. The temporary is hidden (``.<name>.<pid>-<token>.tmp<suffix>``),
    unique to the process and the call, so that writers of the same file in parallel do
    not meet; ``suffix`` is for writers that choose the format by it (``.npz``, ``.png``).
    The block writes the temporary by any means; when the block raises, the temporary is
    removed and ``path`` left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all; returns ``path``."""
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all; returns ``path``."""
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
