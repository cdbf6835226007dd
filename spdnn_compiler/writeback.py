"""The contracted graph written back as one DAG spec (``--emit-spec``), so merges compose: each
layer keeps the networks (and their layers) it came from, so a merge of merges reports them."""

from __future__ import annotations

import re
from typing import Any

import yaml

from .errors import printable
from .ir import INPUT, OUTPUT, Edge, Graph, Node, Provenance


def _ref(graph: Graph, edge: Edge) -> str | dict[str, Any]:
    """A ``from`` entry: the source id, with its pooling quality when the edge has one, and its
    networks when they are not all those both ends share (what a reader assumes)."""
    src = graph.node(edge.source)
    out: dict[str, Any] = {"id": src.name}
    if edge.op == "pool":
        out["pool"] = str(edge.mode)
    if edge.op == "unpool":
        out["unpool"] = str(edge.mode)
    shared = set(src.networks)
    if edge.networks != tuple(n for n in graph.node(edge.target).networks if n in shared):
        out["networks"] = list(edge.networks)
    return out if len(out) > 1 else src.name


def _origin(p: Provenance) -> str | dict[str, Any]:
    """A ``networks`` entry: the network, and its layer (number or ``output``, and id)."""
    if p.layer is None and p.id is None:
        return p.network
    out: dict[str, Any] = {"network": p.network}
    if p.layer is not None:
        out["layer"] = p.layer
    if p.id is not None:
        out["id"] = p.id
    return out


def _layer(graph: Graph, node: Node) -> dict[str, Any]:
    """A layer mapping with every option explicit."""
    out: dict[str, Any] = {"label": node.label}
    if node.role != OUTPUT:
        out = {"id": node.name, "label": node.label, "distance": node.distance}
    out["from"] = [_ref(graph, e) for e in graph.inputs_of(node.id)]
    takes = node.layer_kind.options
    if "filters" in takes:
        out["filters"] = node.outputs
    if "batch_norm" in takes:
        out["batch_norm"] = node.batch_norm
    out["activation"] = node.activation
    if "dropout" in takes:
        out["dropout"] = node.dropout
    out["networks"] = [_origin(p) for p in node.provenance] or list(node.networks)
    return out


def _scalar(text: str) -> str:
    """A name as YAML: plain when it is an identifier that YAML reads back as that text (not
    ``True``, ``null``, ``off``...), else a double-quoted string in which every character that
    is not printable ASCII is an escape."""
    if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", text) and yaml.safe_load(text) == text:
        return text
    return '"' + "".join(_escape(c) for c in text) + '"'


def _escape(char: str) -> str:
    """One character of a double-quoted YAML string."""
    if " " <= char <= "~" and char not in '"\\':
        return char
    code = ord(char)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def _flow(data: Any, width: int = 10**6) -> str:
    """One flow-style YAML value; past ``width`` it continues on lines indented by 6 spaces."""
    text = yaml.safe_dump(data, default_flow_style=True, sort_keys=False, width=width).strip()
    return "\n      ".join(line.strip() for line in text.splitlines())


def spec_yaml(graph: Graph, name: str = "merged", width: int | None = None) -> str:
    """YAML text of a DAG spec equivalent to the contracted graph.

    One line per layer, or with ``width`` lines wrapped near that many characters (the emitted
    model embeds it so)."""
    wrap = width - 6 if width else 10**6
    c, h, w = graph.input_shape
    # Names are validated identifiers; quoting anything else keeps every text to its own line.
    nets = printable(", ".join(graph.node(INPUT).networks))
    lines = [
        f"# Contracted by spdnnc from: {nets}",
        f"name: {_scalar(name)}",
        f"input: {{channels: {c}, height: {h}, width: {w}}}",
        "layers:",
    ]
    lines += [f"  - {_flow(_layer(graph, n), wrap)}" for n in graph.layers()]
    lines.append(f"output: {_flow(_layer(graph, graph.node(OUTPUT)), wrap)}")
    return "\n".join(lines) + "\n"
