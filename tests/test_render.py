"""Figures: golden DOT for the paper specs, SVG contents, readable layouts, and the no-dot path.

Goldens live in tests/golden/render/; ``SPDNN_UPDATE_GOLDEN=1 pytest tests/test_render.py``
rewrites them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from helpers import PAPER_SPECS, ROOT, check_golden

from spdnn_compiler.build import build_network
from spdnn_compiler.contract import Merge, merge
from spdnn_compiler.errors import ToolError
from spdnn_compiler.render import KINDS, figures_for, write_contracted_svg
from spdnn_compiler.render.cli import render_command
from spdnn_compiler.render.graphviz import DOT_MISSING, find_dot, render_bytes
from spdnn_compiler.spec import load_spec

SVG = "{http://www.w3.org/2000/svg}"
needs_dot = pytest.mark.skipif(find_dot() is None, reason="Graphviz 'dot' is not installed")
PAPER_STEMS = [f"network-net{i}" for i in range(1, 9)] + ["parallel", "contracted", "model"]


def merged(paths: list[Path]) -> Merge:
    """Merge spec files in the given order."""
    return merge(tuple(build_network(load_spec(p)) for p in paths))


@pytest.fixture(scope="module")
def paper() -> Merge:
    """The merge of the eight paper specs."""
    return merged(PAPER_SPECS)


def svg_nodes(path: Path) -> dict[str, list[str]]:
    """Node title → the texts drawn in that node, from an SVG written by dot."""
    root = ET.parse(path).getroot()
    nodes: dict[str, list[str]] = {}
    for group in root.iter(f"{SVG}g"):
        if group.get("class") == "node":
            title = group.find(f"{SVG}title")
            assert title is not None and title.text
            nodes[title.text] = ["".join(t.itertext()) for t in group.iter(f"{SVG}text")]
    return nodes


def test_figures_are_named_and_ordered(paper: Merge) -> None:
    assert list(figures_for(paper)) == PAPER_STEMS
    assert list(figures_for(paper, ["contracted", "model"])) == ["contracted", "model"]
    assert list(figures_for(paper, ["networks"])) == PAPER_STEMS[:8]
    with pytest.raises(ValueError, match="unknown figure kinds: fig2"):
        figures_for(paper, ["fig2"])


def test_golden_dot_for_the_paper_specs(paper: Merge) -> None:
    for stem, figure in figures_for(paper).items():
        check_golden(f"render/{stem}.dot", figure.source)


def test_dot_is_deterministic_across_processes(paper: Merge) -> None:
    """A fresh interpreter with another hash seed writes byte-identical DOT."""
    code = (
        "import glob;from spdnn_compiler.build import build_network;"
        "from spdnn_compiler.contract import merge;from spdnn_compiler.spec import load_spec;"
        "from spdnn_compiler.render import figures_for;import sys;"
        "paths=sorted(glob.glob('specs/paper/*.yaml'));"
        "m=merge(tuple(build_network(load_spec(p)) for p in paths));"
        "sys.stdout.write('\\x00'.join(f.source for f in figures_for(m).values()))"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, check=True
    ).stdout.decode("utf-8")
    assert out == "\x00".join(f.source for f in figures_for(paper).values())
    assert "torch" not in out


def test_same_distance_nodes_share_a_rank(paper: Merge) -> None:
    source = figures_for(paper, ["contracted"])["contracted"].source
    for distance in {n.distance for n in paper.contracted.nodes}:
        assert f"subgraph distance_{distance} {{\n\t\trank=same" in source
    assert "rankdir=LR" in source


def test_render_does_not_import_torch() -> None:
    code = (
        "import sys, spdnn_compiler.render, spdnn_compiler.render.cli;"
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


@needs_dot
def test_contracted_svg_has_one_node_per_contracted_node(paper: Merge, tmp_path: Path) -> None:
    path = tmp_path / "graph.svg"
    write_contracted_svg(paper, path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["graph.svg"]  # no .dot left behind
    nodes = svg_nodes(path)
    assert len(nodes) == len(paper.contracted.nodes) == 24
    assert set(nodes) == {n.id for n in paper.contracted.nodes}
    for node in paper.contracted.layers():
        texts = nodes[node.id]
        assert node.letter in texts
        assert f"({node.label}, {node.distance})" in texts
        # the node carries one numbered tag per network that shares it
        tags = [t for t in texts if t.isdigit()]
        assert tags == [n.removeprefix("net") for n in node.networks]
    assert "(3C2P, 4)" in nodes["K"] and nodes["N"][-4:] == ["1", "2", "3", "4"]
    legend = "".join(ET.parse(path).getroot().itertext())
    for name in (f"net{i}" for i in range(1, 9)):
        assert name in legend


@needs_dot
def test_render_cli_writes_exactly_the_requested_files(tmp_path: Path, paper: Merge) -> None:
    out = tmp_path / "figs"
    result = CliRunner().invoke(render_command, [*map(str, PAPER_SPECS), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{s}.svg" for s in PAPER_STEMS)
    assert result.output.count("wrote ") == len(PAPER_STEMS)
    for stem in PAPER_STEMS:
        ET.parse(out / f"{stem}.svg")  # every SVG is well-formed XML
    parallel = svg_nodes(out / "parallel.svg")
    assert len(parallel) == len(paper.parallel.nodes) == 70
    assert sum("A" in texts for texts in parallel.values()) == 8  # A once per network
    model = svg_nodes(out / "model.svg")
    concats = [t for t in model if t.startswith("concat.")]
    assert sorted(concats) == ["concat.N", "concat.O", "concat.output"]
    assert "64×80×264" in model["concat.N"] and "64×10×33" in model["concat.O"]
    assert "16×40×132" in model["K"] and "INPUT" in model["input"]
    assert "OUTPUT" in "".join(model["output"]) and "1×80×264" in model["output"]
    edges = "".join(ET.parse(out / "model.svg").getroot().itertext())
    for step in ("max pool 8×8", "repeat unpool 2×2", "flatten", "view as 16×10×33"):
        assert step in edges


@needs_dot
def test_single_network_render(tmp_path: Path) -> None:
    spec = ROOT / "specs" / "paper" / "net6.yaml"
    args = [str(spec), "-o", str(tmp_path), "--only", "networks", "--only", "contracted"]
    result = CliRunner().invoke(render_command, [*args, "--format", "svg"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["contracted.svg", "network-net6.svg"]
    nodes = svg_nodes(tmp_path / "network-net6.svg")
    net = build_network(load_spec(spec))
    steps = [e for e in net.edges if e.op != "none"]
    assert len(nodes) == 2 * len(net.nodes) + len(steps) == 29
    texts = [t for node in nodes.values() for t in node]
    for label in ("(3C, 1)", "(3C2P, 4)", "(30F, 7)", "(5280F, 8)", "(3C, 10)", "(3C, 11)"):
        assert label in texts
    for layer_text in ("3×3 conv", "16 filters", "30 units", "5280 units", "1×80×264"):
        assert layer_text in texts
    for step in ("max pool 2×2", "max pool 4×4", "repeat unpool 8×8", "view as 16×10×33"):
        assert step in texts
    assert len(svg_nodes(tmp_path / "contracted.svg")) == len(net.nodes)


@needs_dot
def test_png_pdf_and_keep_dot(tmp_path: Path, paper: Merge) -> None:
    spec = str(ROOT / "specs" / "paper" / "net1.yaml")
    for fmt, magic in (("png", b"\x89PNG"), ("pdf", b"%PDF")):
        out = tmp_path / fmt
        args = [spec, "-o", str(out), "--only", "contracted", "--format", fmt, "--keep-dot"]
        result = CliRunner().invoke(render_command, args)
        assert result.exit_code == 0, result.output
        assert sorted(p.name for p in out.iterdir()) == ["contracted.dot", f"contracted.{fmt}"]
        assert (out / f"contracted.{fmt}").read_bytes().startswith(magic)
    one = merged([ROOT / "specs" / "paper" / "net1.yaml"])
    source = figures_for(one, ["contracted"])["contracted"].source
    assert (tmp_path / "pdf" / "contracted.dot").read_text(encoding="utf-8") == source
    dot = find_dot()
    assert dot is not None
    assert render_bytes(source, "pdf", dot) == (tmp_path / "pdf" / "contracted.pdf").read_bytes()


def _boxes(figure_source: str) -> Iterator[tuple[str, float, float, float, float]]:
    """(what, x0, y0, x1, y1) of every node and edge label in dot's layout, in points."""
    dot = find_dot()
    assert dot is not None
    layout = json.loads(render_bytes(figure_source, "json", dot))
    for obj in layout.get("objects", []):
        if "pos" in obj and obj.get("style") != "invis":
            x, y = map(float, obj["pos"].split(","))
            w, h = float(obj["width"]) * 36, float(obj["height"]) * 36
            yield f"node {obj['name']}", x - w, y - h, x + w, y + h
    for edge in layout.get("edges", []):
        for op in edge.get("_ldraw_", []):
            if op["op"] == "T":
                x, y, w = op["pt"][0], op["pt"][1], op["width"] / 2
                yield f"label {op['text']}", x - w, y - 2, x + w, y + 9


