"""DOT sources of the paper's figures (Figs 13-22 and Fig 2), built with the graphviz package.

Pure and deterministic: nodes and edges are emitted in the IR's order (distance, then letter or
spec order), names are the IR ids, and nothing depends on time or hashing. Every figure lays out
left to right with one ``rank=same`` column per distance, wrapped into rows of ``ROW`` columns
(columns.py). Outside text (names, ids, labels) is
written only through ``dot_id``, ``dot_text`` and ``html_text`` (style.py): never as markup.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, cast

import graphviz

from ..contract import Merge
from ..ir import Edge, Graph, Node
from ..shapes import GraphLike, edge_output_shape, shape_text
from .columns import ROW, Rows, digraph, ranked
from .style import (
    CONCAT_FILL,
    INK,
    STEP_FILL,
    Palette,
    box_style,
    dot_id,
    dot_text,
    file_stem,
    graph_label,
    html_lines,
    html_text,
    layer_text,
    short_step,
    step_text,
)

__all__ = [
    "KINDS",
    "ROW",
    "SEGMENTATION_CHANNELS",
    "contracted_dot",
    "contracted_figure",
    "figures_for",
    "model_figure",
    "network_figure",
    "network_name",
    "parallel_figure",
]

KINDS: tuple[str, ...] = ("networks", "parallel", "contracted", "model")
SEGMENTATION_CHANNELS = 2  # the paper's second input: gray image + segmentation map


def _arriving(graph: Graph, edge: Edge) -> tuple[int, ...]:
    """The shape an edge delivers to its target (shape inference's own rule)."""
    return edge_output_shape(cast(GraphLike, graph), edge)


def _html(inner: str) -> str:
    return f"<{inner}>"


def network_name(graph: Graph) -> str:
    """The name of a single network graph (its input node's only network)."""
    return graph.node("input").networks[0]


def _name(*parts: str) -> str:
    """The DOT name of a figure node: ``layer.K``, ``concat.N``, ``step.A.C`` (escaped)."""
    return dot_id(".".join(parts))


def network_figure(graph: Graph, palette: Palette) -> graphviz.Digraph:
    """Figs 13-20: the layer diagram (top row) above the labelled graph (bottom row)."""
    name = network_name(graph)
    colour, fill = palette.colour(name), palette.fill(name)
    g = digraph(
        f"network_{name}",
        palette.legend(f"{name}: layers (top) and its graph of (label, distance) (bottom)", [name]),
    )
    rows = Rows(graph.nodes)

    def order(column: list[Node]) -> list[str]:  # the layer row above the graph row
        return [_name("layer", n.id) for n in column] + [_name("graph", n.id) for n in column]

    for s, column in ranked(g, rows, order):
        for node in column:
            _network_node(s, graph, node, colour, fill)
    for node in graph.nodes:
        if len(graph.inputs_of(node.id)) > 1:
            g.node(_name("concat", node.id), **_concat_attrs(graph, node))
            rows.claim(g, _name("concat", node.id), node.id)
            g.edge(_name("concat", node.id), _name("layer", node.id), color=colour)
    for edge in graph.edges:
        _network_edge(g, graph, edge, rows, colour)
    return g


def _network_node(s: Any, graph: Graph, node: Node, colour: str, fill: str) -> None:
    """A node's box in the layer row and its ellipse in the graph row."""
    layer = node.role == "layer"
    s.node(
        _name("layer", node.id),
        _html(html_lines(_box_lines(graph, node), True)),
        shape="box",
        style=box_style(node),
        color=colour,
        fillcolor=fill if layer else "#ffffff",
        penwidth="1.2" if layer else "2",
    )
    s.node(
        _name("graph", node.id),
        dot_text(graph_label(node)) if layer else _end_label(node),
        shape="ellipse",
        style="filled",
        color=colour,
        fillcolor=fill if layer else "#ffffff",
    )


def _network_edge(g: graphviz.Digraph, graph: Graph, edge: Edge, rows: Rows, colour: str) -> None:
    """An edge in both rows: in the layer row through its step (pool, flatten, ...) if it has
    one and into the concatenation of a target with several inputs."""
    src, dst = _name("layer", edge.source), _name("layer", edge.target)
    across = rows.across(edge.source, edge.target)
    if len(graph.inputs_of(edge.target)) > 1:
        dst = _name("concat", edge.target)
    if edge.op == "none":
        g.edge(src, dst, color=colour, **across)
    else:
        step = _name("step", edge.source, edge.target)
        text = step_text(edge, _arriving(graph, edge))
        g.node(
            step,
            dot_text(text),
            shape="box",
            style="filled",
            fillcolor=STEP_FILL,
            color="#888888",
            fontsize="9",
            height="0.3",
        )
        rows.claim(g, step, edge.source)
        g.edge(src, step, color=colour)
        g.edge(step, dst, color=colour, **across)
    g.edge(_name("graph", edge.source), _name("graph", edge.target), color=colour, **across)


def _end_label(node: Node) -> str:
    """Graph-row text of the input (``input``) and of the output (``output`` and its label)."""
    if node.role != "output":
        return "input"
    return graphviz.nohtml("output\\n" + dot_text(graph_label(node)))  # \n: a DOT line break


def _box_lines(graph: Graph, node: Node) -> list[str]:
    """The text of a layer-diagram box."""
    if node.role == "input":
        return ["input", shape_text(graph.input_shape), *_channel_names(graph.input_shape[0])]
    lines = layer_text(node)
    return ["output", *lines] if node.role == "output" else lines


def _channel_names(channels: int) -> list[str]:
    """What the input channels hold: the gray image, then the optional segmentation map."""
    if channels == 1:
        return ["gray image"]
    if channels == SEGMENTATION_CHANNELS:
        return ["gray image + segmentation"]
    return [f"{channels} channels"]


def _lettered(node: Node) -> str:
    """HTML text ``<b>K</b><br/>(3C2P, 4)`` for a lettered node; the role for input/output."""
    if node.role == "layer":
        return f"<b>{html_text(node.letter or node.id)}</b><br/>{html_text(graph_label(node))}"
    if node.role == "output":
        return f"<b>output</b><br/>{html_text(graph_label(node))}"
    return "<b>input</b>"


def parallel_figure(merge: Merge, palette: Palette) -> graphviz.Digraph:
    """Fig 21: every network's graph side by side between one input and one output, lettered."""
    graph = merge.parallel
    g = digraph(
        "parallel",
        palette.legend("Parallelized graphs between one input and one output (letter, label)"),
    )
    rows = Rows(graph.nodes)
    for s, column in ranked(g, rows):
        for node in column:
            colour, fill = palette.node_colours(node)
            s.node(
                dot_id(node.id),
                _html(_lettered(node)),
                shape="ellipse" if node.role == "layer" else "box",
                style="filled" if node.role == "layer" else "rounded,filled",
                color=colour,
                fillcolor=fill,
                penwidth="1.2" if node.role == "layer" else "2",
            )
    for edge in graph.edges:
        g.edge(
            dot_id(edge.source),
            dot_id(edge.target),
            color=palette.edge_colour(edge),
            **rows.across(edge.source, edge.target),
        )
    return g


def contracted_figure(merge: Merge, palette: Palette) -> graphviz.Digraph:
    """Fig 22: the contracted graph; each node with letter, label, distance and its networks."""
    graph = merge.contracted
    g = digraph(
        "contracted",
        palette.legend("Contracted graph: letter, (label, distance), networks sharing the node"),
    )
    rows = Rows(graph.nodes)
    for s, column in ranked(g, rows):
        for node in column:
            colour, fill = palette.node_colours(node)
            table = _table([_lettered(node)], palette.stripe(node.networks))
            s.node(
                dot_id(node.id),
                _html(table),
                shape="box",
                style=box_style(node),
                color=colour,
                fillcolor=fill,
                margin="0.04",
                penwidth="1.2" if node.role == "layer" else "2",
            )
    for edge in graph.edges:
        g.edge(
            dot_id(edge.source),
            dot_id(edge.target),
            label=dot_text(short_step(edge)) or None,
            color=palette.edge_colour(edge),
            fontcolor=palette.label_colour(edge),
            tooltip=dot_text(", ".join(edge.networks)),
            **rows.across(edge.source, edge.target),
        )
    return g


def _table(rows: Sequence[str], extra: str = "") -> str:
    """An HTML-like table with one cell per text row, then ``extra`` (already a ``<tr>``)."""
    body = "".join(f"<tr><td>{row}</td></tr>" for row in rows)
    return f'<table border="0" cellborder="0" cellspacing="0" cellpadding="1">{body}{extra}</table>'


def model_figure(merge: Merge, palette: Palette) -> graphviz.Digraph:
    """Fig 2: the final network; layers with output shapes, steps on edges, concatenations."""
    graph = merge.contracted
    g = digraph(
        "model",
        palette.legend("The merged network: layers with output shapes (channels×height×width)"),
    )
    rows = Rows(graph.nodes)
    for s, column in ranked(g, rows):
        for node in column:
            colour, fill = palette.node_colours(node)
            s.node(
                dot_id(node.id),
                _html(_model_table(graph, node, palette)),
                shape="box",
                style=box_style(node),
                color=colour,
                fillcolor=fill,
                margin="0.04",
                penwidth="1.2" if node.role == "layer" else "2.5",
            )
    for node in graph.nodes:
        incoming = graph.inputs_of(node.id)
        target = dot_id(node.id)
        if len(incoming) > 1:
            target = _name("concat", node.id)
            g.node(target, **_concat_attrs(graph, node))
            rows.claim(g, target, node.id)
            g.edge(target, dot_id(node.id), color=INK)
        for edge in incoming:
            text = step_text(edge, _arriving(graph, edge))
            g.edge(
                dot_id(edge.source),
                target,
                label=dot_text(text) or None,
                color=palette.edge_colour(edge),
                fontcolor=palette.label_colour(edge),
                tooltip=dot_text(", ".join(edge.networks)),
                **rows.across(edge.source, node.id),
            )
    return g


def _concat_attrs(graph: Graph, node: Node) -> dict[str, str]:
    """The concatenation in front of a node with several inputs: axis and resulting shape."""
    axis = "channels" if node.maps else "features"
    shape = shape_text(_concat_shape(graph, node, graph.inputs_of(node.id)))
    return {
        "label": _html(html_lines([f"concat ({axis})", shape], True)),
        "shape": "box",
        "style": "filled",
        "fillcolor": CONCAT_FILL,
        "color": "#b08800",
        "fontsize": "9",
    }


def _concat_shape(graph: Graph, node: Node, incoming: list[Edge]) -> tuple[int, ...]:
    """What the concatenation in front of ``node`` produces."""
    arriving = [_arriving(graph, e) for e in incoming]
    return (sum(s[0] for s in arriving), *arriving[0][1:])


def _model_table(graph: Graph, node: Node, palette: Palette) -> str:
    """The HTML-like label of a node in the final-network figure."""
    if node.role == "input":
        rows = [
            "<b>INPUT</b>",
            html_text(shape_text(graph.input_shape)),
            *(html_text(c) for c in _input_channels(graph.input_shape[0])),
        ]
        return _table(rows)
    head = f"<b>{html_text(node.letter or node.id)}</b> {html_text(graph_label(node))}"
    rows = [head]
    if node.role == "output":
        rows = ["<b>OUTPUT</b>", f"depth map {html_text(graph_label(node))}"]
    rows += [html_text(line) for line in layer_text(node)]
    rows.append(f"<b>{html_text(shape_text(node.shape))}</b>")
    return _table(rows, palette.stripe(node.networks))


def _input_channels(channels: int) -> list[str]:
    """One line per input channel: gray image, then the segmentation map when there are two."""
    if channels == 1:
        return ["ch 0: gray image"]
    if channels == SEGMENTATION_CHANNELS:
        return ["ch 0: gray image", "ch 1: segmentation map"]
    return [f"ch 0-{channels - 1}: image channels"]


def figures_for(merge: Merge, only: Iterable[str] | None = None) -> dict[str, graphviz.Digraph]:
    """All figures of a merge by file stem, in a stable order; ``only`` picks kinds of KINDS."""
    kinds = set(KINDS if only is None else only)
    unknown = kinds - set(KINDS)
    if unknown:
        raise ValueError(f"unknown figure kinds: {', '.join(sorted(unknown))}")
    palette = Palette.of(merge.networks)
    out: dict[str, graphviz.Digraph] = {}
    if "networks" in kinds:
        for net in merge.networks:
            out[f"network-{file_stem(network_name(net))}"] = network_figure(net, palette)
    if "parallel" in kinds:
        out["parallel"] = parallel_figure(merge, palette)
    if "contracted" in kinds:
        out["contracted"] = contracted_figure(merge, palette)
    if "model" in kinds:
        out["model"] = model_figure(merge, palette)
    return out


def contracted_dot(merge: Merge) -> str:
    """The DOT source of the contracted graph (Fig 22), as ``merge --svg`` draws it."""
    return figures_for(merge, ["contracted"])["contracted"].source
