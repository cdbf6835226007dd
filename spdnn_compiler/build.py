"""Stage 2a: one spec → one labelled network graph (Figs 13-20).

Resolves ``id``/``from`` (chain by default), distances (longest path from the input), options
(layer > spec defaults > built-in defaults) and the transition on every edge; the rules it
refuses a spec by are :mod:`.build_checks`.
"""

from __future__ import annotations

from typing import Literal

from .build_checks import (
    Inputs,
    Layers,
    check_kind_options,
    check_networks_connect,
    check_reaches_output,
    distances,
    edge_networks,
    known_ids,
    layer_ids,
    place,
    refuse_idle_edge_option,
    refuse_idle_layer_option,
)
from .errors import Location, SpecError
from .ir import INPUT, OUTPUT, Edge, EdgeOp, Graph, Node, Provenance, describe
from .labels import Label
from .shapes import infer_shapes
from .spec import BUILTIN, InputRef, LayerSpec, Options, SpecFile


def transition(
    src: Node, dst: Node, pool: str, unpool: str, where: Location | None
) -> tuple[EdgeOp, int, str | None]:
    """The operation on an edge: bring ``src``'s data to ``dst``'s pooling or form."""
    if not dst.maps:
        return ("flatten", 1, None) if src.maps else ("none", 1, None)
    if not src.maps:
        return "view", 1, None
    if dst.pool == src.pool:
        return "none", 1, None
    if dst.pool % src.pool == 0:
        return "pool", dst.pool // src.pool, pool
    if src.pool % dst.pool == 0:
        return "unpool", src.pool // dst.pool, unpool
    raise SpecError(
        f"{describe(dst)}: data pooled by {src.pool} cannot be brought to pooling {dst.pool} "
        f"(the ratio {dst.pool}/{src.pool} is not an integer)",
        where,
        hint="consecutive pooling factors must divide each other, e.g. 2P → 8P or 8P → 2P",
    )


def build_network(spec_file: SpecFile) -> Graph:
    """Turn one validated spec into its labelled graph with distances, edges and shapes."""
    spec, name = spec_file.spec, spec_file.name
    layers: Layers = [
        (f"{name}/{i + 1}", layer, ("layers", i)) for i, layer in enumerate(spec.layers)
    ]
    layers.append((OUTPUT, spec.output, ("output",)))
    inputs = _inputs(spec_file, layers, layer_ids(spec_file, layers))
    distance = distances(spec_file, layers, inputs)
    check_reaches_output(spec_file, layers, inputs)
    built = [
        _node(spec_file, node_id, layer, path, distance[node_id]) for node_id, layer, path in layers
    ]
    # The input belongs to every network, and every network reaches the output.
    networks = built[-1].networks
    input_loc = spec_file.locate("input")
    nodes = [Node(INPUT, "input", "input", 0, "input", networks=networks, origins=(input_loc,))]
    nodes += built
    index = {n.id: n for n in nodes}
    edges = _edges(spec_file, layers, inputs, index)
    check_networks_connect(spec_file, layers, index, edges)
    shape = (spec.input.channels, spec.input.height, spec.input.width)
    return infer_shapes(Graph(tuple(nodes), tuple(edges), shape))  # infer_shapes lints


def _inputs(spec_file: SpecFile, layers: Layers, ids: dict[str, str]) -> Inputs:
    """The inputs of every layer: its 'from' if given, else the previous layer (the input for
    the first); each named once, each a known id."""
    inputs: Inputs = {}
    previous = INPUT
    for node_id, layer, path in layers:
        if layer.from_ is None:
            inputs[node_id] = [(previous, InputRef.model_construct(id=previous), path)]
        else:
            inputs[node_id] = []
            named: set[str] = set()  # a set: a long 'from' list stays linear
            for j, ref in enumerate(layer.from_):
                where = (*path, "from", j)
                if ref.id in named:
                    raise SpecError(
                        f"{place(node_id, layer)}: 'from' names '{ref.id}' twice",
                        spec_file.locate(*where),
                        hint="each input is taken once",
                    )
                if ref.id not in ids:
                    raise SpecError(
                        f"{place(node_id, layer)}: 'from' names '{ref.id}', "
                        "which is not a layer id",
                        spec_file.locate(*where),
                        hint=known_ids(ref.id, ids),
                    )
                named.add(ref.id)
                inputs[node_id].append((ids[ref.id], ref, where))
        previous = node_id
    return inputs


