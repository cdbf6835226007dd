"""Stage 2a: one spec → one labelled network graph (Figs 13-20).

Resolves ``id``/``from`` (chain by default), distances (longest path from the input), options
(layer > spec defaults > built-in defaults) and the transition on every edge.
"""

from __future__ import annotations

import difflib
import graphlib
from typing import Literal

from .errors import Location, SpecError
from .ir import INPUT, OUTPUT, Edge, EdgeOp, Graph, Node, Provenance, Role, describe
from .labels import Label
from .shapes import infer_shapes
from .spec import BUILTIN, InputRef, LayerSpec, Options, SpecFile


def transition(
    src: Node, dst: Node, pool: str, unpool: str, where: Location | None
) -> tuple[EdgeOp, int, str | None]:
    """The operation on an edge: bring ``src``'s data to ``dst``'s pooling or form."""
    if dst.kind == "F":
        return ("none", 1, None) if src.kind == "F" else ("flatten", 1, None)
    if src.kind == "F":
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
    layers: list[tuple[str, LayerSpec, tuple[str | int, ...]]] = [
        (f"{name}/{i + 1}", layer, ("layers", i)) for i, layer in enumerate(spec.layers)
    ]
    layers.append((OUTPUT, spec.output, ("output",)))
    ids = _ids(spec_file, layers)
    # Inputs of every layer: 'from' if given, else the previous layer (the input for the first).
    inputs: dict[str, list[tuple[str, InputRef, tuple[str | int, ...]]]] = {}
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
                        f"{_where(node_id, layer)}: 'from' names '{ref.id}' twice",
                        spec_file.locate(*where),
                        hint="each input is taken once",
                    )
                if ref.id not in ids:
                    raise SpecError(
                        f"{_where(node_id, layer)}: 'from' names '{ref.id}', "
                        "which is not a layer id",
                        spec_file.locate(*where),
                        hint=_known_ids(ref.id, ids),
                    )
                named.add(ref.id)
                inputs[node_id].append((ids[ref.id], ref, where))
        previous = node_id
    distance = _distances(spec_file, layers, inputs)
    _check_reaches_output(spec_file, layers, inputs)
    built = [
        _node(spec_file, node_id, layer, path, distance[node_id]) for node_id, layer, path in layers
    ]
    # The input belongs to every network, and every network reaches the output.
    networks = built[-1].networks
    input_loc = spec_file.locate("input")
    nodes = [Node(INPUT, "input", "input", 0, "input", networks=networks, origins=(input_loc,))]
    nodes += built
    index = {n.id: n for n in nodes}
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
                    _idle_edge_option(
                        spec_file, index[src_id], index[node_id], layer, ref, option, where
                    )
            ops.add(op)
            nets = _edge_networks(spec_file, index[src_id], index[node_id], layer, ref, where)
            edges.append(Edge(src_id, node_id, op, factor, mode, nets, loc))
        for option in ("pool", "unpool"):
            if getattr(layer, option) is not None and option not in ops:
                _idle_layer_option(spec_file, node_id, layer, option, (*path, option))
    _check_networks_connect(spec_file, layers, index, edges)
    shape = (spec.input.channels, spec.input.height, spec.input.width)
    return infer_shapes(Graph(tuple(nodes), tuple(edges), shape))  # infer_shapes lints


