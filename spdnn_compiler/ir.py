"""Stage 2: the graph IR. Immutable nodes and edges, and ``lint`` that checks the structure.

A node is one layer keyed by (label, distance); pooling and un-pooling are not nodes, they live on
the edges. Passes build new :class:`Graph` objects and never mutate their input. Shapes are
checked by the shape pass (``shapes.check_shapes``), not here: the IR knows no pass.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Literal

from .errors import InternalError, Location
from .layer_kinds import LAYER_KINDS, LayerKind

Role = Literal["input", "layer", "output"]
EdgeOp = Literal["none", "pool", "unpool", "flatten", "view"]
INPUT = "input"
OUTPUT = "output"


@dataclass(frozen=True)
class Provenance:
    """A layer of one network that a node came from: its number in that network's spec
    (1 = the first layer), ``"output"`` for the output layer, or None where not known."""

    network: str
    layer: int | Literal["output"] | None = None
    id: str | None = None  # the layer's id in that spec, if it had one


@dataclass(frozen=True)
class Node:
    """One layer (or the shared input/output) with its resolved options."""

    id: str
    role: Role
    label: str  # "3C2P", "30F"; "input" for the input node
    distance: int
    kind: str  # the label's letter (a key of layer_kinds.LAYER_KINDS), or "input"
    size: int = 0  # conv kernel or dense units
    pool: int = 1  # pooling factor of the data this node works on (F: 1)
    outputs: int = 0  # output channels of a conv, units of a dense layer
    activation: str = "relu"
    batch_norm: bool = False
    dropout: float = 0.0
    networks: tuple[str, ...] = ()
    origins: tuple[Location, ...] = ()
    provenance: tuple[Provenance, ...] = ()  # per network, the layer(s) it came from
    letter: str | None = None
    shape: tuple[int, ...] | None = None  # output shape without the batch axis

    @property
    def key(self) -> tuple[str, int | str]:
        """Contraction key: (label, distance); input and output have one node each."""
        return (self.role, self.role) if self.role != "layer" else (self.label, self.distance)

    @property
    def name(self) -> str:
        """Stable display name: letter (or id) for layers, ``input``/``output`` otherwise."""
        return self.letter or self.id

    @property
    def layer_kind(self) -> LayerKind:
        """What the node's label letter means (not for the input node)."""
        return LAYER_KINDS[self.kind]

    @property
    def maps(self) -> bool:
        """Whether the node makes (C, H, W) maps (the input does), not flat vectors."""
        return self.role == "input" or self.layer_kind.maps

    def options(self) -> tuple[object, ...]:
        """The options that must agree when nodes are contracted."""
        return (self.outputs, self.activation, self.batch_norm, self.dropout)


@dataclass(frozen=True)
class Edge:
    """A connection; ``op`` brings the source's data to the target's resolution or form."""

    source: str
    target: str
    op: EdgeOp = "none"
    factor: int = 1
    mode: str | None = None  # max | avg for pool, repeat | bilinear for unpool
    networks: tuple[str, ...] = ()
    origin: Location | None = None


def edge_tag(edge: Edge) -> str:
    """Short name of an edge's op: pool2, avgpool2, unpool2 (repeat), bilinear2, flatten, view."""
    if edge.op in ("none", "flatten", "view"):
        return "" if edge.op == "none" else edge.op
    prefix = {"max": "pool", "avg": "avgpool", "repeat": "unpool", "bilinear": "bilinear"}
    return f"{prefix[str(edge.mode)]}{edge.factor}"


@dataclass(frozen=True)
class Graph:
    """A DAG of nodes between one ``input`` and one ``output``; nodes kept in a stable order."""

    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...]
    input_shape: tuple[int, int, int]
    _index: dict[str, Node] = field(default_factory=dict, compare=False, repr=False)
    _incoming: dict[str, list[Edge]] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._index.update((n.id, n) for n in self.nodes)
        for e in self.edges:
            self._incoming.setdefault(e.target, []).append(e)

    def node(self, node_id: str) -> Node:
        """The node with this id."""
        return self._index[node_id]

    def layers(self) -> Iterator[Node]:
        """The layer nodes (neither input nor output), in graph order."""
        return (n for n in self.nodes if n.role == "layer")

    def inputs_of(self, node_id: str) -> list[Edge]:
        """Incoming edges of a node in concatenation order."""
        return self._incoming.get(node_id, [])

    def sorted(self) -> Graph:
        """The same graph with nodes in topological order: by distance, and nodes at the same
        distance in the order this graph lists them (the sort is stable)."""
        order = {n.id: i for i, n in enumerate(self.nodes)}
        nodes = tuple(sorted(self.nodes, key=lambda n: (n.distance, order[n.id])))
        rank = {n.id: i for i, n in enumerate(nodes)}
        edges = tuple(sorted(self.edges, key=lambda e: (rank[e.target], rank[e.source])))
        return Graph(nodes, edges, self.input_shape)


