"""The depthwise-separable conv ``kD`` through the compiler: grammar, options, contraction,
shapes, parameters and FLOPs (by hand and as torch counts them), emitted code, write-back and
figures. It is one entry of the table of layer kinds and one emitter template."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT, import_source

from spdnn_compiler.emit import emit_model
from spdnn_compiler.errors import SpecError
from spdnn_compiler.labels import Label, parse_label
from spdnn_compiler.pipeline import compile_paths, compile_specs
from spdnn_compiler.render import figures_for
from spdnn_compiler.shapes import graph_cost, node_cost
from spdnn_compiler.spec import json_schema, parse_spec
from spdnn_compiler.writeback import spec_yaml

# a: 3C (6 filters) at full size; b: 5D2P on a's data max-pooled by 2 (8×12);
# c: 3D without batch norm on a (6 channels) and b un-pooled (10 channels), 16×24.
SPEC = """\
name: sep
input: {channels: 2, height: 16, width: 24}
layers:
  - {id: a, label: 3C, filters: 6}
  - {id: b, label: 5D2P, filters: 10}
  - {id: c, label: 3D, filters: 4, batch_norm: false, from: [a, b]}
output: {label: 3C, from: [c]}
"""


def _compiled(text: str = SPEC, name: str = "sep.yaml"):  # type: ignore[no-untyped-def]
    return compile_specs([parse_spec(text, name)])


@pytest.mark.parametrize(
    ("text", "label"),
    [("3D", Label("D", 3, 1)), ("3D2P", Label("D", 3, 2)), ("5D1P", Label("D", 5, 1))],
)
def test_labels_parse(text: str, label: Label) -> None:
    assert parse_label(text) == label and label.layer_kind.maps


@pytest.mark.parametrize(("text", "words"), [("4D", "even kernel"), ("3D0P", "unknown label")])
def test_bad_labels(text: str, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        parse_label(text)


def test_schema_accepts_the_labels() -> None:
    pattern = json_schema()["$defs"]["LayerSpec"]["anyOf"][0]["pattern"]
    assert all(re.fullmatch(pattern, t) for t in ("3D", "3D2P", "3C8P", "30F"))
    assert not any(re.fullmatch(pattern, t) for t in ("3D2", "D3", "30F2P"))


def test_the_hint_names_the_kind_and_a_wrong_case_gets_did_you_mean() -> None:
    with pytest.raises(SpecError) as info:
        parse_spec("layers: [3C, 3d2p]\n", "x.yaml")
    assert "kD or kDpP" in info.value.message
    assert info.value.hint == (
        "did you mean 3D2P? labels are the paper's: 3C = 3×3 conv, 3C8P = 3×3 conv on data "
        "pooled 8×, 30F; also 3D = 3×3 depthwise-separable conv (depthwise 3×3, then pointwise 1×1)"
    )


def test_options_of_the_kind() -> None:
    with pytest.raises(SpecError, match="'dropout' does not apply to a 3D layer") as info:
        parse_spec_and_build("layers: [{label: 3D, dropout: 0.2}]\n")
    assert info.value.hint == "'dropout' is an option of F layers"
    with pytest.raises(SpecError) as info:
        parse_spec_and_build("layers: [3C, {label: 30F, filters: 2}]\n")
    assert info.value.hint is not None and "option of C and D layers" in info.value.hint


def parse_spec_and_build(text: str) -> None:
    _compiled("input: {height: 8, width: 8}\ndefaults: {filters: 2}\n" + text, "o.yaml")


def test_shapes_parameters_and_flops_by_hand() -> None:
    graph = _compiled().merge.contracted
    b, c = graph.node("B"), graph.node("C")
    assert (b.label, b.shape, c.label, c.shape) == ("5D2P", (10, 8, 12), "3D", (4, 16, 24))
    # b: depthwise 5·5·6, pointwise 6·10, batch norm 2·10; 2 FLOPs a multiply-add per pixel.
    assert node_cost(graph, b).params == 150 + 60 + 20
    assert node_cost(graph, b).flops == 2 * (150 + 60) * 8 * 12
    # c: 16 input channels (6 + 10); depthwise 3·3·16, pointwise 16·4, bias 4 (no batch norm).
    assert node_cost(graph, c).params == 144 + 64 + 4
    assert node_cost(graph, c).flops == 2 * (144 + 64) * 16 * 24


def test_emitted_module_counts_the_same_and_runs(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    compiled = _compiled()
    graph = compiled.merge.contracted
    source = emit_model(graph, list(compiled.specs))
    assert "nn.Conv2d(6, 6, kernel_size=5, padding=2, groups=6, bias=False)," in source
    assert "nn.Conv2d(6, 10, kernel_size=1, bias=False)," in source
    assert "nn.Conv2d(16, 4, kernel_size=1)," in source  # no batch norm: the pointwise has a bias
    model = import_source(source, tmp_path, "separable_model").SPDNN()
    for node in graph.layers():
        module = getattr(model, f"{node.name}_{node.label}")
        assert sum(p.numel() for p in module.parameters()) == node_cost(graph, node).params
    # a: 3·3·2·6 + batch norm 12; the output: 3·3·4 + bias 1 (b and c as above)
    by_hand = (108 + 12) + 230 + 212 + (36 + 1)
    assert sum(p.numel() for p in model.parameters()) == graph_cost(graph).params == by_hand
    assert model.eval()(torch.rand(3, 2, 16, 24)).shape == (3, 1, 16, 24)


def test_contraction_shares_a_kd_only_with_the_same_label() -> None:
    one = "name: {n}\ninput: {{height: 16, width: 16}}\ndefaults: {{filters: 4}}\nlayers: {l}\n"
    specs = [
        parse_spec(one.format(n="p", l="[3C, 3D2P, 3C]"), "p.yaml"),
        parse_spec(one.format(n="q", l="[3C, 3D2P, 3D]"), "q.yaml"),
        parse_spec(one.format(n="r", l="[3C, 3C2P, 3C]"), "r.yaml"),
    ]
    graph = compile_specs(specs).merge.contracted
    by_key = {(n.label, n.distance): n.networks for n in graph.layers()}
    assert by_key == {
        ("3C", 1): ("p", "q", "r"),
        ("3D2P", 2): ("p", "q"),
        ("3C2P", 2): ("r",),
        ("3C", 3): ("p", "r"),
        ("3D", 3): ("q",),
    }


def test_written_back_spec_merges_to_the_same_model() -> None:
    paths = [ROOT / "specs" / "separable" / "net4_separable.yaml", ROOT / "specs/paper/net4.yaml"]
    compiled = compile_paths(paths)
    text = spec_yaml(compiled.merge.contracted, "back")
    assert (
        "label: 3D8P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true"
        in text
    )
    again = compile_specs([parse_spec(text, "back.yaml")])
    first = emit_model(compiled.merge.contracted, list(compiled.specs))
    second = emit_model(again.merge.contracted, list(again.specs))
    assert first.split("class SPDNN", 1)[1] == second.split("class SPDNN", 1)[1]
    assert graph_cost(compiled.merge.contracted).params == 17937  # the spec's header says so


def test_figures_draw_the_kind() -> None:
    figures = figures_for(_compiled().merge)
    model, network = figures["model"].source, figures["network-sep"].source
    for source in (model, network):
        assert "5×5 depthwise-separable conv" in source and "rounded,filled,dashed" in source
    assert source.count("rounded,filled,dashed") == 2  # the two kD layers; 3C boxes stay solid


def test_emitted_code_is_ruff_clean_also_when_a_line_must_wrap(tmp_path: Path) -> None:
    # 2 × 65536 channels (pooled by 2 and 4) concatenated into an 11D4P layer: its depthwise
    # call passes 79 columns, so it is written one argument per line.
    layers = [f"{{id: a{p}, label: 1C{p}P, filters: 65536, from: [input]}}" for p in (2, 4)]
    layers.append("{label: 11D4P, filters: 2, from: [a2, a4]}")
    wide = "name: wide\ninput: {channels: 1, height: 44, width: 44}\nlayers:\n" + "".join(
        f"  - {layer}\n" for layer in layers
    )
    wide += "output: {label: 1C}\n"
    for name, text in (("sep", SPEC), ("wide", wide)):
        compiled = _compiled(text, f"{name}.yaml")
        (tmp_path / f"{name}.py").write_text(emit_model(compiled.merge.contracted, []))
    assert "                groups=131072,\n" in (tmp_path / "wide.py").read_text()
    ruff = [sys.executable, "-m", "ruff"]
    for width in ("79", "100"):
        fmt = [*ruff, "format", "--check", "--isolated", "--line-length", width, str(tmp_path)]
        assert subprocess.run(fmt, capture_output=True).returncode == 0
    # E501 is checked on the code below: the embedded SPEC's YAML lines may pass 100 columns
    # (PyYAML's width is a soft limit), as they may for any spec with long layer entries.
    check = [*ruff, "check", "--isolated", "--select", "E,F,W,B", "--ignore", "E501"]
    result = subprocess.run([*check, str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout
    for path in tmp_path.glob("*.py"):
        code = path.read_text().split("class SPDNN", 1)[1]
        assert max(len(line) for line in code.splitlines()) <= 79
