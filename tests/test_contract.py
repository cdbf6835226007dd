"""Contraction: the paper's graph, and the algebra (idempotent, commutative, associative)."""

from __future__ import annotations

from dataclasses import replace

import networkx as nx
import pytest
import yaml
from helpers import PAPER_SPECS
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from strategies import specs

from spdnn_compiler.build import build_network
from spdnn_compiler.contract import contract, merge
from spdnn_compiler.errors import SpecError
from spdnn_compiler.graphjson import graph_dict
from spdnn_compiler.ir import Graph
from spdnn_compiler.pipeline import compile_paths, compile_specs
from spdnn_compiler.spec import SpecFile, parse_spec
from spdnn_compiler.summary import merge_summary
from spdnn_compiler.writeback import spec_yaml

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _key(graph: Graph) -> nx.DiGraph:
    """networkx graph whose attributes are what must be equal (not names or letters)."""
    g = nx.DiGraph()
    for n in graph.nodes:
        g.add_node(n.id, key=(n.role, n.label, n.distance, n.shape, n.options()))
    for e in graph.edges:
        g.add_edge(e.source, e.target, key=(e.op, e.factor, e.mode))
    return g


def isomorphic(a: Graph, b: Graph) -> bool:
    """Same graph up to node names."""

    def same(x: dict[str, object], y: dict[str, object]) -> bool:
        return x["key"] == y["key"]

    return nx.is_isomorphic(_key(a), _key(b), node_match=same, edge_match=same)


def renamed(spec: SpecFile, name: str) -> SpecFile:
    """The same spec under another network name."""
    return replace(spec, name=name)


def test_paper_graph_matches_appendix_a() -> None:
    graph = compile_paths(PAPER_SPECS).merge.contracted
    layers = {n.name: n for n in graph.layers()}
    assert sorted(layers) == [chr(c) for c in range(ord("A"), ord("V") + 1)]
    a = layers["A"]
    assert (a.label, a.distance, len(a.networks)) == ("3C", 1, 8)
    succ = sorted(e.target for e in graph.edges if e.source == "A")
    assert succ == ["B", "C", "D", "E"] and all(layers[s].distance == 2 for s in succ)
    assert [(layers[x].label, layers[x].distance) for x in "JKLM"] == [
        ("3C", 4),
        ("3C2P", 4),
        ("3C4P", 4),
        ("3C8P", 4),
    ]
    at5 = sorted((n.label, n.name) for n in layers.values() if n.distance == 5)
    assert at5 == [("3C", "N"), ("3C8P", "O")]
    for node in ("N", "O"):
        assert sorted(e.source for e in graph.inputs_of(node)) == ["J", "K", "L", "M"]
    ops_n = {e.source: (e.op, e.factor) for e in graph.inputs_of("N")}
    assert ops_n == {"J": ("none", 1), "K": ("unpool", 2), "L": ("unpool", 4), "M": ("unpool", 8)}
    ops_o = {e.source: (e.op, e.factor) for e in graph.inputs_of("O")}
    assert ops_o == {"J": ("pool", 8), "K": ("pool", 4), "L": ("pool", 2), "M": ("none", 1)}
    assert sorted(e.source for e in graph.inputs_of("output")) == ["R", "V"]
    assert graph.node("output").shape == (1, 80, 264)
    assert layers["T"].label == "5280F" and layers["U"].shape == (16, 10, 33)


def test_parallel_graph_letters_every_copy() -> None:
    m = compile_paths(PAPER_SPECS).merge
    letters = [n.letter for n in m.parallel.layers()]
    assert len(letters) == sum(len(list(net.layers())) for net in m.networks) == 68
    assert letters.count("A") == 8 and letters.count("K") == 2 and letters.count("N") == 4
    assert m.parallel.node("net2/4").letter == "K"


def test_letters_go_past_z() -> None:
    layers = "\n".join(f"  - {{label: 1C, filters: {1 + i % 2}}}" for i in range(30))
    spec = parse_spec(f"input: {{height: 8, width: 8}}\nlayers:\n{layers}\n", "long.yaml")
    graph = compile_specs([spec]).merge.contracted
    names = [n.name for n in graph.layers()]
    assert names[:2] == ["A", "B"] and names[25:28] == ["Z", "AA", "AB"]


def _contents(graph: Graph) -> tuple[object, ...]:
    """Everything a pass could change in a graph, copied (the index tables are mutable dicts)."""
    incoming = {k: list(v) for k, v in graph._incoming.items()}
    return (graph.nodes, graph.edges, graph.input_shape, dict(graph._index), incoming)


