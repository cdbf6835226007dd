"""The CLI as a user runs it: merge, explain, schema, --help; no torch on the compiler side."""

from __future__ import annotations

import json
import os
import shlex
import stat
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
import yaml
from click.testing import CliRunner, Result
from helpers import PAPER_SPECS, ROOT

from spdnn_compiler.cli import main


def test_merge_writes_model_graph_and_spec(tmp_path: Path) -> None:
    out = tmp_path / "model.py"
    graph, spec = tmp_path / "graph.json", tmp_path / "merged.yaml"
    args = ["merge", *map(str, PAPER_SPECS), "-o", str(out), "--graph", str(graph)]
    result = CliRunner().invoke(main, [*args, "--emit-spec", str(spec), "--class-name", "Depth"])
    assert result.exit_code == 0, result.output
    assert "networks:   8 (net1, net2, net3, net4, net5, net6, net7, net8)" in result.stdout
    assert "layers:     76 in the separate networks -> 23 contracted" in result.stdout
    assert "parameters: 380,783 merged vs 1,412,480 separate (×0.27)" in result.stdout
    assert "class Depth(nn.Module):" in out.read_text()
    data = json.loads(graph.read_text())
    nodes = {n["id"]: n for n in data["nodes"]}
    assert nodes["K"] == {
        "id": "K",
        "label": "3C2P",
        "distance": 4,
        "networks": ["net2", "net6"],
        "shape": [16, 40, 132],
        "provenance": [
            {"network": "net2", "layer": 4, "id": None},
            {"network": "net6", "layer": 4, "id": None},
        ],
    }
    assert nodes["S"]["shape"] == [30] and nodes["input"]["distance"] == 0
    edge = next(e for e in data["edges"] if (e["source"], e["target"]) == ("A", "C"))
    assert (edge["op"], edge["factor"], edge["mode"]) == ("pool", 2, "max")
    assert {e["op"] for e in data["edges"]} == {"none", "pool", "unpool", "flatten", "view"}
    assert yaml.safe_load(spec.read_text())["name"] == "merged"


def test_input_channels_override(tmp_path: Path) -> None:
    out = tmp_path / "m.py"
    result = CliRunner().invoke(
        main, ["merge", *map(str, PAPER_SPECS), "-o", str(out), "--input-channels", "2"]
    )
    assert result.exit_code == 0
    text = out.read_text()
    assert "INPUT_SHAPE = (2, 80, 264)" in text and "nn.Conv2d(2, 16" in text
    assert "--input-channels 2" in text  # the regenerate line keeps the option


def test_explain_prints_the_letter_table() -> None:
    result = CliRunner().invoke(main, ["explain", *map(str, PAPER_SPECS)])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0].split() == [
        "node",
        "label",
        "dist",
        "networks",
        "inputs",
        "output",
        "params",
        "FLOPs",
    ]
    row = next(line.split() for line in lines if line.startswith("N "))
    assert row[:4] == ["N", "3C", "5", "net1,net2,net3,net4"]
    assert row[4:8] == ["J", "K(unpool2)", "L(unpool4)", "M(unpool8)"]
    assert row[8:] == ["16×80×264", "9,248", "389,283,840"]  # 9·64·16 + 2·16; 2·9·64·16·80·264


def test_schema_is_valid_json() -> None:
    result = CliRunner().invoke(main, ["schema"])
    assert result.exit_code == 0
    assert json.loads(result.stdout)["title"] == "SPDNN network spec"


def test_no_specs_is_a_usage_error() -> None:
    result = CliRunner().invoke(main, ["merge", "-o", "x.py"])
    assert result.exit_code == 2 and "give at least one spec file" in result.output


def test_help_explains_every_registered_command() -> None:
    """Every command that main registers is listed in the top help and has its own --help."""
    assert {"merge", "explain", "schema", "render", "data", "stereo"} <= set(main.commands)
    top = CliRunner().invoke(main, ["--help"])
    assert top.exit_code == 0
    listed = top.stdout.split("Commands:", 1)[1].split()
    for name, command in main.commands.items():
        assert name in listed, f"{name} is missing from spdnnc --help"
        result = CliRunner().invoke(main, [name, "--help"])
        assert result.exit_code == 0, result.output
        assert f"Usage: main {name}" in result.stdout
        for sub in getattr(command, "commands", {}):
            assert CliRunner().invoke(main, [name, sub, "--help"]).exit_code == 0
    merge_help = CliRunner().invoke(main, ["merge", "--help"]).stdout
    for option in ("--graph", "--emit-spec", "--class-name", "--input-channels", "--svg"):
        assert option in merge_help


