"""Stage 4: shape inference, parameter and FLOP counts. Pure arithmetic; no torch here.

Shapes leave out the batch axis: a conv node gives ``(C, H, W)``, a dense node ``(units,)``.
FLOPs count a multiply-add as two operations, per sample, for convs and dense layers only.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Protocol

from .errors import InternalError, Location, SpecError
from .ir import INPUT, Edge, Graph, Node, describe, lint
from .layer_kinds import Cost
from .limits import ABSOLUTE_PARAMS, check_model_memory, memory_warning, param_limit

Shape = tuple[int, ...]
# What a spec may ask for: above WARN_PARAMS (or when training it would fill half the memory) the
# summary warns; above limits.param_limit() (what this machine can hold as float32, at most
# MAX_PARAMS = 400 GB unless --max-params says otherwise), or a tensor of more than MAX_ELEMENTS
# values per sample (40 GB), the model could not be allocated, so the spec is refused.
WARN_PARAMS = 10**9
MAX_PARAMS = ABSOLUTE_PARAMS
MAX_ELEMENTS = 10**10


class GraphLike(Protocol):
    """What shape inference reads of a graph."""

    @property
    def input_shape(self) -> tuple[int, int, int]: ...

    def node(self, node_id: str) -> Node: ...

    def inputs_of(self, node_id: str) -> list[Edge]: ...


def shape_text(shape: tuple[int, ...] | None, batched: bool = False) -> str:
    """``16×40×132`` (channels × height × width) or ``30`` for a vector; ``?`` before inference.

    ``batched``: the tensor with its batch axis, as Python writes it, ``(N, 16, 40, 132)``."""
    if batched:
        return "(N, " + ", ".join(map(str, shape or ())) + ")"
    return "×".join(str(d) for d in shape) if shape else "?"


def map_size(graph: GraphLike, pool: int) -> tuple[int, int]:
    """Height and width of the data pooled by ``pool``."""
    _, height, width = graph.input_shape
    return height // pool, width // pool


def edge_output_shape(graph: GraphLike, edge: Edge) -> Shape:
    """The shape the edge delivers to its target."""
    src = graph.node(edge.source).shape
    assert src is not None, f"{edge.source} has no shape yet"
    if edge.op == "none":
        return src
    if edge.op == "flatten":
        size = 1
        for dim in src:
            size *= dim
        return (size,)
    if edge.op == "view":
        height, width = map_size(graph, graph.node(edge.target).pool)
        return (src[0] // (height * width), height, width)
    channels, height, width = src
    if edge.op == "pool":
        return (channels, height // edge.factor, width // edge.factor)
    return (channels, height * edge.factor, width * edge.factor)


def node_input_shape(node: Node, arriving: list[Shape]) -> Shape:
    """Concatenate what arrives (channel axis for maps, feature axis for vectors)."""
    if not arriving:
        raise ValueError("no inputs")
    rank = 3 if node.maps else 1
    if any(len(s) != rank for s in arriving):
        raise ValueError(f"inputs {arriving} do not all have rank {rank}")
    if rank == 3 and len({s[1:] for s in arriving}) != 1:
        raise ValueError(f"inputs {arriving} have different map sizes")
    return (sum(s[0] for s in arriving), *arriving[0][1:])


def node_output_shape(node: Node, graph: GraphLike) -> Shape:
    """The shape a node produces."""
    if node.maps:
        return (node.outputs, *map_size(graph, node.pool))
    return (node.outputs,)


def _check_node(node: Node, graph: GraphLike) -> None:
    """User-facing checks that depend on the input size: divisibility, kernel size, F views."""
    if not node.maps:
        return
    _, height, width = graph.input_shape
    where = node.origins[0] if node.origins else None
    if height % node.pool or width % node.pool:
        raise SpecError(
            f"{describe(node)}: the input {height}×{width} cannot be pooled by {node.pool} "
            f"({height}/{node.pool} × {width}/{node.pool} is not whole)",
            where,
            hint=f"use an input size divisible by {node.pool}, or a smaller pooling factor",
        )
    h, w = map_size(graph, node.pool)
    if node.size > min(h, w):
        raise SpecError(
            f"{describe(node)}: the {node.size}×{node.size} kernel is larger than the "
            f"{h}×{w} map it runs on",
            where,
            hint="use a smaller kernel or less pooling",
        )
    for edge in graph.inputs_of(node.id):
        units = graph.node(edge.source).shape
        if edge.op == "view" and units is not None and units[0] % (h * w):
            raise SpecError(
                f"{describe(node)}: the {units[0]} units of {describe(graph.node(edge.source))} "
                f"cannot be viewed as a {h}×{w} map ({units[0]} is not a multiple of {h * w})",
                where,
                hint=f"give the F layer a multiple of {h * w} units, e.g. {16 * h * w}F",
            )


class _Partial:
    """A graph whose node table fills in as shapes are inferred (keeps the pass O(V+E))."""

    def __init__(self, graph: Graph) -> None:
        self.graph = graph
        self.nodes: dict[str, Node] = {}

    @property
    def input_shape(self) -> tuple[int, int, int]:
        return self.graph.input_shape

    def node(self, node_id: str) -> Node:
        return self.nodes.get(node_id) or self.graph.node(node_id)

    def inputs_of(self, node_id: str) -> list[Edge]:
        return self.graph.inputs_of(node_id)


def infer_shapes(graph: Graph) -> Graph:
    """Return the graph with every node's output shape filled in (nodes in topological order);
    refuse a model too large to allocate, then lint the structure and check every shape."""
    graph = graph.sorted()
    partial = _Partial(graph)
    params, limit = 0, param_limit()
    for node in graph.nodes:  # sources come first: nodes are sorted by distance
        if node.role == "input":
            partial.nodes[node.id] = replace(node, shape=graph.input_shape)
            _check_size(node, graph.input_shape, 0, limit)
            continue
        _check_node(node, partial)
        arriving = [edge_output_shape(partial, e) for e in graph.inputs_of(node.id)]
        shape = node_output_shape(node, partial)
        params += node.layer_kind.cost(node, node_input_shape(node, arriving)).params
        _check_size(node, shape, params, limit)
        partial.nodes[node.id] = replace(node, shape=shape)
    shaped = Graph(tuple(partial.nodes.values()), graph.edges, graph.input_shape)
    return check_shapes(lint(shaped, "infer_shapes"), "infer_shapes")


def _check_size(node: Node, shape: Shape, params: int, limit: tuple[int, str]) -> None:
    """Refuse a tensor or a parameter count that no machine could allocate."""
    elements = 1
    for dim in shape:
        elements *= dim
    where: Location | None = node.origins[0] if node.origins else None
    name = "the input" if node.role == "input" else describe(node)
    if elements > MAX_ELEMENTS:
        raise SpecError(
            f"{name}: one sample's {shape_text(shape)} tensor holds {elements:,} values "
            f"({_gigabytes(elements)} as float32), more than the {MAX_ELEMENTS:,} that can be "
            "allocated",
            where,
            hint="use a smaller input, fewer filters or more pooling",
        )
    if params > limit[0]:
        raise SpecError(
            f"{name}: the network reaches {params:,} parameters here ({_gigabytes(params)} as "
            f"float32), more than {limit[1]}",
            where,
            hint="use fewer units or filters, or pool more before a dense layer",
        )


def _gigabytes(values: int) -> str:
    return f"{values * 4 / 1e9:,.1f} GB"


def size_warning(params: int) -> str | None:
    """A warning for a model that is large but can be allocated, or ``None``."""
    memory = memory_warning(params)
    if params <= WARN_PARAMS and memory is None:
        return None
    return (
        f"the merged model has {params:,} parameters ({_gigabytes(params)} as float32); "
        + (f"{memory}; " if memory else "")
        + "check the filters and dense units"
    )


def check_shapes(graph: Graph, stage: str) -> Graph:
    """Check that each edge's op turns its source shape into what its target takes, and that each
    node's shape is what its layer makes of that; raise :class:`InternalError` naming the pass."""

    def fail(why: str) -> None:
        raise InternalError(f"IR invalid after {stage}: {why}")

    if any(n.shape is None for n in graph.nodes):
        fail("a node has no shape")
    if graph.node(INPUT).shape != graph.input_shape:
        fail("the input node's shape is not the graph's input shape")
    for n in graph.nodes:
        if n.role == "input":
            continue
        try:
            arriving = node_input_shape(
                n, [edge_output_shape(graph, e) for e in graph.inputs_of(n.id)]
            )
        except ValueError as exc:
            fail(f"shapes at {n.name}: {exc}")
            continue
        if n.maps and arriving[1:] != map_size(graph, n.pool):
            fail(f"shapes at {n.name}: inputs arrive as {arriving[1:]}, not at pooling {n.pool}")
        if n.shape != node_output_shape(n, graph):
            fail(f"shapes at {n.name}: recorded {n.shape}, but the layer makes a different shape")
    return graph


def node_cost(graph: GraphLike, node: Node) -> Cost:
    """Parameters and FLOPs of one layer (conv bias is dropped when batch norm follows)."""
    if node.role == "input":
        return Cost()
    in_shape = node_input_shape(
        node, [edge_output_shape(graph, e) for e in graph.inputs_of(node.id)]
    )
    return node.layer_kind.cost(node, in_shape)


def graph_cost(graph: Graph) -> Cost:
    """Total parameters and FLOPs of a graph with shapes."""
    total = Cost()
    for node in graph.nodes:
        total = total + node_cost(graph, node)
    return total


def check_graph_memory(graph: Graph, origin: str) -> None:
    """Refuse, before anything is allocated, a shaped graph the available memory cannot build
    and run on one sample (see :func:`limits.check_model_memory`)."""
    largest = 0
    for node in graph.nodes:
        values = 1
        for dim in node.shape or ():
            values *= dim
        largest = max(largest, values)
    check_model_memory(graph_cost(graph).params, largest, origin)
