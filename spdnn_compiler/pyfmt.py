"""Format Python literals and calls so that ``ruff format`` leaves them alone.

A construct stays on one line when it fits in ``WIDTH`` columns (trailing comment included);
otherwise it is expanded one item per line with a trailing comma (ruff's "magic trailing comma"),
which ruff keeps expanded at any line length. So the emitted file is stable under ruff for any
configured line length of ``WIDTH`` or more.
"""

from __future__ import annotations

from .escape import py_string

WIDTH = 79
Literal = str | int | float | bool | None | tuple["Literal", ...]


def literal(value: Literal, indent: int, prefix: str = "", suffix: str = "") -> list[str]:
    """Lines spelling ``value`` at ``indent`` spaces, after ``prefix`` and before ``suffix``."""
    pad = " " * indent
    flat = f"{pad}{prefix}{_flat(value)}{suffix}"
    if len(flat) <= WIDTH or not isinstance(value, tuple) or not value:
        return [flat]
    lines = [f"{pad}{prefix}("]
    for item in value:
        lines.extend(literal(item, indent + 4, suffix=","))
    lines.append(f"{pad}){suffix}")
    return lines


def call(target: str, func: str, args: list[str], indent: int, comment: str = "") -> list[str]:
    """Lines for ``target = func(args...)  # comment``; args are already-formatted snippets.

    The call stays on one line when it fits; the comment follows it when both fit, else it goes
    on the line above. Only a call too long for one line is expanded, one argument per line."""
    pad = " " * indent
    tail = f"  # {comment}" if comment else ""
    code = f"{pad}{target} = {func}({', '.join(args)})"
    if "\n" not in code:
        if len(code + tail) <= WIDTH:
            return [code + tail]
        if len(code) <= WIDTH:  # a short call stays on one line, under its comment
            return [f"{pad}# {comment}", code] if comment else [code]
    lines = [f"{pad}{target} = {func}("]
    lines.extend(f"{pad}    {arg}," for arg in args)
    lines.append(f"{pad}){tail}")
    return lines


def name_list(names: list[str], indent: int) -> str:
    """A list of names on one line if it fits at ``indent``, else one name per line."""
    flat = f"[{', '.join(names)}]"
    if indent + len(flat) + 1 <= WIDTH:
        return flat
    pad = " " * (indent + 4)
    return "[\n" + "".join(f"{pad}{n},\n" for n in names) + " " * indent + "]"


def _flat(value: Literal) -> str:
    """One-line repr with double quotes, as ruff writes strings (any text, escaped)."""
    if isinstance(value, tuple):
        inner = ", ".join(_flat(v) for v in value)
        return f"({inner},)" if len(value) == 1 else f"({inner})"
    if isinstance(value, str):
        return py_string(value)
    return repr(value)