def test_compiler_side_never_imports_torch(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "from spdnn_compiler.cli import main\n"
        f"args = ['merge', *{[str(p) for p in PAPER_SPECS]!r}, '-o', {str(tmp_path / 'm.py')!r}]\n"
        "try:\n    main(args)\nexcept SystemExit:\n    pass\n"
        "for cmd in (['explain', *args[1:-2]], ['schema']):\n"
        "    try:\n        main(cmd)\n    except SystemExit:\n        pass\n"
        "heavy = sorted(m for m in ('torch', 'numpy', 'cv2') if m in sys.modules)\n"
        "print('HEAVY', heavy)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert "HEAVY []" in result.stdout, result.stdout + result.stderr
    assert (tmp_path / "m.py").exists()


def test_console_script_exit_status(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("layers:\n  - 3Q\n")
    exe = Path(sys.executable).with_name("spdnnc")
    result = subprocess.run(
        [str(exe), "merge", str(bad), "-o", str(tmp_path / "m.py")], capture_output=True, text=True
    )
    assert result.returncode == 2
    assert result.stderr.startswith(f"{bad}:2: layer 1 (3Q): unknown label '3Q'")
    assert "Traceback" not in result.stderr


def _merge(*args: str) -> Result:
    return CliRunner().invoke(main, ["merge", *args])


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("F", "already a name in the emitted file"),
        ("nn", "already a name"),
        ("INPUT_SHAPE", "already a name"),
        ("class", "is a Python keyword"),
        ("2net", "not a Python identifier"),
    ],
)
def test_class_names_that_would_break_the_model(tmp_path: Path, name: str, why: str) -> None:
    result = _merge(str(PAPER_SPECS[1]), "-o", str(tmp_path / "m.py"), "--class-name", name)
    assert result.exit_code == 2 and why in result.stderr
    assert "Invalid value for '--class-name'" in result.stderr  # a usage error, before any work
    assert not (tmp_path / "m.py").exists()


def test_refuses_to_overwrite_an_input_spec(tmp_path: Path) -> None:
    spec = tmp_path / "n1.yaml"
    spec.write_text(PAPER_SPECS[0].read_text())
    result = _merge(str(spec), "-o", str(spec))
    assert result.exit_code == 2 and "refusing to overwrite an input spec" in result.stderr
    assert spec.read_text() == PAPER_SPECS[0].read_text()


def test_unwritable_output_is_a_plain_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = _merge(str(PAPER_SPECS[0]), "-o", str(blocker / "sub" / "m.py"))
    assert result.exit_code == 2
    assert result.stderr.startswith(f"{blocker / 'sub' / 'm.py'}: cannot write")
    assert "Traceback" not in result.stderr


