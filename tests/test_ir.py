"""The IR verifier: every broken invariant is caught and names the pass."""

from __future__ import annotations

from dataclasses import replace

import pytest
from helpers import PAPER_SPECS

from spdnn_compiler.errors import InternalError
from spdnn_compiler.ir import INPUT, OUTPUT, Edge, Graph, Node, edge_tag, letters, lint
from spdnn_compiler.pipeline import compile_paths
from spdnn_compiler.shapes import check_shapes, infer_shapes

IN = Node(INPUT, "input", "input", 0, "input")
A = Node("A", "layer", "3C", 1, "C", size=3, outputs=4)
B = Node("B", "layer", "3C2P", 2, "C", size=3, pool=2, outputs=4)
OUT = Node(OUTPUT, "output", "3C", 3, "C", size=3, outputs=1)
CHAIN = (
    Edge(INPUT, "A"),
    Edge("A", "B", "pool", 2, "max"),
    Edge("B", OUTPUT, "unpool", 2, "repeat"),
)


def graph(nodes: tuple[Node, ...] = (IN, A, B, OUT), edges: tuple[Edge, ...] = CHAIN) -> Graph:
    return Graph(nodes, edges, (1, 8, 8))


def test_a_valid_graph_passes() -> None:
    assert lint(graph(), "test") == graph()


@pytest.mark.parametrize(
    ("broken", "why"),
    [
        (graph(nodes=(IN, A, A, B, OUT)), "duplicate node ids"),
        (graph(nodes=(IN, A, B)), "exactly one input and one output"),
        (graph(edges=(*CHAIN, Edge("B", "A"))), "distance does not increase along B->A"),
        (graph(edges=(*CHAIN, Edge("A", "B"))), "parallel edges"),
        (graph(edges=(*CHAIN, Edge("A", "Z"))), "names a missing node"),
        (graph(edges=(Edge(INPUT, "A"), Edge("A", OUTPUT))), "node B is not reachable"),
        (graph(edges=(Edge(INPUT, "A"), Edge(INPUT, "B"), Edge("A", OUTPUT))), "B does not reach"),
    ],
)
def test_broken_invariants_are_caught(broken: Graph, why: str) -> None:
    with pytest.raises(InternalError, match="after contract: ") as info:
        lint(broken, "contract")
    assert why in str(info.value)


def test_shape_mismatch_is_caught_by_the_shape_pass() -> None:
    shaped = compile_paths(PAPER_SPECS[1:2]).merge.contracted  # net2: B = (3C2P, 2)
    check_shapes(shaped, "ok")
    # B claims full resolution: its own shape and its successor's input are now wrong.
    bad = Graph(
        tuple(replace(n, shape=(16, 80, 264)) if n.name == "B" else n for n in shaped.nodes),
        shaped.edges,
        shaped.input_shape,
    )
    lint(bad, "infer_shapes")  # structure only: the IR knows nothing of shapes
    with pytest.raises(InternalError, match="after infer_shapes: shapes at B: recorded"):
        check_shapes(bad, "infer_shapes")
    # C claims pooling 4, but its input arrives pooled by 2.
    wrong = tuple(replace(n, pool=4) if n.name == "C" else n for n in shaped.nodes)
    with pytest.raises(InternalError, match="shapes at C: inputs arrive as"):
        check_shapes(Graph(wrong, shaped.edges, shaped.input_shape), "infer_shapes")
    # A node without a shape is caught too, not skipped.
    bare = tuple(replace(n, shape=None) if n.name == "C" else n for n in shaped.nodes)
    with pytest.raises(InternalError, match="a node has no shape"):
        check_shapes(Graph(bare, shaped.edges, shaped.input_shape), "infer_shapes")


def test_infer_shapes_fills_in_what_check_shapes_accepts() -> None:
    shaped = infer_shapes(graph())
    assert [n.shape for n in shaped.nodes] == [(1, 8, 8), (4, 8, 8), (4, 4, 4), (1, 8, 8)]
    assert check_shapes(shaped, "test") is shaped


def test_letters_are_spreadsheet_columns() -> None:
    gen = letters()
    names = [next(gen) for _ in range(26 * 27 + 1)]
    assert names[0] == "A" and names[25] == "Z" and names[26] == "AA" and names[51] == "AZ"
    assert names[26 * 27 - 1] == "ZZ" and names[26 * 27] == "AAA"
    assert len(set(names)) == len(names)


def test_edge_tags() -> None:
    assert [edge_tag(e) for e in CHAIN] == ["", "pool2", "unpool2"]
    assert edge_tag(Edge("A", "B", "pool", 4, "avg")) == "avgpool4"
    assert edge_tag(Edge("A", "B", "unpool", 8, "bilinear")) == "bilinear8"
