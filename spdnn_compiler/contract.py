"""Stage 3: put the network graphs in parallel (Fig 21), letter them, contract (Fig 22).

Contraction groups nodes by (label, distance) in one O(V+E) pass and rebuilds the graph; it is
idempotent, commutative up to letters, and associative.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from .errors import Location, SpecError
from .ir import INPUT, OUTPUT, Edge, Graph, Node, describe, edge_tag, letters, lint, project
from .shapes import infer_shapes, shape_text

Policy = Literal["error", "first"]  # what to do when contracted nodes disagree on options


@dataclass(frozen=True)
class Merge:
    """Every stage of a merge: the separate networks (the original ones, also where a spec was
    a written-back merge of them), the parallel graph and the contracted one."""

    networks: tuple[Graph, ...]
    parallel: Graph
    contracted: Graph
    dropped: tuple[str, ...] = ()  # what --on-conflict first left out, one sentence each


def parallel(
    networks: tuple[Graph, ...], policy: Policy = "error", dropped: list[str] | None = None
) -> Graph:
    """All networks side by side between one input and one output; nodes lettered by key.

    With ``policy="first"``, each option left out is described in ``dropped``.
    """
    if not networks:
        raise SpecError("no networks to merge", hint="give at least one spec file")
    _check_same_input(networks)
    # Letters: by distance, then by first appearance in spec order (then layer order).
    first: dict[tuple[str, int | str], int] = {}
    for net in networks:
        for node in net.layers():
            first.setdefault(node.key, len(first))
    keys = sorted(first, key=lambda k: (k[1], first[k]))
    letter_of = dict(zip(keys, letters(), strict=False))
    inputs = [net.node(INPUT) for net in networks]
    nodes: list[Node] = [replace(_merge_nodes(INPUT, inputs, "error", []), id=INPUT)]
    edges: list[Edge] = []
    for net in networks:
        nodes.extend(replace(n, letter=letter_of[n.key]) for n in net.layers())
        edges.extend(net.edges)
    outputs = [net.node(OUTPUT) for net in networks]
    output = _merge_nodes(OUTPUT, outputs, policy, dropped)  # checks that the outputs agree
    nodes.append(replace(output, distance=max(o.distance for o in outputs)))
    graph = Graph(tuple(nodes), tuple(edges), networks[0].input_shape)
    return lint(graph, "parallel")


def contract(graph: Graph, policy: Policy = "error", dropped: list[str] | None = None) -> Graph:
    """Merge nodes that share a letter, keeping every connection; one grouping pass.

    With ``policy="first"``, each option left out is described in ``dropped``.
    """
    groups: dict[str, list[Node]] = {}
    for node in graph.nodes:
        groups.setdefault(node.letter or node.id, []).append(node)
    rename = {n.id: (n.letter or n.id) for n in graph.nodes}
    nodes = tuple(_merge_nodes(name, members, policy, dropped) for name, members in groups.items())
    merged: dict[tuple[str, str], Edge] = {}
    sharing: dict[tuple[str, str], list[str]] = {}  # networks per edge, joined once at the end
    for edge in graph.edges:
        pair = (rename[edge.source], rename[edge.target])
        new = replace(edge, source=pair[0], target=pair[1])
        old = merged.get(pair)
        if old is None:
            merged[pair] = new
            sharing[pair] = list(new.networks)
            continue
        if (old.op, old.factor, old.mode) != (new.op, new.factor, new.mode):
            if policy == "error":
                raise SpecError(
                    f"the edge {pair[0]} → {pair[1]} is '{old.mode} {old.op} ×{old.factor}' in "
                    f"{old.networks[0]} but '{new.mode} {new.op} ×{new.factor}' in "
                    f"{new.networks[0]}",
                    new.origin,
                    hint="give both networks the same pool/unpool mode, or merge with "
                    "--on-conflict first to keep the first network's",
                    related=(old.origin,) if old.origin else (),
                )
            if dropped is not None:
                dropped.append(
                    f"kept {old.networks[0]}'s {_edge_text(old)} on {pair[0]} → {pair[1]}, "
                    f"dropped {new.networks[0]}'s {_edge_text(new)}"
                )
        sharing[pair].extend(new.networks)
    edges = tuple(
        replace(e, networks=tuple(dict.fromkeys(sharing[pair]))) for pair, e in merged.items()
    )
    return lint(Graph(nodes, edges, graph.input_shape), "contract")


def _merge_nodes(name: str, members: list[Node], policy: Policy, dropped: list[str] | None) -> Node:
    """One node for a letter group; options must agree unless the policy keeps the first's."""
    head = members[0]
    for other in members[1:]:
        differs = other.options() != head.options() or other.label != head.label
        if differs and policy == "error":
            raise SpecError(
                f"{describe(head)} is shared by {head.networks[0]} and {other.networks[0]}, "
                f"but their options differ: {_options(head)} vs {_options(other)}",
                other.origins[0] if other.origins else None,
                hint="contracted layers must agree on filters, activation, batch_norm and dropout; "
                "merge with --on-conflict first to keep the first network's options",
                related=head.origins[:1],
            )
        if differs and dropped is not None:
            kept, lost = _differences(head, other)
            dropped.append(
                f"kept {head.networks[0]}'s {kept} at {describe(head)}, "
                f"dropped {other.networks[0]}'s {lost}"
            )
    networks = tuple(dict.fromkeys(n for m in members for n in m.networks))
    origins = tuple(o for m in members for o in m.origins)
    provenance = tuple(dict.fromkeys(p for m in members for p in m.provenance))
    return replace(head, id=name, networks=networks, origins=origins, provenance=provenance)