def test_merge_writes_all_outputs_or_none(tmp_path: Path) -> None:
    """An output that cannot be written (here its folder is a file, which stops root too) fails
    the merge with a plain error before any other output is written."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    out, graph = tmp_path / "m.py", tmp_path / "g.json"
    for bad in (["--svg", str(blocker / "c.svg")], ["--emit-spec", str(blocker / "m.yaml")]):
        result = _merge(str(PAPER_SPECS[0]), "-o", str(out), "--graph", str(graph), *bad)
        assert result.exit_code == 2, result.output
        assert result.stderr.startswith(f"{bad[1]}: cannot write")
        assert "Traceback" not in result.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_two_outputs_with_one_path(tmp_path: Path) -> None:
    out = tmp_path / "m.py"
    result = _merge(str(PAPER_SPECS[0]), "-o", str(out), "--graph", str(tmp_path / "." / "m.py"))
    assert result.exit_code == 2 and "two outputs are given the same path" in result.stderr
    assert not out.exists()


def test_write_all_stages_every_file_before_renaming(tmp_path: Path) -> None:
    from spdnn_compiler.errors import OutputError
    from spdnn_compiler.fileio import write_all

    (tmp_path / "old.txt").write_text("old")
    (tmp_path / "file").write_text("")
    files = {tmp_path / "old.txt": "new", tmp_path / "file" / "x.txt": b"x"}
    with pytest.raises(OutputError, match="cannot write"):
        write_all(files)
    assert (tmp_path / "old.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "old.txt"]  # no temp left
    assert write_all({tmp_path / "a" / "b.txt": "b"}) == [tmp_path / "a" / "b.txt"]
    long = tmp_path / ("n" * 250)  # near the name-length limit: the temporary still fits
    assert write_all({long: "x"}) == [long] and long.read_text() == "x"


def test_written_files_follow_the_umask(tmp_path: Path) -> None:
    out = tmp_path / "m.py"
    old = os.umask(0o022)
    try:
        assert _merge(str(PAPER_SPECS[0]), "-o", str(out)).exit_code == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


def test_written_back_specs_merge_with_each_other(tmp_path: Path) -> None:
    m14, m58 = tmp_path / "m14.yaml", tmp_path / "m58.yaml"
    assert (
        _merge(
            *map(str, PAPER_SPECS[:4]), "-o", str(tmp_path / "a.py"), "--emit-spec", str(m14)
        ).exit_code
        == 0
    )
    assert (
        _merge(
            *map(str, PAPER_SPECS[4:]), "-o", str(tmp_path / "b.py"), "--emit-spec", str(m58)
        ).exit_code
        == 0
    )
    assert yaml.safe_load(m14.read_text())["name"] == "m14"
    both = tmp_path / "both.yaml"
    result = _merge(str(m14), str(m58), "-o", str(tmp_path / "c.py"), "--emit-spec", str(both))
    assert result.exit_code == 0, result.stderr
    everything = tmp_path / "all.yaml"
    assert (
        _merge(
            *map(str, PAPER_SPECS), "-o", str(tmp_path / "d.py"), "--emit-spec", str(everything)
        ).exit_code
        == 0
    )
    body = lambda p: p.read_text().split("\n", 2)[2]  # noqa: E731 - skip comment and name lines
    assert body(both) == body(everything)


def test_the_same_spec_twice_is_idempotent(tmp_path: Path) -> None:
    once, twice = tmp_path / "once.py", tmp_path / "twice.py"
    assert _merge(str(PAPER_SPECS[0]), "-o", str(once)).exit_code == 0
    assert _merge(str(PAPER_SPECS[0]), str(PAPER_SPECS[0]), "-o", str(twice)).exit_code == 0
    assert once.read_text().split('"""', 1)[1] == twice.read_text().split('"""', 1)[1]


def test_two_different_specs_with_one_name(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("name: net\nlayers: [{label: 3C, filters: 4}]\n")
    b.write_text("name: net\nlayers: [{label: 3C, filters: 8}]\n")
    result = _merge(str(a), str(b), "-o", str(tmp_path / "m.py"))
    assert result.exit_code == 2
    assert result.stderr.startswith(f"{b}:1: two different specs are both named 'net'")
    assert f"{a}:1: note" in result.stderr


def test_on_conflict_first_keeps_the_first_specs_options(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("layers: [{label: 3C, filters: 4}]\n")
    b.write_text("layers: [{label: 3C, filters: 8}]\n")
    out = tmp_path / "m.py"
    assert _merge(str(a), str(b), "-o", str(out)).exit_code == 2
    result = _merge(str(a), str(b), "-o", str(out), "--on-conflict", "first")
    assert result.exit_code == 0, result.stderr
    assert "nn.Conv2d(1, 4, kernel_size=3" in out.read_text()
    assert "--on-conflict first" in out.read_text()


def test_explain_names_the_pooling_mode(tmp_path: Path) -> None:
    paths = sorted((ROOT / "examples" / "denoise").glob("*.yaml"))
    table = CliRunner().invoke(main, ["explain", *map(str, paths)]).stdout
    assert "A(avgpool4)" in table and "G(bilinear4)" in table and "B(flatten)" in table


def test_merge_svg_without_dot_writes_the_dot_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    empty = tmp_path / "empty-path"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    out, svg = tmp_path / "m.py", tmp_path / "c.svg"
    result = _merge(*map(str, PAPER_SPECS), "-o", str(out), "--svg", str(svg))
    assert result.exit_code == 2
    assert "Graphviz 'dot' was not found" in result.stderr and "Traceback" not in result.stderr
    assert out.exists() and not svg.exists()
    dot = (ROOT / "generated" / "contracted.dot").read_text(encoding="utf-8")
    assert (tmp_path / "c.dot").read_text(encoding="utf-8") == dot


def test_wrote_line_shows_control_characters_escaped(tmp_path: Path) -> None:
    out = tmp_path / "m\x1b[2J.py"
    result = _merge(str(PAPER_SPECS[0]), "-o", str(out))
    assert result.exit_code == 0 and "\x1b" not in result.stdout
    assert "m\\x1b[2J.py" in result.stdout and out.exists()


def _regenerate_command(model: Path) -> list[str]:
    """The words of the header's "Regenerate with" command (continued lines joined)."""
    head = model.read_text().split('"""')[0].split("# Regenerate with:\n")[1]
    text = " ".join(line.removeprefix("#").strip().removesuffix("\\") for line in head.splitlines())
    return shlex.split(text)