def project(graph: Graph, network: str) -> Graph:
    """The part of ``graph`` that one network makes: the nodes and edges it belongs to, each
    with that network only (and its provenance); the graph itself when it is that network's."""
    if graph.node(INPUT).networks == (network,):
        return graph

    def rename(node_id: str) -> str:  # unique among the parts of one graph; ends in /<layer>
        return node_id if node_id in (INPUT, OUTPUT) else f"{network}:{node_id}"

    nodes = tuple(
        replace(
            n,
            id=rename(n.id),
            networks=(network,),
            provenance=tuple(p for p in n.provenance if p.network == network),
        )
        for n in graph.nodes
        if network in n.networks
    )
    edges = tuple(
        replace(e, source=rename(e.source), target=rename(e.target), networks=(network,))
        for e in graph.edges
        if network in e.networks
    )
    return lint(Graph(nodes, edges, graph.input_shape), f"projecting {network}")


def lint(graph: Graph, stage: str) -> Graph:
    """Check the structural invariants after a pass; raise :class:`InternalError` naming the pass.

    Distances strictly increasing along every edge implies the graph is a DAG, so the checks are
    plain O(V+E) walks over the edge lists.
    """

    def fail(why: str) -> None:
        raise InternalError(f"IR invalid after {stage}: {why}")

    index = graph._index
    if len(index) != len(graph.nodes):
        fail("duplicate node ids")
    roles = [n.role for n in graph.nodes]
    if roles.count("input") != 1 or roles.count("output") != 1:
        fail("there must be exactly one input and one output node")
    forward: dict[str, list[str]] = {}
    backward: dict[str, list[str]] = {}
    pairs = set()
    for e in graph.edges:
        if e.source not in index or e.target not in index:
            fail(f"edge {e.source}->{e.target} names a missing node")
        if index[e.source].distance >= index[e.target].distance:
            fail(f"distance does not increase along {e.source}->{e.target}")
        pairs.add((e.source, e.target))
        forward.setdefault(e.source, []).append(e.target)
        backward.setdefault(e.target, []).append(e.source)
    if len(pairs) != len(graph.edges):
        fail("parallel edges between the same two nodes")
    reach, back = _walk(INPUT, forward), _walk(OUTPUT, backward)
    for n in graph.nodes:
        if n.id not in reach:
            fail(f"node {n.name} is not reachable from the input")
        if n.id not in back:
            fail(f"node {n.name} does not reach the output")
    return graph


def _walk(start: str, adjacency: dict[str, list[str]]) -> set[str]:
    """Every node reachable from ``start`` (itself included)."""
    seen = {start}
    stack = [start]
    while stack:
        for nxt in adjacency.get(stack.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return seen


def describe(node: Node) -> str:
    """A plain name for a node in messages: ``layer 3 (3C2P)``, ``node K (3C2P, 4)`` or ``the
    output layer``; the error's location names the file, so the network is implied."""
    if node.role == "output":
        return "the output layer"
    if node.letter:
        return f"node {node.letter} ({node.label}, {node.distance})"
    if "/" in node.id:  # build's ids: <network>/<layer number>
        return f"layer {node.id.rsplit('/', 1)[1]} ({node.label})"
    return node.id


def letters() -> Iterable[str]:
    """A, B, …, Z, AA, AB, … (spreadsheet columns)."""
    width = 1
    alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
    while True:
        for index in range(26**width):
            out = ""
            for _ in range(width):
                index, digit = divmod(index, 26)
                out = alphabet[digit] + out
            yield out
        width += 1
