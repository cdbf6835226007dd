"""The contracted graph as JSON, the exchange format other tools read (``--graph``)."""

from __future__ import annotations

import json
from typing import Any

from .ir import Graph


def graph_dict(graph: Graph) -> dict[str, Any]:
    """Nodes (id, label, distance, networks, shape, provenance: per network the layer it came
    from, by number or ``output``, and id) and edges (source, target, op, factor, mode,
    networks)."""
    nodes = [
        {
            "id": n.name,
            "label": n.label,
            "distance": n.distance,
            "networks": list(n.networks),
            "shape": list(n.shape or ()),
            "provenance": [
                {"network": p.network, "layer": p.layer, "id": p.id} for p in n.provenance
            ],
        }
        for n in graph.nodes
    ]
    edges = [
        {
            "source": graph.node(e.source).name,
            "target": graph.node(e.target).name,
            "op": e.op,
            "factor": e.factor,
            "mode": e.mode,
            "networks": list(e.networks),
        }
        for e in graph.edges
    ]
    return {"input_shape": list(graph.input_shape), "nodes": nodes, "edges": edges}


def graph_json(graph: Graph) -> str:
    """Pretty, deterministic JSON text ending in a newline."""
    return json.dumps(graph_dict(graph), indent=2) + "\n"