def _edge_networks(
    spec_file: SpecFile,
    src: Node,
    dst: Node,
    layer: LayerSpec,
    ref: InputRef,
    where: tuple[str | int, ...],
) -> tuple[str, ...]:
    """The networks a connection belongs to: its ``networks`` if given (each one both layers
    must belong to), else every network both layers belong to."""
    shared = [n for n in dst.networks if n in set(src.networks)]
    origin = "the input" if src.role == INPUT else describe(src)
    if ref.networks is not None:
        for net in ref.networks:
            if net not in shared:
                raise SpecError(
                    f"{_where(dst.id, layer)}: the connection from {origin} lists network "
                    f"'{net}', but {'this layer' if net in src.networks else origin} does not "
                    "belong to it",
                    spec_file.locate(*where, "networks"),
                    hint="a connection's networks must be networks of both layers it connects",
                )
        return tuple(dict.fromkeys(ref.networks))
    if not shared:
        raise SpecError(
            f"{_where(dst.id, layer)}: the connection from {origin} belongs to no network: "
            f"{origin} is in {', '.join(src.networks)}, this layer in {', '.join(dst.networks)}",
            spec_file.locate(*where),
            hint="layers connected by 'from' must share a network; check their 'networks'",
        )
    return tuple(shared)


def _check_networks_connect(
    spec_file: SpecFile,
    layers: list[tuple[str, LayerSpec, tuple[str | int, ...]]],
    index: dict[str, Node],
    edges: list[Edge],
) -> None:
    """Each network a layer belongs to must reach it from the input and lead on to the output,
    so that every network is a whole part of the graph (a spec without ``networks`` always is)."""
    arriving: dict[str, set[str]] = {}
    leaving: dict[str, set[str]] = {}
    for e in edges:
        arriving.setdefault(e.target, set()).update(e.networks)
        leaving.setdefault(e.source, set()).update(e.networks)
    for node_id, layer, path in layers:
        node = index[node_id]
        where = (*path, "networks") if layer.networks else path
        for net in node.networks:
            if net not in arriving.get(node_id, ()):
                raise SpecError(
                    f"{_where(node_id, layer)}: it belongs to network '{net}', but none of its "
                    "inputs does",
                    spec_file.locate(*where),
                    hint=f"a network's layers connect its input to its output: add '{net}' to "
                    "the networks of a layer this one takes, or remove it here",
                )
            if node.role != OUTPUT and net not in leaving.get(node_id, ()):
                raise SpecError(
                    f"{_where(node_id, layer)}: it belongs to network '{net}', but none of the "
                    "layers it feeds does",
                    spec_file.locate(*where),
                    hint=f"a network's layers connect its input to its output: add '{net}' to "
                    "the networks of a layer that takes this one (or of the output), or remove "
                    "it here",
                )


_DOES = {"pool": "pooled", "unpool": "un-pooled"}
_WHEN = {
    "pool": "'pool' says how data is pooled where a layer works at a larger pooling factor than "
    "its input (3C → 3C2P)",
    "unpool": "'unpool' says how data is un-pooled where a layer works at a smaller pooling "
    "factor than its input (3C2P → 3C)",
}


def _idle_edge_option(
    spec_file: SpecFile,
    src: Node,
    dst: Node,
    layer: LayerSpec,
    ref: InputRef,
    option: str,
    where: tuple[str | int, ...],
) -> None:
    """Refuse a ``pool``/``unpool`` on a ``from`` entry whose data is not pooled/un-pooled."""
    origin = "the input" if src.role == "input" else f"'{ref.id}'"
    if src.kind == "F":
        what = "it is viewed as a map"
    elif src.pool == dst.pool:
        what = f"it arrives unchanged (both work at pooling {src.pool})"
    else:
        other = "unpool" if option == "pool" else "pool"
        what = f"it is {_DOES[other]} from {src.pool} to {dst.pool}"
    raise SpecError(
        f"{_where(dst.id, layer)}: the data from {origin} has '{option}: {getattr(ref, option)}', "
        f"but it is not {_DOES[option]} on the way in: {what}",
        spec_file.locate(*where, option),
        hint=f"remove '{option}' there; {_WHEN[option]}",
    )


def _idle_layer_option(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, option: str, where: tuple[str | int, ...]
) -> None:
    """Refuse a layer's ``pool``/``unpool`` when none of its inputs is pooled/un-pooled."""
    raise SpecError(
        f"{_where(node_id, layer)}: '{option}: {getattr(layer, option)}' applies to none of the "
        f"layer's inputs (none is {_DOES[option]} on the way in)",
        spec_file.locate(*where),
        hint=f"remove '{option}' there; {_WHEN[option]}",
    )