def _differences(head: Node, other: Node) -> tuple[str, str]:
    """The options in which two nodes differ, as ``key=value`` text for each."""
    # The spec's word for each option, and the Node field that holds it.
    keys = {
        "label": "label",
        "filters": "outputs",
        "activation": "activation",
        "batch_norm": "batch_norm",
        "dropout": "dropout",
    }
    pairs = [(k, getattr(head, f), getattr(other, f)) for k, f in keys.items()]
    differ = [(k, a, b) for k, a, b in pairs if a != b]
    return " ".join(f"{k}={a}" for k, a, _ in differ), " ".join(f"{k}={b}" for k, _, b in differ)


def _edge_text(edge: Edge) -> str:
    """``avgpool2`` and the like, or the op's name."""
    return edge_tag(edge) or edge.op


def _options(node: Node) -> str:
    text = f"filters={node.outputs} activation={node.activation} batch_norm={node.batch_norm}"
    if node.role == "output":  # outputs share one node whatever their labels
        text = f"label={node.label} {text}"
    return text + (f" dropout={node.dropout}" if "dropout" in node.layer_kind.options else "")


def _check_same_input(networks: tuple[Graph, ...]) -> None:
    """All networks must share one input shape."""
    first = networks[0]
    for net in networks[1:]:
        if net.input_shape != first.input_shape:
            a, b = first.node(INPUT).networks[0], net.node(INPUT).networks[0]
            raise SpecError(
                f"the specs' inputs disagree: {a} takes {_shape(first)} "
                f"but {b} takes {_shape(net)}",
                _input_loc(net),
                hint="all merged networks share one input node; give them the same 'input'",
                related=(_input_loc(first),),
            )


def _shape(graph: Graph) -> str:
    return shape_text(graph.input_shape)


def _input_loc(graph: Graph) -> Location:
    return graph.node(INPUT).origins[0]


def separate(graphs: tuple[Graph, ...]) -> tuple[Graph, ...]:
    """The original networks in built spec graphs, in order: a spec's own graph, or for a
    written-back merged spec each network its layers name. A network met again (``m1`` and
    ``net1.yaml``) is taken once, and must be the same network."""
    parts: dict[str, tuple[Graph, Graph]] = {}
    for graph in graphs:
        for name in graph.node(INPUT).networks:
            part = project(graph, name)
            seen = parts.get(name)
            if seen is None:
                parts[name] = (part, graph)
            elif _signature(seen[0]) != _signature(part):
                raise SpecError(
                    f"two different networks are both named '{name}' (in "
                    f"{_input_loc(seen[1]).file} and {_input_loc(graph).file})",
                    _input_loc(graph),
                    hint="a written-back spec keeps the names of the networks it was merged "
                    "from; merge it with other versions of them under other names",
                    related=(_input_loc(seen[1]),),
                )
    return tuple(part for part, _ in parts.values())


def _signature(graph: Graph) -> tuple[object, ...]:
    """What makes two network graphs the same network: layers, options and connections."""
    key = {n.id: str(n.key) for n in graph.nodes}
    nodes = {(key[n.id], str(n.options()), n.label) for n in graph.nodes}
    provenance = {str(p) for n in graph.nodes for p in n.provenance}
    edges = {(key[e.source], key[e.target], e.op, e.factor, str(e.mode)) for e in graph.edges}
    return tuple(sorted(nodes)), tuple(sorted(provenance)), tuple(sorted(edges))


def merge(graphs: tuple[Graph, ...], policy: Policy = "error") -> Merge:
    """Split the spec graphs into their networks, then parallel → contract → infer_shapes; each
    pass is linted."""
    networks = separate(graphs)
    dropped: list[str] = []
    par = parallel(networks, policy, dropped)
    contracted = infer_shapes(contract(par, policy, dropped))
    return Merge(networks, par, contracted, tuple(dropped))
