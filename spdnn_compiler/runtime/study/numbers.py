"""The range of the numbers of a JSON document a study reads: what :func:`json.loads` accepts
but no study writes (an integer of 61 digits, ``Infinity``) is refused before the fields are
validated, so that no later conversion (float, numpy, a chart) overflows."""

from __future__ import annotations

import math
from typing import Any

MAX_INT = 2**53  # JSON integers beyond this are no count of a study (nor exact as a float)


def where(loc: tuple[Any, ...]) -> str:
    """A data path as dotted text."""
    return ".".join(str(p) for p in loc) or "(top level)"


def number_problem(data: Any) -> str | None:
    """Where the document holds a number no study writes, in words, or None: an integer
    beyond ±2**53 (such as 10**60, which no float holds exactly and 10**400, which none holds
    at all) or a float that is not finite (NaN, Infinity, 1e999)."""
    stack: list[tuple[Any, tuple[Any, ...]]] = [(data, ())]
    while stack:
        value, loc = stack.pop()
        if isinstance(value, dict):
            stack.extend((v, (*loc, k)) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, (*loc, i)) for i, v in enumerate(value))
        elif isinstance(value, bool):
            continue
        elif isinstance(value, int) and abs(value) > MAX_INT:
            digits = len(str(abs(value))) if abs(value) < 10**4000 else "over 4000"
            return (
                f"{where(loc)}: an integer of {digits} digits is out of range (at most "
                f"2**53 = {MAX_INT:,})"
            )
        elif isinstance(value, float) and not math.isfinite(value):
            return f"{where(loc)}: {value} is not a finite number"
    return None
