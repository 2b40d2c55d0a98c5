r"""Law-supplied text made safe to show: one line, printable, length-capped, quoted.

A submitted law controls every string that comes from its process: the text of the
exceptions it raises, the repr of what it returns, the ``file:line`` it reports, even
its file name. Shown as is, a newline in any of them forges a line of the grade table
or a key of a worst-variant file, and an ANSI escape rewrites the teacher's terminal.
So each such string passes through :func:`quote` where the judge puts it into a
message (sim.grading.remote), and every message the outputs show passes through
:func:`one_line` (sim.grading.outputs, sim.grading.gradescope): the first marks where
the law's text starts and ends, the second guarantees one printable line even for a
message that did not come through the first.

Both escape what ``str.isprintable`` refuses (control characters, newlines, the line
and paragraph separators, bidirectional overrides, lone surrogates) as Python escapes
(``\n``, ``\x1b``, ``\u2028``), and cut at a length with the number of characters left
out, so that a law's megabyte of text costs the judge a few hundred characters.
"""

from __future__ import annotations

from typing import Any

QUOTED_LIMIT = 300  # characters of a law's string inside a message
LINE_LIMIT = 1000  # characters of one message line (it may hold a few quoted strings)

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(ch: str) -> str:
    """The escape of one character that is not printable."""
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    if code < 0x100:
        return f"\\x{code:02x}"
    if code < 0x10000:
        return f"\\u{code:04x}"
    return f"\\U{code:08x}"


def _pieces(text: str, limit: int, quotes: bool) -> str:
    """``text`` escaped, cut at ``limit`` characters of output (escapes never split)."""
    out: list[str] = []
    size = 0
    for i, ch in enumerate(text):
        if quotes and ch in '"\\':
            piece = "\\" + ch
        elif ch.isprintable():
            piece = ch
        else:
            piece = _escape(ch)
        if size + len(piece) > limit:
            return "".join(out) + f"... ({len(text) - i} more characters)"
        out.append(piece)
        size += len(piece)
    return "".join(out)


def _as_text(value: Any) -> str:
    if isinstance(value, str):
        return value
    if value is None:
        return ""
    try:
        return repr(value)
    except Exception as exc:  # an object whose repr raises
        return f"<unprintable {type(value).__name__}: {type(exc).__name__}>"


def quote(value: Any, limit: int = QUOTED_LIMIT) -> str:
    r"""A law-supplied string as one quoted, printable line of at most ~``limit`` characters.

    Double quotes and backslashes inside are escaped, so the quotes always mark where the
    law's text ends: ``quote('a"\nb')`` is ``"a\"\nb"``. A value that is not a string is
    shown by its repr (a repr that raises is named, not propagated).
    """
    return f'"{_pieces(_as_text(value), limit, quotes=True)}"'


def one_line(value: Any, limit: int = LINE_LIMIT) -> str:
    """A message as one printable line of at most ~``limit`` characters.

    Unlike :func:`quote` it leaves quotes and backslashes alone, so a message that holds
    quoted strings is unchanged: ``one_line(quote(x)) == quote(x)``.
    """
    return _pieces(_as_text(value), limit, quotes=False)