def test_contraction_does_not_mutate_its_input() -> None:
    networks = tuple(build_network(s) for s in compile_paths(PAPER_SPECS[:3]).specs)
    before = [_contents(net) for net in networks]
    first = merge(networks)
    assert [_contents(net) for net in networks] == before  # the inputs are untouched
    # Every stage reads only its input: merging again gives equal graphs, and contracting the
    # parallel graph a second time leaves it as it was.
    par_before = _contents(first.parallel)
    again = merge(networks)
    assert (again.parallel, again.contracted) == (first.parallel, first.contracted)
    contract(first.parallel)
    assert _contents(first.parallel) == par_before


def _two(a_options: str, b_options: str) -> list[SpecFile]:
    return [
        parse_spec(
            f"layers: [3C, {{label: 3C2P, {a_options}}}]\ndefaults: {{filters: 4}}\n", "a.yaml"
        ),
        parse_spec(
            f"layers: [3C, {{label: 3C2P, {b_options}}}]\ndefaults: {{filters: 4}}\n", "b.yaml"
        ),
    ]


def test_on_conflict_first_keeps_the_first_and_says_what_it_dropped() -> None:
    specs = _two("filters: 16", "filters: 32, activation: tanh")
    with pytest.raises(SpecError, match="node B"):
        compile_specs(specs)
    compiled = compile_specs(specs, policy="first")
    assert compiled.merge.contracted.node("B").outputs == 16
    assert compiled.merge.dropped == (
        "kept a's filters=16 activation=relu at node B (3C2P, 2), "
        "dropped b's filters=32 activation=tanh",
    )
    summary = merge_summary(compiled)
    assert summary.splitlines()[-1] == f"on-conflict first: {compiled.merge.dropped[0]}"
    # Agreeing networks drop nothing, and the summary says nothing about it.
    agreeing = compile_specs(_two("filters: 16", "filters: 16"), policy="first")
    assert agreeing.merge.dropped == () and "on-conflict" not in merge_summary(agreeing)


def test_on_conflict_first_names_a_dropped_pooling_mode() -> None:
    compiled = compile_specs(_two("pool: max", "pool: avg"), policy="first")
    assert compiled.merge.dropped == ("kept a's pool2 on A → B, dropped b's avgpool2",)
    assert [e.mode for e in compiled.merge.contracted.inputs_of("B")] == ["max"]


@SETTINGS
@given(specs("a"))
def test_one_net_in_gives_the_same_net_out(a: SpecFile) -> None:
    net = build_network(a)
    assert isomorphic(merge((net,)).contracted, net)


@SETTINGS
@given(specs("a"))
def test_idempotent(a: SpecFile) -> None:
    once = compile_specs([a]).merge.contracted
    thrice = compile_specs([a, renamed(a, "copy1"), renamed(a, "copy2")]).merge.contracted
    assert isomorphic(once, thrice)


@SETTINGS
@given(specs("a"), specs("b"))
def test_commutative(a: SpecFile, b: SpecFile) -> None:
    ab = compile_specs([a, b]).merge.contracted
    ba = compile_specs([b, a]).merge.contracted
    assert isomorphic(ab, ba)


@SETTINGS
@given(specs("a"), specs("b"), specs("c"))
def test_associative_through_the_written_back_spec(a: SpecFile, b: SpecFile, c: SpecFile) -> None:
    ab = compile_specs([a, b]).merge.contracted
    written = parse_spec(spec_yaml(ab, name="ab"), "ab.yaml")
    left = compile_specs([written, c]).merge.contracted
    right = compile_specs([a, b, c]).merge.contracted
    assert isomorphic(left, right)


@SETTINGS
@given(specs("a"), specs("b"), specs("c"))
def test_node_count_never_above_the_sum(a: SpecFile, b: SpecFile, c: SpecFile) -> None:
    compiled = compile_specs([a, b, c])
    after = sum(1 for n in compiled.merge.contracted.nodes if n.role != "input")
    assert after <= compiled.separate_layers
    assert after >= max(
        sum(1 for n in net.nodes if n.role != "input") for net in compiled.merge.networks
    )