@needs_dot
@pytest.mark.parametrize("stem", ["network-net5", "parallel", "contracted", "model"])
def test_layouts_have_no_overlapping_nodes_or_labels(paper: Merge, stem: str) -> None:
    boxes = list(_boxes(figures_for(paper)[stem].source))
    assert len(boxes) > 20
    for i, (a, ax0, ay0, ax1, ay1) in enumerate(boxes):
        for b, bx0, by0, bx1, by1 in boxes[i + 1 :]:
            overlap = min(ax1, bx1) - max(ax0, bx0) > 1 and min(ay1, by1) - max(ay0, by0) > 1
            assert not overlap, f"{stem}: {a} overlaps {b}"


def _hide_dot(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    empty = tmp_path / "empty-path"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    assert find_dot() is None
    return empty


def test_without_dot_the_cli_writes_dot_files_and_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _hide_dot(monkeypatch, tmp_path)
    out = tmp_path / "figs"
    result = CliRunner().invoke(render_command, [*map(str, PAPER_SPECS), "-o", str(out)])
    assert result.exit_code == 2
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{s}.dot" for s in PAPER_STEMS)
    assert result.stderr.splitlines() == [f"error: {DOT_MISSING}"]
    paper = merged(PAPER_SPECS)
    for stem, figure in figures_for(paper).items():
        assert (out / f"{stem}.dot").read_text(encoding="utf-8") == figure.source


def test_without_dot_spdnnc_render_exits_non_zero(tmp_path: Path) -> None:
    """The real command, registered in spdnnc, in a process whose PATH has no dot."""
    empty = tmp_path / "empty-path"
    empty.mkdir()
    out = tmp_path / "figs"
    code = "from spdnn_compiler.cli import main; main()"
    spec = str(ROOT / "specs" / "paper" / "net2.yaml")
    args = ["render", spec, "-o", str(out), "--only", "contracted"]
    env = {**os.environ, "PATH": str(empty)}
    done = subprocess.run(
        [sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, check=False
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [f"error: {DOT_MISSING}"]
    assert "apt-get install -y graphviz" in done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["contracted.dot"]


def test_write_contracted_svg_without_dot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, paper: Merge
) -> None:
    _hide_dot(monkeypatch, tmp_path)
    path = tmp_path / "out" / "graph.svg"
    with pytest.raises(ToolError, match="apt-get install -y graphviz"):
        write_contracted_svg(paper, path)
    assert not path.exists()
    source = (tmp_path / "out" / "graph.dot").read_text(encoding="utf-8")
    assert source == figures_for(paper, ["contracted"])["contracted"].source
    for letter in "ABCDEFGHIJKLMNOPQRSTUV":
        assert f"<b>{letter}</b>" in source


def test_bad_spec_is_reported_like_every_other_command(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("layers:\n  - 3Q\n", encoding="utf-8")
    result = CliRunner().invoke(render_command, [str(bad), "-o", str(tmp_path / "figs")])
    assert result.exit_code == 2
    assert "bad.yaml:2" in result.stderr and "unknown label '3Q'" in result.stderr
    assert not (tmp_path / "figs").exists()


def test_kinds_are_the_cli_choices() -> None:
    result = CliRunner().invoke(render_command, ["x.yaml", "-o", "d", "--only", "fig2"])
    assert result.exit_code == 2
    for kind in KINDS:
        assert kind in result.output


DAG = """name: skip
input: {channels: 2, height: 16, width: 16}
defaults: {filters: 4}
layers:
  - {label: 3C, id: a}
  - {label: 3C2P, id: b}
  - {label: 3C, from: [a, b]}
  - 128F
  - 3C2P
"""


@needs_dot
def test_dag_network_with_segmentation_input(tmp_path: Path, write_specs: Any) -> None:
    (spec,) = write_specs(skip=DAG)
    out = tmp_path / "figs"
    result = CliRunner().invoke(render_command, [str(spec), "-o", str(out)])
    assert result.exit_code == 0, result.output
    network = svg_nodes(out / "network-skip.svg")
    assert "8×16×16" in network["concat.skip/3"]  # 4 + 4 channels at full resolution
    assert "gray image + segmentation" in network["layer.input"]
    model = svg_nodes(out / "model.svg")
    assert [n for n in model if n.startswith("concat.")] == ["concat.C"]
    assert model["input"] == ["INPUT", "2×16×16", "ch 0: gray image", "ch 1: segmentation map"]
    contracted = svg_nodes(out / "contracted.svg")
    assert set(contracted) == {"input", "A", "B", "C", "D", "E", "output"}


def test_unwritable_output_folder_is_a_plain_error(tmp_path: Path) -> None:
    """Root ignores permissions, so the folder is made impossible: its parent is a file."""
    blocker = tmp_path / "file"
    blocker.write_text("", encoding="utf-8")
    args = [str(PAPER_SPECS[0]), "-o", str(blocker / "figs"), "--keep-dot"]
    result = CliRunner().invoke(render_command, args)
    assert result.exit_code == 2, result.output
    assert "cannot write" in result.stderr and "Traceback" not in result.stderr
    assert result.stdout == ""  # nothing is reported written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def chain_merge(tmp_path: Path, layers: int) -> Merge:
    """The merge of one chain of ``layers`` 3C layers (a long, one-node-per-column figure)."""
    spec = tmp_path / "chain.yaml"
    body = "".join("  - 3C\n" for _ in range(layers))
    spec.write_text(
        f"name: chain\ninput: {{channels: 1, height: 8, width: 8}}\n"
        f"defaults: {{filters: 2}}\nlayers:\n{body}",
        encoding="utf-8",
    )
    return merged([spec])


def test_long_chains_wrap_into_rows_of_twenty_columns(tmp_path: Path) -> None:
    figures = figures_for(chain_merge(tmp_path, 95))  # 97 columns with input and output
    for figure in figures.values():
        source = figure.source
        assert "subgraph distance_" not in source
        assert [f"cluster_row_{r}" in source for r in range(6)] == [True] * 5 + [False]
        assert [f"place_{p} {{" in source for p in range(21)] == [True] * 20 + [False]
    short = figures_for(chain_merge(tmp_path, 18))["contracted"].source  # 20 columns
    assert "cluster_row_" not in short and "subgraph distance_19 {" in short


@needs_dot
@pytest.mark.parametrize("stem", ["network-chain", "contracted", "model", "parallel"])
def test_wrapped_rows_stack_and_read_left_to_right(tmp_path: Path, stem: str) -> None:
    from spdnn_compiler.render.dotsource import ROW

    merge = chain_merge(tmp_path, 298)  # 300 columns: 15 rows
    source = figures_for(merge)[stem].source
    dot = find_dot()
    assert dot is not None
    layout = json.loads(render_bytes(source, "json", dot))
    pos = {
        o["name"]: tuple(map(float, o["pos"].split(","))) for o in layout["objects"] if "pos" in o
    }
    graph = merge.networks[0] if stem.startswith("network") else merge.contracted
    prefix = "layer." if stem.startswith("network") else ""
    columns = [node.id for node in graph.nodes]  # a chain: one node per distance
    if stem == "parallel":
        columns = [node.id for node in merge.parallel.nodes]
    assert len(columns) == 300
    xy = [pos[prefix + c] for c in columns]
    width, height = (float(v) for v in layout["bb"].split(",")[2:])
    assert width < 4000 and height < 6000, (width, height)  # points; one row was 32,000 px
    for i in range(1, len(xy)):
        same_row = i % ROW != 0
        if same_row:  # left to right along a row, on one line
            assert xy[i][0] > xy[i - 1][0] and abs(xy[i][1] - xy[i - 1][1]) < 20
        else:  # the next row starts at the left, below
            assert xy[i][0] < xy[i - 1][0] and xy[i][1] < xy[i - 1][1]
    if stem.startswith("network"):  # the layer row stays above the graph row
        assert all(pos[f"layer.{c}"][1] > pos[f"graph.{c}"][1] for c in columns)
    boxes = list(_boxes(source))
    for i, (a, ax0, ay0, ax1, ay1) in enumerate(boxes):
        for b, bx0, by0, bx1, by1 in boxes[i + 1 : i + 60]:
            overlap = min(ax1, bx1) - max(ax0, bx0) > 1 and min(ay1, by1) - max(ay0, by0) > 1
            assert not overlap, f"{stem}: {a} overlaps {b}"


@needs_dot
def test_wrapped_figures_of_several_networks_keep_rows_apart(tmp_path: Path) -> None:
    """Three different 45-layer networks with a skip: rows of several nodes per column."""
    paths = []
    for kernel in (1, 3, 5):  # different labels: nothing contracts
        layers = [f"  - {{label: {kernel}C, id: first}}\n"]
        layers += [f"  - {kernel}C\n"] * 42 + [f"  - {{label: {kernel}C, id: last}}\n"]
        layers.append(f"  - {{label: {kernel}C, from: [first, last]}}\n")
        spec = tmp_path / f"k{kernel}.yaml"
        spec.write_text(
            "input: {channels: 1, height: 8, width: 8}\ndefaults: {filters: 2}\n"
            "layers:\n" + "".join(layers),
            encoding="utf-8",
        )
        paths.append(spec)
    merge = merged(paths)
    dot = find_dot()
    assert dot is not None
    for stem in ("parallel", "model"):
        source = figures_for(merge)[stem].source
        assert "cluster_row_2" in source
        layout = json.loads(render_bytes(source, "json", dot))
        graph = merge.parallel if stem == "parallel" else merge.contracted
        ys = {o["name"]: float(o["pos"].split(",")[1]) for o in layout["objects"] if "pos" in o}
        columns = sorted({n.distance for n in graph.nodes})
        row = {n.id: columns.index(n.distance) // 20 for n in graph.nodes}
        for r in range(max(row.values())):
            lowest = min(ys[i] for i in row if row[i] == r)
            assert all(ys[i] < lowest for i in row if row[i] == r + 1), f"{stem}: rows mix"
        boxes = list(_boxes(source))
        for i, (a, ax0, ay0, ax1, ay1) in enumerate(boxes):
            for b, bx0, by0, bx1, by1 in boxes[i + 1 :]:
                overlap = min(ax1, bx1) - max(ax0, bx0) > 1 and min(ay1, by1) - max(ay0, by0) > 1
                assert not overlap, f"{stem}: {a} overlaps {b}"
