"""The paper's label grammar: ``kC`` (k×k conv), ``nF`` (n-unit dense), ``pP`` pooling suffix."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

_LIMITS = {"C": 255, "F": 10**8}
_LABEL = re.compile(r"^(?P<size>[1-9][0-9]*)(?P<kind>[CF])(?:(?P<pool>[1-9][0-9]*)P)?$")


@dataclass(frozen=True, order=True)
class Label:
    """A parsed label: conv kernel or dense units, and the pooling factor of the data it sees."""

    kind: Literal["C", "F"]
    size: int
    pool: int = 1

    @property
    def is_conv(self) -> bool:
        """True for a convolution (``kC``)."""
        return self.kind == "C"

    def __str__(self) -> str:
        suffix = f"{self.pool}P" if self.pool != 1 else ""
        return f"{self.size}{self.kind}{suffix}"


def parse_label(text: str) -> Label:
    """Parse ``3C``, ``3C8P`` or ``30F``; raise ``ValueError`` with a plain sentence otherwise."""
    match = _LABEL.match(text.strip()) if len(text) <= 40 else None
    if len(text) > 40:  # no label is this long; do not echo a whole file into the message
        text = text[:39] + "…"
    if match is None:
        raise ValueError(
            f"unknown label '{text}': expected kC, kCpP or nF, such as 3C, 3C2P or 30F"
        )
    kind = match["kind"]
    size = int(match["size"])
    pool = int(match["pool"] or 1)
    if kind == "F" and match["pool"] is not None:
        raise ValueError(
            f"label '{text}' puts a pooling suffix on a fully connected layer; "
            "an F layer has no P (its output is not a map)"
        )
    if size > _LIMITS[kind] or pool > 16384:
        raise ValueError(
            f"label '{text}' is out of range (kernel ≤ 255, units ≤ 10^8, pool ≤ 16384)"
        )
    if kind == "C" and size % 2 == 0:
        raise ValueError(
            f"label '{text}' has an even kernel; 'same' padding needs an odd kernel (1C, 3C, 5C, …)"
        )
    return Label(kind, size, pool)  # type: ignore[arg-type]