@settings(max_examples=50, deadline=None)
@given(st.text(max_size=30))
@example("True").via("a name YAML would read as a boolean")
@example("null").via("a name YAML would read as null")
def test_written_back_spec_keeps_any_name_on_its_own_line(name: str) -> None:
    """Whatever name a caller gives, the YAML keeps it a name: no extra keys, same layers."""
    graph = compile_paths(PAPER_SPECS[:1]).merge.contracted
    text = spec_yaml(graph, name=name)
    data = yaml.safe_load(text)
    assert data["name"] == name
    assert sorted(data) == ["input", "layers", "name", "output"]
    assert len(data["layers"]) == len(list(graph.layers()))


@SETTINGS
@given(specs("a"), specs("b"), specs("c"), specs("d"))
def test_a_merge_of_written_back_merges_is_the_merge_of_all(
    a: SpecFile, b: SpecFile, c: SpecFile, d: SpecFile
) -> None:
    """Provenance, networks and the separate cost survive --emit-spec: (a+b) + (c+d) = a+b+c+d."""
    direct = compile_specs([a, b, c, d])
    halves = [
        parse_spec(spec_yaml(compile_specs(pair).merge.contracted, name=name), f"{name}.yaml")
        for name, pair in (("ab", [a, b]), ("cd", [c, d]))
    ]
    again = compile_specs(halves)
    assert graph_dict(again.merge.contracted) == graph_dict(direct.merge.contracted)
    assert merge_summary(again) == merge_summary(direct)
    assert (again.separate_cost, again.separate_layers) == (
        direct.separate_cost,
        direct.separate_layers,
    )
    assert again.network_names == ("a", "b", "c", "d")


def test_a_connection_keeps_its_networks_when_both_ends_share_more() -> None:
    # X = (3C, 1) and Y = (3C, 3) belong to both networks, but only n3 connects X to Y directly.
    n1 = parse_spec("defaults: {filters: 4}\nlayers: [3C, 3C2P, 3C]\n", "n1.yaml")
    n3 = parse_spec(
        "defaults: {filters: 4}\nlayers:\n  - {label: 3C, id: x}\n  - {label: 3C4P, id: w}\n"
        "  - {label: 3C, from: [x, w]}\n",
        "n3.yaml",
    )
    direct = compile_specs([n1, n3])
    text = spec_yaml(direct.merge.contracted, name="m")
    assert "{id: A, networks: [n3]}" in text  # X → Y is n3's only
    written = compile_specs([parse_spec(text, "m.yaml")])
    assert written.separate_cost == direct.separate_cost
    assert merge_summary(written) == merge_summary(direct)
    y = written.merge.contracted.node("D")
    assert [(p.network, p.layer) for p in y.provenance] == [("n1", 3), ("n3", 3)]


def test_provenance_names_each_networks_layer_and_id() -> None:
    a = parse_spec(
        "defaults: {filters: 4}\nlayers: [{label: 3C, id: first}, {label: 3C2P, id: two}]\n",
        "a.yaml",
    )
    b = parse_spec("defaults: {filters: 4}\nlayers: [3C4P, 3C]\n", "b.yaml")
    graph = compile_specs([a, b]).merge.contracted
    by_name = {n.name: [(p.network, p.layer, p.id) for p in n.provenance] for n in graph.nodes}
    assert by_name["A"] == [("a", 1, "first")]  # (3C, 1)
    assert by_name["B"] == [("b", 1, None)]  # (3C4P, 1)
    assert by_name["C"] == [("a", 2, "two")]  # (3C2P, 2)
    assert by_name["D"] == [("b", 2, None)]  # (3C, 2)
    assert by_name["output"] == [("a", "output", None), ("b", "output", None)]
    assert by_name["input"] == []


def test_a_written_back_spec_merged_with_one_of_its_networks_counts_it_once() -> None:
    a = parse_spec("defaults: {filters: 4}\nlayers: [3C, {label: 3C2P, id: p}]\n", "a.yaml")
    b = parse_spec("defaults: {filters: 4}\nlayers: [3C, 3C4P, 3C]\n", "b.yaml")
    ab = compile_specs([a, b])
    written = parse_spec(spec_yaml(ab.merge.contracted, name="ab"), "ab.yaml")
    again = compile_specs([written, a])
    assert merge_summary(again) == merge_summary(ab)
    assert graph_dict(again.merge.contracted) == graph_dict(ab.merge.contracted)
    other = parse_spec("defaults: {filters: 8}\nlayers: [3C, {label: 3C2P, id: p}]\n", "a2.yaml")
    with pytest.raises(SpecError, match="two different networks are both named 'a'") as info:
        compile_specs([written, replace(other, name="a")])
    assert "ab.yaml" in info.value.message and "a2.yaml" in info.value.message