def test_the_regenerate_line_writes_the_same_file_again(tmp_path: Path) -> None:
    a = tmp_path / "a b.yaml"  # a space: the path must be quoted in the command
    a.write_text("name: a\nlayers: [{label: 3C, filters: 4}, 3C2P]\ndefaults: {filters: 4}\n")
    b = tmp_path / "b.yaml"
    b.write_text("layers: [{label: 3C, filters: 8}]\n")
    out = tmp_path / "m.py"
    flags = ["--class-name", "Depth", "--input-channels", "2", "--on-conflict", "first"]
    assert _merge(str(a), str(b), "-o", str(out), *flags).exit_code == 0
    first = out.read_text()
    words = _regenerate_command(out)
    assert words[:2] == ["spdnnc", "merge"] and words[2:4] == [str(a), str(b)]
    assert words[4:] == ["-o", str(out), *flags]
    out.unlink()
    assert _merge(*words[2:]).exit_code == 0
    assert out.read_text() == first


def _summary(result: Result) -> str:
    """The merge summary, without the 'wrote:' line (it names the files)."""
    assert result.exit_code == 0, result.stderr
    return result.stdout.split("wrote: ")[0]


def _attributes(graph: dict[str, object]) -> nx.DiGraph:
    """graph.json as a networkx graph with every attribute on its node or edge."""
    g = nx.DiGraph()
    for n in graph["nodes"]:  # type: ignore[attr-defined]
        g.add_node(n["id"], **{k: json.dumps(v) for k, v in n.items()})
    for e in graph["edges"]:  # type: ignore[attr-defined]
        g.add_edge(e["source"], e["target"], **{k: json.dumps(v) for k, v in e.items()})
    return g


def test_a_hierarchical_merge_is_the_merge_of_all_eight(tmp_path: Path) -> None:
    """net1-4 -> m1 and net5-8 -> m2 (written-back specs), then m1 + m2: the same graph,
    provenance, networks and summary as merging the eight at once."""
    m1, m2 = tmp_path / "m1.yaml", tmp_path / "m2.yaml"
    for half, spec in ((PAPER_SPECS[:4], m1), (PAPER_SPECS[4:], m2)):
        _summary(_merge(*map(str, half), "-o", str(tmp_path / "x.py"), "--emit-spec", str(spec)))
    assert [n["network"] for n in yaml.safe_load(m1.read_text())["layers"][0]["networks"]] == [
        "net1",
        "net2",
        "net3",
        "net4",
    ]
    two, eight = tmp_path / "two.json", tmp_path / "eight.json"
    hierarchical = _merge(str(m1), str(m2), "-o", str(tmp_path / "a.py"), "--graph", str(two))
    at_once = _merge(*map(str, PAPER_SPECS), "-o", str(tmp_path / "b.py"), "--graph", str(eight))
    assert _summary(hierarchical) == _summary(at_once)
    assert "networks:   8 (net1, net2, net3, net4, net5, net6, net7, net8)" in _summary(
        hierarchical
    )
    assert "parameters: 380,783 merged vs 1,412,480 separate (×0.27)" in _summary(hierarchical)
    a, b = json.loads(two.read_text()), json.loads(eight.read_text())
    assert a == b  # the same letters, networks and provenance
    assert nx.is_isomorphic(
        _attributes(a), _attributes(b), node_match=dict.__eq__, edge_match=dict.__eq__
    )
    nodes = {n["id"]: n for n in a["nodes"]}
    assert [(p["network"], p["layer"]) for p in nodes["O"]["provenance"]] == [
        ("net5", 5),
        ("net6", 5),
        ("net7", 5),
        ("net8", 5),
    ]
    model = (tmp_path / "a.py").read_text()
    assert model.split('"""', 1)[1] == (tmp_path / "b.py").read_text().split('"""', 1)[1]


def test_merge_on_a_symlink_loop_is_a_clean_error(tmp_path: Path) -> None:
    loop = tmp_path / "loop.yaml"
    loop.symlink_to(loop)
    result = CliRunner().invoke(main, ["merge", str(loop), "-o", str(tmp_path / "m.py")])
    assert result.exit_code == 2
    assert "symbolic link loop" in result.output
    assert not (tmp_path / "m.py").exists()


def test_a_ctrl_c_while_the_cli_loads_is_one_line_and_status_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import types

    from spdnn_compiler.__main__ import run

    class Loading(types.ModuleType):
        def __getattr__(self, name: str) -> object:
            raise KeyboardInterrupt  # the Ctrl-C arrives while `from .cli import main` runs

    monkeypatch.setitem(sys.modules, "spdnn_compiler.cli", Loading("spdnn_compiler.cli"))
    with pytest.raises(SystemExit) as stop:
        run()
    assert stop.value.code == 130
    assert capsys.readouterr().err == "\ninterrupted\n"
