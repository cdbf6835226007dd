"""The spec language: label grammar, short forms, defaults, DAGs, schema."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml
from helpers import ROOT
from hypothesis import example, given, settings
from hypothesis import strategies as st

from spdnn_compiler.build import build_network
from spdnn_compiler.errors import SpecError
from spdnn_compiler.labels import Label, parse_label
from spdnn_compiler.pipeline import compile_specs
from spdnn_compiler.spec import json_schema, parse_spec


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("3C", Label("C", 3, 1)),
        ("3C8P", Label("C", 3, 8)),
        ("30F", Label("F", 30, 1)),
        ("13C2P", Label("C", 13, 2)),
        ("3C1P", Label("C", 3, 1)),
    ],
)
def test_labels_parse(text: str, expected: Label) -> None:
    assert parse_label(text) == expected


def test_label_round_trips_without_redundant_suffix() -> None:
    assert str(parse_label("3C1P")) == "3C"
    assert str(parse_label("5C4P")) == "5C4P"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("3X", "unknown label"),
        ("30F2P", "fully connected"),
        ("4C", "even kernel"),
        ("C3", "unknown label"),
        ("0C", "unknown label"),
        ("3C0P", "unknown label"),
    ],
)
def test_bad_labels(text: str, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        parse_label(text)


@pytest.mark.parametrize(
    ("written", "meant"),
    [("3c2p", "3C2P"), ("30f", "30F"), ("{label: 5c, filters: 2}", "5C"), ("[3c4P, 2]", "3C4P")],
)
def test_a_label_in_the_wrong_case_gets_did_you_mean(written: str, meant: str) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(f"layers:\n  - 3C\n  - {written}\n", "case.yaml")
    assert f"unknown label '{meant.lower()}" in info.value.message.lower()
    assert info.value.hint is not None and info.value.hint.startswith(f"did you mean {meant}? ")


@pytest.mark.parametrize("written", ["3X2P", "4c", "3f2p"])
def test_no_did_you_mean_where_no_case_fixes_the_label(written: str) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(f"layers:\n  - 3C\n  - {written}\n", "case.yaml")
    assert info.value.hint is not None and "did you mean" not in info.value.hint


def test_short_forms_defaults_and_stated_distances() -> None:
    spec = parse_spec(
        "input: {height: 8, width: 16}\n"
        "defaults: {filters: 8, activation: tanh}\n"
        "layers:\n  - 3C\n  - [3C2P, 2]\n  - {label: 256F, dropout: 0.1}\n"
        "  - {label: 3C, filters: 4}\n"
        "output: {label: 3C}\n",
        "x.yaml",
    )
    net = build_network(spec)
    layers = {n.id: n for n in net.nodes}
    assert [layers[f"x/{i}"].distance for i in range(1, 5)] == [1, 2, 3, 4]
    assert layers["x/1"].outputs == 8 and layers["x/1"].activation == "tanh"
    assert layers["x/3"].dropout == 0.1 and layers["x/3"].kind == "F"
    assert layers["x/4"].outputs == 4
    # The output uses its own defaults, not the spec's: 1 filter, sigmoid, no batch norm.
    out = layers["output"]
    assert (out.outputs, out.activation, out.batch_norm) == (1, "sigmoid", False)
    assert out.distance == 5
    assert layers["x/3"].shape == (256,) and layers["x/4"].shape == (4, 8, 16)
    assert [e.op for e in net.edges] == ["none", "pool", "flatten", "view", "none"]


def test_dag_distance_is_longest_path_and_from_accepts_edge_qualities() -> None:
    spec = parse_spec(
        "defaults: {filters: 4}\n"
        "layers:\n"
        "  - {label: 3C, id: a}\n"
        "  - {label: 3C2P, id: b, from: a}\n"
        "  - {label: 3C2P, id: c, from: b}\n"
        "  - {label: 3C, id: d, from: [a, {id: c, unpool: bilinear}]}\n",
        "dag.yaml",
    )
    net = build_network(spec)
    d = net.node("dag/4")
    assert d.distance == 4  # input → a → b → c → d is longer than input → a → d
    edges = {(e.source, e.target): e for e in net.edges}
    assert edges[("dag/3", "dag/4")].op == "unpool"
    assert edges[("dag/3", "dag/4")].mode == "bilinear"
    assert edges[("dag/1", "dag/2")].op == "pool" and edges[("dag/1", "dag/2")].mode == "max"
    assert d.shape == (4, 80, 264)


def test_name_defaults_to_file_stem() -> None:
    assert parse_spec("layers: [{label: 3C, filters: 2}]\n", "dir/mynet.yaml").name == "mynet"
    assert parse_spec("name: other\nlayers: [{label: 3C, filters: 2}]\n", "x.yaml").name == "other"


NAME_RULE = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,99}")  # the rule the docs state, written anew
RULE_TEXT = "ASCII letters, digits, '_' or '-', starting with a letter or '_'"


@settings(max_examples=200, deadline=None)
@given(st.from_regex(NAME_RULE, fullmatch=True) | st.text(min_size=1, max_size=120))
@example("_1")
@example("-a")
@example("1a")
@example("é")
@example("a" * 100)
@example("a" * 101)
@example("a\n")
def test_names_ids_and_stems_follow_one_rule(name: str) -> None:
    """``name:``, an id and a file stem are accepted exactly when they match the stated rule."""
    valid = NAME_RULE.fullmatch(name) is not None
    for key, text in (
        ("name", yaml.safe_dump({"name": name, "layers": [{"label": "3C", "filters": 2}]})),
        ("id", yaml.safe_dump({"layers": [{"label": "3C", "filters": 2, "id": name}]})),
    ):
        assert yaml.safe_load(text)  # the document round-trips the text
        try:
            spec = parse_spec(text, "x.yaml")
        except SpecError as exc:
            assert not valid, exc.message
            assert f"{key}: must be a name of {RULE_TEXT}" in exc.message
        else:
            assert valid, name
            assert spec.name == (name if key == "name" else "x")
    if "/" in name or "\0" in name:
        return
    stem = Path(f"dir/{name}.yaml").stem
    try:
        spec = parse_spec("layers: [{label: 3C, filters: 2}]\n", f"dir/{name}.yaml")
    except SpecError as exc:
        assert NAME_RULE.fullmatch(stem) is None, stem
        assert RULE_TEXT in exc.message and exc.location is not None and exc.location.line == 1
        assert exc.hint is not None and "name:" in exc.hint and "rename" in exc.hint
    else:
        assert NAME_RULE.fullmatch(stem) and spec.name == stem


def test_conv_without_filters_is_an_error() -> None:
    spec = parse_spec("layers:\n  - 3C\n", "nofilters.yaml")
    with pytest.raises(SpecError, match="needs 'filters'") as info:
        build_network(spec)
    assert info.value.location is not None and info.value.location.line == 2


def test_schema_is_json_and_accepts_short_forms() -> None:
    schema = json_schema()
    text = json.dumps(schema)
    assert schema["title"] == "SPDNN network spec"
    assert "layers" in schema["properties"] and "LayerObject" in schema["$defs"]
    assert "filters" in schema["$defs"]["LayerObject"]["properties"]
    assert schema["$defs"]["LayerObject"]["additionalProperties"] is False
    assert "pattern" in text


def test_schema_states_the_defaults_the_compiler_applies() -> None:
    """Each default in the schema is what a layer that leaves the option out gets."""
    props = json_schema()["$defs"]["Options"]["properties"]
    spec = parse_spec(
        "input: {height: 8, width: 8}\ndefaults: {filters: 4}\n"
        "layers:\n  - 3C\n  - 3C2P\n  - 64F\n  - 3C2P\n  - 3C\n",
        "d.yaml",
    )
    net = build_network(spec)
    conv, dense = net.node("d/1"), net.node("d/3")
    assert props["dropout"]["default"] == dense.dropout == 0.5
    assert props["activation"]["default"] == conv.activation == dense.activation
    assert props["batch_norm"]["default"] is conv.batch_norm is True
    modes = {e.op: e.mode for e in net.edges}
    assert (
        props["pool"]["default"] == modes["pool"] and props["unpool"]["default"] == modes["unpool"]
    )
    assert "Default: 0.5" in props["dropout"]["description"]
    assert json_schema()["$defs"]["LayerObject"]["properties"]["dropout"]["default"] == 0.5


def test_readme_spec_example_is_valid() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("```yaml\n", 1)[1].split("```", 1)[0]
    graph = compile_specs([parse_spec(block, "README.md")]).merge.contracted
    last = [n for n in graph.layers()][-1]
    assert (last.label, last.distance, last.shape) == ("3C", 8, (16, 80, 264))
    assert [e.op for e in graph.inputs_of(last.id)] == ["none", "unpool"]


_scalars = st.one_of(
    st.sampled_from(["3C", "3C2P", "3C8P", "30F", "5280F", "4C", "x", "input", "relu", "max"]),
    st.integers(-2, 40),
    st.booleans(),
    st.none(),
    st.floats(-1, 2, allow_nan=False),
)
_keys = st.sampled_from(
    [
        "label",
        "filters",
        "from",
        "id",
        "distance",
        "activation",
        "dropout",
        "pool",
        "unpool",
        "batch_norm",
        "channels",
        "height",
        "width",
        "bogus",
    ]
)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(_keys, inner, max_size=4),
    max_leaves=12,
)


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["layers", "input", "defaults", "output", "name", "extra"]),
        _values,
        max_size=4,
    )
)
def test_any_document_gives_a_graph_or_a_spec_error(document: dict[str, object]) -> None:
    """Nothing but SpecError may escape the compiler, whatever the YAML holds."""
    text = yaml.safe_dump(document)
    try:
        spec = parse_spec(text, "fuzz.yaml")
        compile_specs([spec])
    except SpecError as exc:
        assert exc.location is None or exc.location.file == "fuzz.yaml"
        # One plain sentence, located, in our words: no pydantic dump, URL or Python repr.
        assert exc.message.strip() and "\n" not in exc.message, exc.message
        assert "pydantic" not in exc.format() and "validation error" not in exc.message
        assert "{'" not in exc.message and "Traceback" not in exc.format()
        if exc.location is not None and exc.location.line:
            assert exc.format().startswith(f"fuzz.yaml:{exc.location.line}: {exc.message}")


def test_schema_validates_every_shipped_spec_and_rejects_bad_ones() -> None:
    """An independent validator (jsonschema) agrees with the loader on real and broken specs."""
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(json_schema())
    shipped = [
        *sorted((ROOT / "specs" / "paper").glob("*.yaml")),
        ROOT / "generated" / "merged.yaml",
        *sorted((ROOT / "examples" / "denoise").glob("*.yaml")),
    ]
    for path in shipped:
        assert not list(validator.iter_errors(yaml.safe_load(path.read_text()))), path
    for bad in (
        {"layers": ["3X"]},
        {"layers": [], "x": 1},
        {"layers": [{"label": "3C", "filtrs": 2}]},
        {"layers": ["3C"], "input": {"channels": 0}},
        {"layers": [["3C", 1, 2]]},
    ):
        assert list(validator.iter_errors(bad)), bad
        with pytest.raises(SpecError):
            compile_specs([parse_spec(yaml.safe_dump(bad), "bad.yaml")])


def test_networks_field_gives_provenance_and_connection_networks() -> None:
    text = (
        "defaults: {filters: 4}\nlayers:\n"
        "  - {label: 3C, id: a, networks: [{network: n1, layer: 1, id: first}, n2]}\n"
        "  - {label: 3C, id: b, from: [{id: a, networks: [n2]}],\n"
        "     networks: [{network: n2, layer: 2}]}\n"
        "output: {label: 3C, from: [a, b], networks: [{network: n1, layer: output}, n2]}\n"
    )
    net = build_network(parse_spec(text, "w.yaml"))
    a = net.node("w/1")
    assert a.networks == ("n1", "n2") and net.node("input").networks == ("n1", "n2")
    assert [(p.network, p.layer, p.id) for p in a.provenance] == [
        ("n1", 1, "first"),
        ("n2", None, None),
    ]
    edges = {(e.source, e.target): e.networks for e in net.edges}
    assert edges[("w/1", "w/2")] == ("n2",) and edges[("w/1", "output")] == ("n1", "n2")
    bad = text.replace("networks: [n2]}]", "networks: [n1]}]")
    with pytest.raises(SpecError, match="lists network 'n1', but this layer does not belong"):
        build_network(parse_spec(bad, "w.yaml"))


def test_schema_describes_networks() -> None:
    schema = json_schema()
    layer = schema["$defs"]["LayerObject"]["properties"]["networks"]
    assert "--emit-spec" in layer["description"]
    assert schema["$defs"]["LayerOriginObject"]["properties"]["layer"]["anyOf"][1] == {
        "const": "output",
        "type": "string",
    }
    assert "networks" in schema["$defs"]["InputRefObject"]["properties"]
