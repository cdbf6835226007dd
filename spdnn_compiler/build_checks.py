"""Stage 2a's checks: the rules one spec's layers must keep, each refusing with a located
:class:`SpecError` in a spec author's words (ids, ``from`` lists, distances, networks, options
a layer's kind or its inputs do not have). :mod:`.build` applies them while it builds a graph.
"""

from __future__ import annotations

import difflib
import graphlib

from .errors import SpecError
from .ir import INPUT, OUTPUT, Edge, Node, Role, describe
from .layer_kinds import having
from .spec import InputRef, LayerSpec, SpecFile

Layers = list[tuple[str, LayerSpec, tuple[str | int, ...]]]
Inputs = dict[str, list[tuple[str, InputRef, tuple[str | int, ...]]]]


def edge_networks(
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
                    f"{place(dst.id, layer)}: the connection from {origin} lists network "
                    f"'{net}', but {'this layer' if net in src.networks else origin} does not "
                    "belong to it",
                    spec_file.locate(*where, "networks"),
                    hint="a connection's networks must be networks of both layers it connects",
                )
        return tuple(dict.fromkeys(ref.networks))
    if not shared:
        raise SpecError(
            f"{place(dst.id, layer)}: the connection from {origin} belongs to no network: "
            f"{origin} is in {', '.join(src.networks)}, this layer in {', '.join(dst.networks)}",
            spec_file.locate(*where),
            hint="layers connected by 'from' must share a network; check their 'networks'",
        )
    return tuple(shared)


def check_networks_connect(
    spec_file: SpecFile,
    layers: Layers,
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
                    f"{place(node_id, layer)}: it belongs to network '{net}', but none of its "
                    "inputs does",
                    spec_file.locate(*where),
                    hint=f"a network's layers connect its input to its output: add '{net}' to "
                    "the networks of a layer this one takes, or remove it here",
                )
            if node.role != OUTPUT and net not in leaving.get(node_id, ()):
                raise SpecError(
                    f"{place(node_id, layer)}: it belongs to network '{net}', but none of the "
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


def refuse_idle_edge_option(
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
    if not src.maps:
        what = "it is viewed as a map"
    elif src.pool == dst.pool:
        what = f"it arrives unchanged (both work at pooling {src.pool})"
    else:
        other = "unpool" if option == "pool" else "pool"
        what = f"it is {_DOES[other]} from {src.pool} to {dst.pool}"
    raise SpecError(
        f"{place(dst.id, layer)}: the data from {origin} has '{option}: {getattr(ref, option)}', "
        f"but it is not {_DOES[option]} on the way in: {what}",
        spec_file.locate(*where, option),
        hint=f"remove '{option}' there; {_WHEN[option]}",
    )


def refuse_idle_layer_option(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, option: str, where: tuple[str | int, ...]
) -> None:
    """Refuse a layer's ``pool``/``unpool`` when none of its inputs is pooled/un-pooled."""
    raise SpecError(
        f"{place(node_id, layer)}: '{option}: {getattr(layer, option)}' applies to none of the "
        f"layer's inputs (none is {_DOES[option]} on the way in)",
        spec_file.locate(*where),
        hint=f"remove '{option}' there; {_WHEN[option]}",
    )


def known_ids(wrong: str, ids: dict[str, str]) -> str:
    """A hint naming the ids a 'from' may use: the closest ones first, at most a dozen."""
    close = difflib.get_close_matches(wrong, ids, n=3)
    rest = [i for i in sorted(ids) if i not in close]
    shown = close + rest[: 12 - len(close)]
    more = f", … ({len(ids)} in all)" if len(ids) > len(shown) else ""
    lead = f"did you mean '{close[0]}'? " if close else ""
    return f"{lead}known ids: " + ", ".join(shown) + more


def place(node_id: str, layer: LayerSpec) -> str:
    """``describe`` for a layer whose node is not built yet."""
    role: Role = "output" if node_id == OUTPUT else "layer"
    return describe(Node(node_id, role, layer.label, 0, layer.parsed.kind))


def layer_ids(spec_file: SpecFile, layers: Layers) -> dict[str, str]:
    """Map user ids (and ``input``) to node ids; reject duplicates and reserved names."""
    ids = {INPUT: INPUT}
    for node_id, layer, path in layers:
        if layer.id is None:
            continue
        if layer.id in ids:
            used = "is reserved for the network input" if layer.id == INPUT else "is already used"
            raise SpecError(
                f"{place(node_id, layer)}: id '{layer.id}' {used}",
                spec_file.locate(*path, "id"),
                hint="every id must be unique, and 'input' names the network input",
            )
        ids[layer.id] = node_id
    return ids


def check_reaches_output(
    spec_file: SpecFile,
    layers: Layers,
    inputs: Inputs,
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
                f"{place(node_id, layer)}: the layer does not lead to the output "
                "(no later layer takes it as an input)",
                spec_file.locate(*path),
                hint="name it in a later layer's 'from', or remove it",
            )


def distances(
    spec_file: SpecFile,
    layers: Layers,
    inputs: Inputs,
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
        names = " → ".join(place(u, info[u][0]) for u in cycle)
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
                f"{place(node_id, layer)}: stated distance {layer.distance}, but the layer is at "
                f"distance {distance[node_id]} from the input",
                spec_file.locate(*path),
                hint="the distance is the longest path from the input (layer i of a chain is i)",
            )
    return distance


# Why a layer kind lacks an option that others have (the kinds having it: layer_kinds.having).
_WHY_NOT: dict[str, str | None] = {
    "filters": "a dense layer's units are in its label, e.g. 30F",
    "batch_norm": "dense layers have no batch norm",
    "dropout": None,
    "pool": "an F layer flattens its input instead of pooling it",
    "unpool": "an F layer flattens its input instead of un-pooling it",
}


def _not_for(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, option: str, where: tuple[str | int, ...]
) -> None:
    """Refuse an option that the layer's kind does not have (it would be silently dropped)."""
    why = _WHY_NOT[option]
    raise SpecError(
        f"{place(node_id, layer)}: '{option}' does not apply to a {layer.label} layer",
        spec_file.locate(*where),
        hint=f"'{option}' is an option of {having(option)} layers" + (f" ({why})" if why else ""),
    )


def check_kind_options(
    spec_file: SpecFile, node_id: str, layer: LayerSpec, path: tuple[str | int, ...]
) -> None:
    """Refuse an option the layer's kind does not have, on the layer or (an F layer, whose
    input is flattened, never pooled) on one of its ``from`` entries."""
    takes = layer.parsed.layer_kind.options
    for option in _WHY_NOT:
        if getattr(layer, option) is not None and option not in takes:
            _not_for(spec_file, node_id, layer, option, (*path, option))
    for j, ref in enumerate(layer.from_ or ()):
        for option in ("pool", "unpool"):
            if getattr(ref, option) is not None and option not in takes:
                _not_for(spec_file, node_id, layer, option, (*path, "from", j, option))
