"""Figure style: one stable colour per source network (by merge position), text and legend helpers.

Everything here is pure and deterministic: colours come from a fixed table indexed by the
network's position in the merge, and every helper returns plain strings for DOT.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from html import escape

import graphviz

from ..escape import visible
from ..ir import Edge, Graph, Node
from ..layer_kinds import plural
from ..shapes import shape_text

FONT = "Helvetica"
INK = "#333333"  # text and edges shared by several networks
STEP_FILL = "#eeeeee"  # pooling / un-pooling / reshape steps
CONCAT_FILL = "#fff3c4"
SWATCH_W, SWATCH_H = 14, 12  # network tags inside nodes, in points

# Tableau 10 (colour-blind tolerant), then two extras; cycles after twelve networks.
COLOURS: tuple[str, ...] = (
    "#4e79a7",
    "#f28e2b",
    "#e15759",
    "#76b7b2",
    "#59a14f",
    "#edc948",
    "#b07aa1",
    "#ff9da7",
    "#9c755f",
    "#bab0ac",
    "#1f3a93",
    "#8c564b",
)


_PLAIN_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./\-]*")
_PLAIN_STEM = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}")


def html_text(text: str) -> str:
    """Text for an HTML-like label: markup characters escaped, on one line; never markup.
    Backslashes are doubled: dot reads ``\\N`` and the like in HTML text too."""
    return escape(visible(text)).replace("\\", "\\\\")


def dot_text(text: str) -> str:
    """Text for a plain DOT label or attribute: quoted by graphviz as a string (never HTML),
    backslashes doubled so none starts an escape such as ``\\N``, on one line."""
    return graphviz.escape(visible(text))


def dot_id(text: str) -> str:
    """A DOT node or graph name for an IR id: the id itself when it is plain (letters, digits,
    ``_ . / -``), else ``~`` and the hex of its UTF-8 bytes (distinct, no quotes, no ports)."""
    if _PLAIN_ID.fullmatch(text):
        return text
    return "~" + text.encode("utf-8", "surrogatepass").hex()


def file_stem(name: str) -> str:
    """A network name made safe as part of a file name (no folders, no odd characters)."""
    if _PLAIN_STEM.fullmatch(name):
        return name
    digest = hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:12]
    return re.sub(r"[^A-Za-z0-9_\-]", "", name)[:40] + "_" + digest


def tint(colour: str, amount: float = 0.72) -> str:
    """Mix ``#rrggbb`` with white; ``amount`` is the share of white."""
    channels = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    mixed = [round(c + (255 - c) * amount) for c in channels]
    return "#" + "".join(f"{c:02x}" for c in mixed)


def shade(colour: str, amount: float = 0.35) -> str:
    """Mix ``#rrggbb`` with black; ``amount`` is the share of black."""
    channels = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    return "#" + "".join(f"{round(c * (1 - amount)):02x}" for c in channels)