def _edges(
    spec_file: SpecFile, layers: Layers, inputs: Inputs, index: dict[str, Node]
) -> list[Edge]:
    """Every connection with its transition; a ``pool``/``unpool`` that applies to none is
    refused (on the ``from`` entry, or on the layer)."""
    spec = spec_file.spec
    edges = []
    for node_id, layer, path in layers:
        ops = set()
        for src_id, ref, where in inputs[node_id]:
            pool = ref.pool or layer.pool or spec.defaults.pool or BUILTIN.pool
            unpool = ref.unpool or layer.unpool or spec.defaults.unpool or BUILTIN.unpool
            loc = spec_file.locate(*where)
            op, factor, mode = transition(index[src_id], index[node_id], pool, unpool, loc)  # type: ignore[arg-type]
            for option in ("pool", "unpool"):
                if getattr(ref, option) is not None and op != option:
                    refuse_idle_edge_option(
                        spec_file, index[src_id], index[node_id], layer, ref, option, where
                    )
            ops.add(op)
            nets = edge_networks(spec_file, index[src_id], index[node_id], layer, ref, where)
            edges.append(Edge(src_id, node_id, op, factor, mode, nets, loc))
        for option in ("pool", "unpool"):
            if getattr(layer, option) is not None and option not in ops:
                refuse_idle_layer_option(spec_file, node_id, layer, option, (*path, option))
    return edges


def _node(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, path: tuple[str | int, ...], distance: int
) -> Node:
    """A node with options resolved: layer, spec defaults (not for the output), built-in."""
    defaults = spec_file.spec.defaults if node_id != OUTPUT else Options()
    label: Label = layer.parsed
    kind = label.layer_kind

    def pick(key: str) -> object:
        for source in (layer, defaults, BUILTIN):
            value = getattr(source, key)
            if value is not None:
                return value
        return None

    filters = (layer.filters or 1) if node_id == OUTPUT else pick("filters")
    if "filters" in kind.options and filters is None:
        raise SpecError(
            f"{place(node_id, layer)}: a {kind.noun} layer needs 'filters'",
            spec_file.locate(*path),
            hint="give the layer 'filters: 16', or set 'defaults: {filters: 16}' in the spec",
        )
    check_kind_options(spec_file, node_id, layer, path)
    activation = pick("activation")
    if node_id == OUTPUT and layer.activation is None:
        activation = "sigmoid"
    batch_norm = bool(pick("batch_norm")) if "batch_norm" in kind.options else False
    dropout = float(pick("dropout")) if "dropout" in kind.options else 0.0  # type: ignore[arg-type]
    if node_id == OUTPUT:  # the output defaults to a plain layer: no batch norm, no dropout
        batch_norm = bool(layer.batch_norm)
        dropout = layer.dropout or 0.0
    provenance = _provenance(spec_file, node_id, layer, path)
    return Node(
        id=node_id,
        role="output" if node_id == OUTPUT else "layer",
        label=str(label),
        distance=distance,
        kind=label.kind,
        size=label.size,
        pool=label.pool,
        outputs=int(filters) if "filters" in kind.options else label.size,  # type: ignore[call-overload]
        activation=str(activation),
        batch_norm=batch_norm,
        dropout=dropout,
        networks=tuple(dict.fromkeys(p.network for p in provenance)),
        origins=(spec_file.locate(*path),),
        provenance=provenance,
    )


def _provenance(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, path: tuple[str | int, ...]
) -> tuple[Provenance, ...]:
    """Where a layer came from: a written-back layer's networks and their layers, else this
    spec's layer (its number, or ``output``)."""
    if layer.networks:
        return tuple(dict.fromkeys(Provenance(o.network, o.layer, o.id) for o in layer.networks))
    number: int | Literal["output"] = "output" if node_id == OUTPUT else int(path[1]) + 1
    return (Provenance(spec_file.name, number, layer.id),)
