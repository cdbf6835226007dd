"""The Python API (``spdnn_compiler.compile``) and GraphML: the same texts as the CLI writes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
from click.testing import CliRunner
from helpers import PAPER_SPECS, ROOT

import spdnn_compiler
from spdnn_compiler.cli import main
from spdnn_compiler.errors import SpecError, ToolError

RELATIVE = [f"specs/paper/{p.name}" for p in PAPER_SPECS]


@pytest.fixture
def paper(monkeypatch: pytest.MonkeyPatch) -> spdnn_compiler.api.Merged:
    monkeypatch.chdir(ROOT)  # repo-relative paths, as generated/ names them
    return spdnn_compiler.compile(RELATIVE)


def test_the_api_gives_the_generated_files(paper: spdnn_compiler.api.Merged) -> None:
    generated = ROOT / "generated"
    assert paper.model_source(output_path="generated/model.py") == (
        generated / "model.py"
    ).read_text(encoding="utf-8")
    assert paper.graph_json() == (generated / "graph.json").read_text(encoding="utf-8")
    assert paper.spec_yaml() == (generated / "merged.yaml").read_text(encoding="utf-8")
    assert paper.networks == tuple(f"net{i}" for i in range(1, 9))
    assert (
        paper.summary().splitlines()[1]
        == "layers:     76 in the separate networks -> 23 contracted"
    )
    assert "class DepthNet(nn.Module):" in paper.model_source(class_name="DepthNet")
    assert "--class-name DepthNet" in paper.model_source(class_name="DepthNet")


def test_options_reach_the_model_and_its_regenerate_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    merged = spdnn_compiler.compile(RELATIVE[:2], input_channels=2, on_conflict="first")
    source = merged.model_source()
    assert "INPUT_SHAPE = (2, 80, 264)" in source
    assert "--input-channels 2 --on-conflict first" in source
    assert spdnn_compiler.compile("specs/paper/net1.yaml").networks == ("net1",)


def _from_json(data: dict[str, object]) -> nx.DiGraph:
    """An independent reading of graph.json as a networkx graph."""
    g = nx.DiGraph()
    for n in data["nodes"]:  # type: ignore[attr-defined]
        g.add_node(n["id"], **{k: v for k, v in n.items() if k != "id"})
    for e in data["edges"]:  # type: ignore[attr-defined]
        g.add_edge(
            e["source"],
            e["target"],
            **{k: v for k, v in e.items() if k not in ("source", "target")},
        )
    return g


def test_to_networkx_is_graph_json(paper: spdnn_compiler.api.Merged) -> None:
    graph = paper.to_networkx()
    reference = _from_json(json.loads((ROOT / "generated" / "graph.json").read_text()))
    assert nx.is_isomorphic(graph, reference, node_match=dict.__eq__, edge_match=dict.__eq__)
    assert set(graph.nodes) == set(reference.nodes) and set(graph.edges) == set(reference.edges)
    k = graph.nodes["K"]
    assert set(k) == {"label", "distance", "networks", "shape", "provenance"}
    assert (k["label"], k["distance"], k["networks"], k["shape"]) == (
        "3C2P",
        4,
        ["net2", "net6"],
        [16, 40, 132],
    )
    assert k["provenance"] == [
        {"network": "net2", "layer": 4, "id": None},
        {"network": "net6", "layer": 4, "id": None},
    ]
    assert graph.edges["K", "N"] == {
        "op": "unpool",
        "factor": 2,
        "mode": "repeat",
        "networks": ["net2"],
    }
    assert graph.graph["input_shape"] == [1, 80, 264]
    assert nx.is_directed_acyclic_graph(graph)
    assert list(nx.topological_sort(graph))[0] == "input"


def test_bad_arguments_are_plain_errors(paper: spdnn_compiler.api.Merged, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="is a Python keyword"):
        paper.model_source(class_name="class")
    with pytest.raises(ValueError, match="spec name"):
        paper.spec_yaml(name="two words")
    with pytest.raises(ValueError, match="on_conflict"):
        spdnn_compiler.compile(RELATIVE, on_conflict="last")
    with pytest.raises(ValueError, match="input_channels"):
        spdnn_compiler.compile(RELATIVE, input_channels=0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("layers: [3Q]\n")
    with pytest.raises(SpecError) as info:
        spdnn_compiler.compile([bad])
    assert info.value.location is not None and info.value.location.line == 1


def test_importing_the_package_loads_nothing_else() -> None:
    code = "import sys, spdnn_compiler; print(' '.join(sorted(sys.modules)))"
    loaded = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout.split()
    ours = {m for m in loaded if m.startswith("spdnn_compiler")}
    assert ours == {"spdnn_compiler", "spdnn_compiler.version"}
    heavy = {"torch", "numpy", "networkx", "pydantic", "jinja2", "yaml", "click"}
    assert not heavy & {m.split(".")[0] for m in loaded}


def test_without_networkx_the_error_says_how_to_install_it(
    paper: spdnn_compiler.api.Merged, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "networkx", None)  # makes `import networkx` fail
    with pytest.raises(ToolError, match="pip install networkx"):
        paper.to_networkx()
    out = tmp_path / "m.py"
    args = ["merge", *RELATIVE[:1], "-o", str(out), "--graphml", str(tmp_path / "g.graphml")]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2
    assert "pip install networkx" in result.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_merge_writes_graphml(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.chdir(ROOT)
    path = tmp_path / "graph.graphml"
    args = ["merge", *RELATIVE, "-o", str(tmp_path / "m.py"), "--graphml", str(path)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.stderr
    read = nx.read_graphml(path)
    reference = _from_json(json.loads((ROOT / "generated" / "graph.json").read_text()))
    assert set(read.nodes) == set(reference.nodes) and set(read.edges) == set(reference.edges)
    for node, attrs in reference.nodes(data=True):
        got = read.nodes[node]
        assert (got["label"], got["distance"]) == (attrs["label"], attrs["distance"])
        assert json.loads(got["provenance"]) == attrs["provenance"]
        assert json.loads(got["networks"]) == attrs["networks"]
    assert read.edges["K", "N"]["mode"] == "repeat" and "mode" not in read.edges["input", "A"]
    again = tmp_path / "again.graphml"
    CliRunner().invoke(main, [*args[:-1], str(again)])
    assert again.read_bytes() == path.read_bytes()  # deterministic
