"""The figures' common frame: a left-to-right digraph whose columns are distances.

Every figure lays out left to right with one ``rank=same`` column per distance; a figure of more
than ``ROW`` columns wraps into rows of ``ROW`` columns, one under the other (:class:`Rows`,
:func:`ranked`). Names reach DOT only through ``dot_id`` (style.py).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import graphviz

from ..ir import Node
from .style import FONT, dot_id

ROW = 20  # columns (distances) per row; a longer figure wraps
NO_CONSTRAINT: dict[str, str] = {"constraint": "false"}


def digraph(name: str, legend: str) -> graphviz.Digraph:
    """A left-to-right digraph in the figures' common style, captioned by ``legend``."""
    g = graphviz.Digraph(name=dot_id(name))
    g.attr(
        rankdir="LR",
        newrank="true",
        fontname=FONT,
        label=legend,
        labelloc="b",
        labeljust="c",
        nodesep="0.25",
        ranksep="0.3",
        pad="0.2",
        ordering="out",
    )
    g.attr("node", fontname=FONT, fontsize="11", margin="0.08,0.04", penwidth="1.2")
    g.attr("edge", fontname=FONT, fontsize="9", arrowsize="0.7", penwidth="1.1")
    return g


def columns_of(nodes: Iterable[Node]) -> list[tuple[int, list[Node]]]:
    """Nodes grouped by distance, columns in distance order, nodes in IR order within a column."""
    columns: dict[int, list[Node]] = {}
    for node in nodes:
        columns.setdefault(node.distance, []).append(node)
    return sorted(columns.items())


class Rows:
    """Which row each node is drawn in: 0 for all while a figure has at most ``ROW`` columns."""

    def __init__(self, nodes: Iterable[Node]) -> None:
        self.columns = columns_of(nodes)
        self.wrapped = len(self.columns) > ROW
        self.row = {n.id: i // ROW for i, (_, col) in enumerate(self.columns) for n in col}

    def across(self, source: str, target: str) -> dict[str, str]:
        """Edge attributes for an edge between two nodes' rows: one that goes on to a later
        row must not pull that row's columns to the right (``constraint=false``)."""
        return NO_CONSTRAINT if self.row[source] != self.row[target] else {}

    def claim(self, g: graphviz.Digraph, name: str, node_id: str) -> None:
        """Put a helper node (a concatenation, a step) in the row of the IR node ``node_id``."""
        if self.wrapped:
            with g.subgraph(name=f"cluster_row_{self.row[node_id]}") as band:
                band.node(name)


def ranked(
    g: graphviz.Digraph,
    rows: Rows,
    order: Callable[[list[Node]], list[str]] | None = None,
) -> Iterator[tuple[Any, list[Node]]]:
    """One ``rank=same`` subgraph per distance, left to right: the paper's columns.

    ``order`` names a column's DOT nodes top to bottom; they are chained by invisible edges to
    keep that order. A wrapped figure draws each row of ``ROW`` columns in its own borderless
    cluster (clusters never overlap, so the rows stack) and puts column ``i`` in rank
    ``i % ROW``; the ranks are chained left to right. Edges between rows do not constrain the
    ranks (``Rows.across``), and helper nodes join their node's row (``Rows.claim``).
    """
    if not rows.wrapped:
        for distance, column in rows.columns:
            with g.subgraph(name=f"distance_{distance}") as sub:
                sub.attr(rank="same")
                yield sub, column
                if order is not None:
                    chain(sub, order(column))
        return
    columns = [
        [dot_id(n.id) for n in col] if order is None else order(col) for _, col in rows.columns
    ]
    starts = range(0, len(columns), ROW)
    # Invisible edges from each row's first column to the next row's second, before any other
    # edge: dot orders the row clusters as it first reaches them, so it meets them in order
    # (a skip connection to a later row would otherwise pull that row up).
    heads = [(columns[s][0], columns[min(s + 1, len(columns) - 1)][0]) for s in starts]
    for (upper, _), (_, lower) in zip(heads, heads[1:], strict=False):
        g.edge(upper, lower, style="invis", constraint="false")
    for start in starts:
        with g.subgraph(name=f"cluster_row_{start // ROW}") as band:
            band.attr(label="", peripheries="0", margin="4")
            for i, (_, column) in enumerate(rows.columns[start : start + ROW], start):
                yield band, column
                if order is not None:  # in a cluster, dot stacks a flat chain bottom-up
                    chain(band, columns[i][::-1])
    for place in range(min(ROW, len(columns))):
        with g.subgraph(name=f"place_{place}") as sub:
            sub.attr(rank="same")
            for names in columns[place::ROW]:
                for name in names:
                    sub.node(name)
    chain(g, [columns[place][0] for place in range(min(ROW, len(columns)))])


def chain(g: Any, names: list[str]) -> None:
    """Invisible edges through ``names`` in order (they fix the order, draw nothing)."""
    for upper, lower in zip(names, names[1:], strict=False):
        g.edge(upper, lower, style="invis")
