"""The paper's label grammar: ``kC`` (k×k conv), ``nF`` (n-unit dense), ``pP`` pooling suffix;
the letters and what each allows are :data:`.layer_kinds.LAYER_KINDS`'s."""

from __future__ import annotations

import re
from dataclasses import dataclass

from .layer_kinds import LAYER_KINDS, LayerKind, grammar_text

_LABEL = re.compile(
    r"^(?P<size>[1-9][0-9]*)(?P<kind>[" + "".join(LAYER_KINDS) + r"])(?:(?P<pool>[1-9][0-9]*)P)?$"
)
MAX_POOL = 16384


@dataclass(frozen=True, order=True)
class Label:
    """A parsed label: kernel or units, its kind's letter, the pooling factor of its data."""

    kind: str
    size: int
    pool: int = 1

    @property
    def layer_kind(self) -> LayerKind:
        """The kind the letter names."""
        return LAYER_KINDS[self.kind]

    def __str__(self) -> str:
        suffix = f"{self.pool}P" if self.pool != 1 else ""
        return f"{self.size}{self.kind}{suffix}"


def parse_label(text: str) -> Label:
    """Parse ``3C``, ``3C8P`` or ``30F``; raise ``ValueError`` with a plain sentence otherwise."""
    match = _LABEL.match(text.strip()) if len(text) <= 40 else None
    if len(text) > 40:  # no label is this long; do not echo a whole file into the message
        text = text[:39] + "…"
    if match is None:
        raise ValueError(f"unknown label '{text}': expected {grammar_text()}")
    kind = LAYER_KINDS[match["kind"]]
    size = int(match["size"])
    pool = int(match["pool"] or 1)
    if not kind.maps and match["pool"] is not None:
        raise ValueError(
            f"label '{text}' puts a pooling suffix on a {kind.noun} layer; "
            f"an {kind.letter} layer has no P (its output is not a map)"
        )
    if size > kind.max_size or pool > MAX_POOL:
        raise ValueError(
            f"label '{text}' is out of range (kernel ≤ 255, units ≤ 10^8, pool ≤ {MAX_POOL})"
        )
    if kind.maps and size % 2 == 0:
        letter = kind.letter
        raise ValueError(
            f"label '{text}' has an even kernel; 'same' padding needs an odd kernel "
            f"(1{letter}, 3{letter}, 5{letter}, …)"
        )
    return Label(kind.letter, size, pool)


def suggest_label(text: str) -> str | None:
    """The label a wrongly cased or spaced one means (``3c2p`` → ``3C2P``), or None."""
    if len(text) > 40:
        return None
    try:
        label = str(parse_label("".join(text.split()).upper()))
    except ValueError:
        return None
    return label if label != text else None