def _known_ids(wrong: str, ids: dict[str, str]) -> str:
    """A hint naming the ids a 'from' may use: the closest ones first, at most a dozen."""
    close = difflib.get_close_matches(wrong, ids, n=3)
    rest = [i for i in sorted(ids) if i not in close]
    shown = close + rest[: 12 - len(close)]
    more = f", … ({len(ids)} in all)" if len(ids) > len(shown) else ""
    lead = f"did you mean '{close[0]}'? " if close else ""
    return f"{lead}known ids: " + ", ".join(shown) + more


def _where(node_id: str, layer: LayerSpec) -> str:
    """``describe`` for a layer whose node is not built yet."""
    role: Role = "output" if node_id == OUTPUT else "layer"
    return describe(Node(node_id, role, layer.label, 0, layer.parsed.kind))


def _ids(
    spec_file: SpecFile, layers: list[tuple[str, LayerSpec, tuple[str | int, ...]]]
) -> dict[str, str]:
    """Map user ids (and ``input``) to node ids; reject duplicates and reserved names."""
    ids = {INPUT: INPUT}
    for node_id, layer, path in layers:
        if layer.id is None:
            continue
        if layer.id in ids:
            used = "is reserved for the network input" if layer.id == INPUT else "is already used"
            raise SpecError(
                f"{_where(node_id, layer)}: id '{layer.id}' {used}",
                spec_file.locate(*path, "id"),
                hint="every id must be unique, and 'input' names the network input",
            )
        ids[layer.id] = node_id
    return ids


def _check_reaches_output(
    spec_file: SpecFile,
    layers: list[tuple[str, LayerSpec, tuple[str | int, ...]]],
    inputs: dict[str, list[tuple[str, InputRef, tuple[str | int, ...]]]],
) -> None:
    """Every layer must lead to the output; a dead end would be silently dropped otherwise."""
    used = {OUTPUT}
    stack = [OUTPUT]
    while stack:
        for src, _, _ in inputs.get(stack.pop(), ()):
            if src not in used:
                used.add(src)
                stack.append(src)
    for node_id, layer, path in layers:
        if node_id not in used:
            raise SpecError(
                f"{_where(node_id, layer)}: the layer does not lead to the output "
                "(no later layer takes it as an input)",
                spec_file.locate(*path),
                hint="name it in a later layer's 'from', or remove it",
            )


def _distances(
    spec_file: SpecFile,
    layers: list[tuple[str, LayerSpec, tuple[str | int, ...]]],
    inputs: dict[str, list[tuple[str, InputRef, tuple[str | int, ...]]]],
) -> dict[str, int]:
    """Longest-path distance from the input; reject cycles and wrong stated distances."""
    # graphlib (stdlib) rather than networkx: it keeps `spdnnc` start-up fast.
    preds = {
        INPUT: [],
        **{node_id: [src for src, _, _ in inputs[node_id]] for node_id, _, _ in layers},
    }
    try:
        order = list(graphlib.TopologicalSorter(preds).static_order())
    except graphlib.CycleError as exc:
        cycle = exc.args[1]  # [a, b, ..., a]: each node an input of the next
        info = {node_id: (layer, path) for node_id, layer, path in layers}
        names = " → ".join(_where(u, info[u][0]) for u in cycle)
        layer, path = info[cycle[0]]
        raise SpecError(
            f"the layers' 'from' lists make a cycle: {names}",
            spec_file.locate(*path, "from"),
            hint="a network must be a DAG: every 'from' must lead back to the input",
        ) from None
    distance = {INPUT: 0}
    for node_id in order:
        if node_id != INPUT:
            distance[node_id] = 1 + max(distance[s] for s in preds[node_id])
    for node_id, layer, path in layers:
        if layer.distance is not None and layer.distance != distance[node_id]:
            raise SpecError(
                f"{_where(node_id, layer)}: stated distance {layer.distance}, but the layer is at "
                f"distance {distance[node_id]} from the input",
                spec_file.locate(*path),
                hint="the distance is the longest path from the input (layer i of a chain is i)",
            )
    return distance


