"""Outside text (names, ids, paths, options) made safe for each place it is written to.

Every text that comes from a user (spec names and ids, file and folder names, command options)
reaches emitted Python source only through one of these functions, one per context: a string
literal, a comment, a docstring or an identifier. The figures use :func:`visible` the same way
(see ``render/style.py``). None of them ever fails: hostile text is spelled out, not refused.
"""

from __future__ import annotations

import hashlib
import keyword
import re

_ASCII_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _escaped_char(char: str) -> str:
    """``\\xNN``, ``\\uNNNN`` or ``\\UNNNNNNNN`` for one character (lower-case hex)."""
    code = ord(char)
    if code <= 0xFF:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code <= 0xFFFF else f"\\U{code:08x}"


def visible(text: str) -> str:
    """``text`` on one line: every non-printable character (line and paragraph separators,
    control and format characters, lone surrogates) spelled as a Python escape; the rest as is."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else _escaped_char(c) for c in text)


def _string_body(text: str) -> str:
    """The inside of a double-quoted Python string literal whose value is ``text``."""
    out = []
    for char in text:
        if char in '\\"':
            out.append("\\" + char)
        elif char.isprintable():
            out.append(char)
        else:
            out.append(_escaped_char(char))
    return "".join(out)


def py_string(text: str) -> str:
    """A double-quoted Python string literal (as ruff writes them) whose value is ``text``."""
    return f'"{_string_body(text)}"'


def py_comment(text: str) -> str:
    """Text for after a ``#``: one line, so nothing after the ``#`` can become code."""
    return visible(text)


def py_docstring(text: str) -> str:
    """Text for inside a ``\"\"\"`` docstring whose value is ``text``: quotes and backslashes
    escaped, so the docstring cannot be closed early, and on one line."""
    return _string_body(text)


def py_identifier(text: str, reserved: frozenset[str] = frozenset()) -> str:
    """``text`` if it is an ASCII identifier that is no keyword and not ``reserved``; else a
    name made of its letters and a digest of the whole text (stable and distinct)."""
    if _ASCII_NAME.fullmatch(text) and not keyword.iskeyword(text) and text not in reserved:
        return text
    stem = re.sub(r"[^A-Za-z0-9_]", "", text)[:24]
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:10]
    return f"_{stem}_{digest}"


__all__ = ["py_comment", "py_docstring", "py_identifier", "py_string", "visible"]