@dataclass(frozen=True)
class Palette:
    """Colours of the source networks, in the order the specs were given to the merge."""

    names: tuple[str, ...]

    @classmethod
    def of(cls, networks: Iterable[Graph]) -> Palette:
        """The palette of a merge's networks (each graph's name is its input node's network)."""
        return cls(tuple(net.node("input").networks[0] for net in networks))

    def index(self, name: str) -> int:
        """1-based position of a network, used as its short tag in figures."""
        return self.names.index(name) + 1

    def colour(self, name: str) -> str:
        """The network's line colour."""
        return COLOURS[(self.index(name) - 1) % len(COLOURS)]

    def fill(self, name: str) -> str:
        """The network's light fill colour."""
        return tint(self.colour(name))

    def ordered(self, names: Iterable[str]) -> list[str]:
        """The given networks in palette order."""
        wanted = set(names)
        return [n for n in self.names if n in wanted]

    def node_colours(self, node: Node) -> tuple[str, str]:
        """(border, fill) of a node: its network's colours if it has one, else neutral."""
        if len(node.networks) == 1 and node.role == "layer":
            return self.colour(node.networks[0]), self.fill(node.networks[0])
        return INK, "#ffffff"

    def edge_colour(self, edge: Edge) -> str:
        """An edge of one network takes its colour; a shared edge is drawn in ink."""
        return self.colour(edge.networks[0]) if len(edge.networks) == 1 else INK

    def label_colour(self, edge: Edge) -> str:
        """Edge-label text: a darker shade of the edge's colour, so a label names its edge."""
        return shade(self.colour(edge.networks[0])) if len(edge.networks) == 1 else INK

    def stripe(self, networks: Sequence[str], span: int = 1) -> str:
        """An HTML table row of small coloured cells tagged 1..n, one per sharing network."""
        shown = self.ordered(networks)
        cells = "".join(
            f'<td bgcolor="{self.colour(n)}" width="{SWATCH_W}" height="{SWATCH_H}" '
            f'fixedsize="true"><font point-size="8" color="#ffffff">{self.index(n)}</font></td>'
            for n in shown
        )
        width = len(shown) * (SWATCH_W + 1) + 1
        inner = (
            f'<table border="0" cellborder="0" cellspacing="1" cellpadding="0" fixedsize="true" '
            f'width="{width}" height="{SWATCH_H + 2}"><tr>{cells}</tr></table>'
        )
        return f'<tr><td colspan="{span}">{inner}</td></tr>'

    def legend(self, title: str, names: Sequence[str] | None = None) -> str:
        """The figure caption with a colour key of the networks, as an HTML-like graph label."""
        shown = self.ordered(names) if names is not None else list(self.names)
        keys = "&nbsp;&nbsp;&nbsp;".join(
            f'<font color="{self.colour(n)}" point-size="16">&#9632;</font>'
            f"&nbsp;{self.index(n)}&nbsp;{html_text(n)}"
            for n in shown
        )
        return (
            '<<table border="0" cellborder="0" cellspacing="2" cellpadding="1">'
            f'<tr><td><font point-size="14">{html_text(title)}</font></td></tr>'
            f'<tr><td><font point-size="12">{plural(len(shown), "network")}:&nbsp;&nbsp;'
            f"{keys}</font></td></tr>"
            "</table>>"
        )


def graph_label(node: Node) -> str:
    """The paper's graph-node text: ``(3C2P, 4)``."""
    return f"({node.label}, {node.distance})"


def box_style(node: Node) -> str:
    """The DOT style of a node's box: its layer kind's (the input's is the plain one)."""
    return "rounded,filled" if node.role == "input" else node.layer_kind.box_style


def layer_text(node: Node) -> list[str]:
    """Lines describing a layer: kernel and filters, or units; then the non-default options
    (the layer kind's words: :meth:`.layer_kinds.LayerKind.figure_lines`)."""
    return node.layer_kind.figure_lines(node)


def step_text(edge: Edge, arriving: tuple[int, ...] | None = None) -> str:
    """A transition in words: ``max pool 2×2``, ``repeat unpool 8×8``, ``flatten``, ``view``."""
    if edge.op == "pool":
        return f"{edge.mode} pool {edge.factor}×{edge.factor}"
    if edge.op == "unpool":
        return f"{edge.mode} unpool {edge.factor}×{edge.factor}"
    if edge.op == "flatten":
        return "flatten"
    if edge.op == "view":
        return f"view as {shape_text(arriving)}" if arriving else "view"
    return ""


def short_step(edge: Edge) -> str:
    """A compact transition tag for graph figures: ``pool 2``, ``unpool 8``, ``flatten``."""
    if edge.op in ("pool", "unpool"):
        return f"{edge.op} {edge.factor}"
    return "" if edge.op == "none" else edge.op


def html_lines(lines: Iterable[str], bold_first: bool = False) -> str:
    """Escaped lines joined with ``<br/>``; the first one bold if asked."""
    out = [html_text(line) for line in lines]
    if bold_first and out:
        out[0] = f"<b>{out[0]}</b>"
    return "<br/>".join(out)