# Options that only one kind of layer has, and why.
_ONLY_FOR: dict[str, tuple[str, str | None]] = {
    "filters": ("C", "a dense layer's units are in its label, e.g. 30F"),
    "batch_norm": ("C", "dense layers have no batch norm"),
    "dropout": ("F", None),
    "pool": ("C", "an F layer flattens its input instead of pooling it"),
    "unpool": ("C", "an F layer flattens its input instead of un-pooling it"),
}


def _not_for(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, option: str, where: tuple[str | int, ...]
) -> None:
    """Refuse an option that the layer's kind does not have (it would be silently dropped)."""
    kind, why = _ONLY_FOR[option]
    raise SpecError(
        f"{_where(node_id, layer)}: '{option}' does not apply to a {layer.label} layer",
        spec_file.locate(*where),
        hint=f"'{option}' is an option of {kind} layers" + (f" ({why})" if why else ""),
    )


def _node(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, path: tuple[str | int, ...], distance: int
) -> Node:
    """A node with options resolved: layer, spec defaults (not for the output), built-in."""
    defaults = spec_file.spec.defaults if node_id != OUTPUT else Options()
    label: Label = layer.parsed

    def pick(key: str) -> object:
        for source in (layer, defaults, BUILTIN):
            value = getattr(source, key)
            if value is not None:
                return value
        return None

    filters = (layer.filters or 1) if node_id == OUTPUT else pick("filters")
    if label.is_conv and filters is None:
        raise SpecError(
            f"{_where(node_id, layer)}: a conv layer needs 'filters'",
            spec_file.locate(*path),
            hint="give the layer 'filters: 16', or set 'defaults: {filters: 16}' in the spec",
        )
    for option in _ONLY_FOR:
        if getattr(layer, option) is not None and label.kind != _ONLY_FOR[option][0]:
            _not_for(spec_file, node_id, layer, option, (*path, option))
    if label.kind == "F":  # an F layer's input is flattened, never pooled: edge options too
        for j, ref in enumerate(layer.from_ or ()):
            for option in ("pool", "unpool"):
                if getattr(ref, option) is not None:
                    _not_for(spec_file, node_id, layer, option, (*path, "from", j, option))
    activation = pick("activation")
    if node_id == OUTPUT and layer.activation is None:
        activation = "sigmoid"
    batch_norm = bool(pick("batch_norm")) if label.is_conv else False
    dropout = float(pick("dropout")) if not label.is_conv else 0.0  # type: ignore[arg-type]
    if node_id == OUTPUT:  # the output defaults to a plain layer: no batch norm, no dropout
        batch_norm = bool(layer.batch_norm)
        dropout = layer.dropout or 0.0
    provenance: tuple[Provenance, ...]
    if layer.networks:  # a written-back layer: the layers of the networks it came from
        provenance = tuple(
            dict.fromkeys(Provenance(o.network, o.layer, o.id) for o in layer.networks)
        )
    else:
        number: int | Literal["output"] = "output" if node_id == OUTPUT else int(path[1]) + 1
        provenance = (Provenance(spec_file.name, number, layer.id),)
    return Node(
        id=node_id,
        role="output" if node_id == OUTPUT else "layer",
        label=str(label),
        distance=distance,
        kind=label.kind,
        size=label.size,
        pool=label.pool,
        outputs=int(filters) if label.is_conv else label.size,  # type: ignore[call-overload]
        activation=str(activation),
        batch_norm=batch_norm,
        dropout=dropout,
        networks=tuple(dict.fromkeys(p.network for p in provenance)),
        origins=(spec_file.locate(*path),),
        provenance=provenance,
    )
