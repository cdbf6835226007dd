"""Hostile text (names, ids, file and folder names, output paths) never becomes code or markup.

The emitted model must parse, define exactly its usual top-level names and, when run, do nothing
but build its constants and class; the figures' DOT must keep its structure, parse with ``dot``
and show every name literally.
"""

from __future__ import annotations

import ast
import builtins
import html
import json
import shlex
import subprocess
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from helpers import ROOT
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from spdnn_compiler.cli import main
from spdnn_compiler.emit import emit_model
from spdnn_compiler.escape import py_comment, py_docstring, py_identifier, py_string, visible
from spdnn_compiler.pipeline import compile_specs
from spdnn_compiler.render import figures_for
from spdnn_compiler.render.graphviz import find_dot, render_bytes
from spdnn_compiler.render.style import dot_id, dot_text, html_text
from spdnn_compiler.spec import parse_spec

PWNED = 'q"""+str(open("PWNED","w"))+"""q'
NASTY = [
    '"""',
    "'''",
    '"',
    "'",
    "\\",
    "\\n",
    "\\N{BULLET}",
    "\n",
    "\r",
    "\r\n",
    "\x0b",
    "\x0c",
    "\x1b[31m",
    "\x7f",
    "\u2028",
    "\u2029",
    "\u0085",
    "\u202e",
    "\ufeff",
    "#",
    "{{",
    "}}",
    "{%",
    "%}",
    "{#",
    "{{ version }}",
    "<b>",
    "</td></tr>",
    "&amp;",
    "&#9632;",
    ">",
    "<",
    ":",
    ";",
    "->",
    "node",
    "\\l",
    "é",
    "日本",
    "\U0001f600",
    PWNED,
    '")\nimport os\nos.system("touch PWNED")\n#',
    "\n__import__('os').system('touch PWNED')\n",
]
TOP_LEVEL = {"torch", "F", "nn", "INPUT_SHAPE", "OUTPUT_SHAPE", "NODES", "EDGES", "SPEC", "SPDNN"}
# Events that a module defining constants and a class has no reason to raise.
WATCHED = (
    "open",
    "os.",
    "subprocess.",
    "shutil.",
    "socket.",
    "import",
    "compile",
    "exec",
    "ctypes.",
    "builtins.input",
    "code.",
    "glob.",
    "pathlib.",
    "marshal.",
    "pickle.",
    "sys.",
    "webbrowser.",
    "urllib.",
)


def _text(alphabet: st.SearchStrategy[str], max_size: int = 6) -> st.SearchStrategy[str]:
    """Random text mixing arbitrary characters with the nasty pieces above."""
    piece = st.one_of(st.sampled_from(NASTY), st.text(alphabet, min_size=1, max_size=4))
    return st.lists(piece, min_size=1, max_size=max_size).map("".join)


ANY_TEXT = _text(st.characters(blacklist_categories=("Cs",)))
# What a file or folder name on Linux can hold: anything but "/" and NUL.
FILE_TEXT = (
    _text(st.characters(blacklist_categories=("Cs",), blacklist_characters="/\x00"))
    .map(lambda t: t.replace("/", "").replace("\x00", "")[:40])
    .filter(lambda t: t not in ("", ".", ".."))
)
NAMES = st.from_regex(r"[A-Za-z_][A-Za-z0-9_\-]{0,12}", fullmatch=True)
SPEC = (
    "name: {name}\ninput: {{channels: 1, height: 16, width: 16}}\n"
    "defaults: {{filters: 4}}\nlayers: [3C, 3C2P, 3C]\n"
)


# --- the escaping functions themselves --------------------------------------------------------


@given(ANY_TEXT)
def test_string_literal_round_trips(text: str) -> None:
    literal = py_string(text)
    assert ast.literal_eval(literal) == text
    assert len(literal.splitlines()) == 1 and literal.isprintable()


@given(ANY_TEXT)
def test_comment_and_docstring_stay_on_one_line(text: str) -> None:
    for escaped in (py_comment(text), py_docstring(text), visible(text), html_text(text)):
        assert escaped.isprintable() and len(f"a{escaped}b".splitlines()) == 1
    assert ast.literal_eval(f'"""{py_docstring(text)}"""') == text
    assert visible(text) == text or not text.isprintable()


@given(ANY_TEXT)
def test_identifiers_are_plain_and_distinct(text: str) -> None:
    name = py_identifier(text)
    assert name.isascii() and name.isidentifier()
    assert name == text or py_identifier(text + "x") != name


@given(ANY_TEXT)
def test_dot_escapes(text: str) -> None:
    ident = dot_id(text)
    assert ident.isprintable() and '"' not in ident and ":" not in ident and "<" not in ident
    assert dot_id(text + "x") != ident
    label = dot_text(text)
    assert "\n" not in label and "\\" not in label.replace("\\\\", "")
    markup = html_text(text)
    assert "<" not in markup and ">" not in markup
    assert html.unescape(markup).replace("\\\\", "\\") == visible(text)


# --- the emitted model -------------------------------------------------------------------------


class _Anything:
    """Stands for torch in the audited run: every attribute and call gives another one."""

    def __getattr__(self, name: str) -> _Anything:
        return _Anything()

    def __call__(self, *args: Any, **kwargs: Any) -> _Anything:
        return _Anything()


class _Module:
    """Stands for nn.Module: a plain base class."""


_EVENTS: list[str] | None = None


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if _EVENTS is not None:
        _EVENTS.append(event)


sys.addaudithook(_audit)  # audit hooks cannot be removed; this one records only when asked


@contextmanager
def _audited() -> Iterator[list[str]]:
    """Record the audit events raised inside the block."""
    global _EVENTS
    events: list[str] = []
    _EVENTS = events
    try:
        yield events
    finally:
        _EVENTS = None


def _run_module(source: str) -> dict[str, Any]:
    """Run the module's code with a stand-in torch; return its globals. Every audit event it
    raises (opening a file, running a command, importing anything) fails the test."""
    code = compile(source, "model.py", "exec")
    torch = types.SimpleNamespace(
        Tensor=object, nn=types.SimpleNamespace(Module=_Module, functional=_Anything())
    )

    def fake_import(name: str, *args: Any, **kwargs: Any) -> Any:
        assert name.split(".")[0] == "torch", f"the model imports {name}"
        return torch

    namespace: dict[str, Any] = {
        "__builtins__": {**builtins.__dict__, "__import__": fake_import},
        "__name__": "model",
    }
    with _audited() as events:
        exec(code, namespace)
    # the one 'exec' is ours; anything else is the module's own doing
    assert events[:1] == ["exec"], events
    assert not [e for e in events[1:] if e.startswith(WATCHED)], events
    return namespace


def check_model(source: str, names: list[str], paths: list[str]) -> None:
    """The emitted source is harmless and says what it should."""
    tree = ast.parse(source)
    body = tree.body
    assert isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
    defined: set[str] = set()
    for stmt in body[1:]:
        if isinstance(stmt, ast.Import | ast.ImportFrom):
            module = stmt.module if isinstance(stmt, ast.ImportFrom) else stmt.names[0].name
            assert module is not None and module.split(".")[0] == "torch"
            defined |= {a.asname or a.name for a in stmt.names}
        elif isinstance(stmt, ast.Assign):
            (target,) = stmt.targets
            assert isinstance(target, ast.Name)
            ast.literal_eval(stmt.value)  # constants are plain literals
            defined.add(target.id)
        else:
            assert isinstance(stmt, ast.ClassDef), ast.dump(stmt)
            assert [type(s) for s in stmt.body[1:]] == [ast.FunctionDef, ast.FunctionDef]
            assert not stmt.decorator_list and not stmt.keywords
            defined.add(stmt.name)
    assert defined <= TOP_LEVEL and TOP_LEVEL - {"F"} <= defined
    header = source.splitlines()[: body[0].lineno - 1]
    assert all(line.startswith("#") for line in header)
    for path in paths:
        assert any(visible(path) in line for line in header)
    namespace = _run_module(source)
    assert set(namespace) - {"__builtins__", "__name__", "__doc__"} == defined
    networks = namespace["NODES"][0][3]
    assert list(networks) == names
    doc = ast.get_docstring(tree, clean=False) or ""
    if len(names) <= 8:
        assert ", ".join(names) in doc


def _hostile_specs(names: list[str], paths: list[str]) -> list[Any]:
    """Valid specs carrying the given names and paths (as a caller of the API could pass)."""
    base = parse_spec(SPEC.format(name="x"), "x.yaml")
    return [replace(base, name=n, path=p) for n, p in zip(names, paths, strict=True)]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    names=st.lists(ANY_TEXT, min_size=1, max_size=3, unique=True),
    paths=st.lists(ANY_TEXT, min_size=3, max_size=3),
    output=ANY_TEXT,
    options=ANY_TEXT,
)
@example(names=[PWNED], paths=[PWNED + ".yaml"] * 3, output="a\nimport os", options="\n#")
def test_hostile_names_and_paths_never_become_code(
    names: list[str], paths: list[str], output: str, options: str
) -> None:
    specs = _hostile_specs(names, paths[: len(names)])
    compiled = compile_specs(specs)
    source = emit_model(compiled.merge.contracted, list(compiled.specs), output_path=output)
    check_model(source, names, [*paths[: len(names)], shlex.quote(output)])
    source = emit_model(compiled.merge.contracted, list(compiled.specs), options=options)
    check_model(source, names, [visible(options)])


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(name=NAMES, folder=FILE_TEXT, stem=FILE_TEXT, output=FILE_TEXT)
@example(name="net", folder="a\nb", stem=PWNED, output='m"""\n#.py')
def test_hostile_file_and_folder_names_through_the_cli(
    tmp_path_factory: pytest.TempPathFactory, name: str, folder: str, stem: str, output: str
) -> None:
    root = tmp_path_factory.mktemp("hostile")
    spec = root / folder / f"{stem}.yaml"
    spec.parent.mkdir(parents=True, exist_ok=True)
    spec.write_text(SPEC.format(name=name), encoding="utf-8")
    out = root / folder / "out" / output
    result = CliRunner().invoke(main, ["merge", str(spec), "-o", str(out), "--graph", f"{out}.j"])
    assert result.exit_code == 0, result.output
    check_model(out.read_text(encoding="utf-8"), [name], [str(spec), shlex.quote(str(out))])
    assert json.loads(Path(f"{out}.j").read_text(encoding="utf-8"))["nodes"]


def test_importing_a_model_from_a_hostile_file_name_creates_nothing(tmp_path: Path) -> None:
    """The issue's case end to end, with real torch, in a fresh interpreter."""
    pytest.importorskip("torch")
    spec = tmp_path / f"{PWNED}.yaml"
    spec.write_text(SPEC.format(name="net"), encoding="utf-8")
    out = tmp_path / 'model"""\nopen("PWNED2","w")\n#.py'
    assert CliRunner().invoke(main, ["merge", str(spec), "-o", str(out)]).exit_code == 0
    (tmp_path / "model.py").write_text(out.read_text(encoding="utf-8"), encoding="utf-8")
    work = tmp_path / "cwd"
    work.mkdir()
    code = "import sys; sys.path.insert(0, sys.argv[1]); import model; model.SPDNN()"
    done = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)], cwd=work, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert list(work.iterdir()) == []
    assert not (ROOT / "PWNED").exists() and not (ROOT / "PWNED2").exists()


# --- the figures -------------------------------------------------------------------------------


def _figure_texts(source: str) -> list[str]:
    """Every text dot draws for a DOT source (from its JSON layout)."""
    dot = find_dot()
    assert dot is not None
    layout = json.loads(render_bytes(source, "json", dot))
    texts: list[str] = []
    for item in [layout, *layout.get("objects", []), *layout.get("edges", [])]:
        for key in ("_ldraw_", "_hldraw_", "_tldraw_", "_hdraw_", "_tdraw_", "_draw_"):
            texts += [op["text"] for op in item.get(key, []) if op.get("op") == "T"]
    return texts


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(names=st.lists(ANY_TEXT, min_size=1, max_size=2, unique=True))
@example(names=['a"\\"<b>x</b>\n\\N', PWNED])
@example(names=["\\\\", "\\N\\G&#92;"])
def test_hostile_names_in_figures_are_text(names: list[str]) -> None:
    hostile = compile_specs(_hostile_specs(names, ["a.yaml"] * len(names))).merge
    plain = [f"n{i}" for i in range(len(names))]
    benign = compile_specs(_hostile_specs(plain, ["a.yaml"] * len(names))).merge
    figures, twins = figures_for(hostile), figures_for(benign)
    assert len(figures) == len(twins)
    for figure, twin in zip(figures.values(), twins.values(), strict=True):
        # same statements line by line: nothing in a name opened or closed a string or a label
        assert len(figure.source.splitlines()) == len(twin.source.splitlines())
    for stem in figures:
        assert "/" not in stem and "\x00" not in stem and stem.isprintable()
    if find_dot() is None:
        return
    texts = "".join(_figure_texts(figures["contracted"].source))
    squeeze = lambda t: "".join(t.split())  # noqa: E731 - dot may fold spaces in HTML text
    for name in names:
        assert squeeze(visible(name)) in squeeze(texts)
    network = next(iter(figures.values()))
    assert squeeze(visible(names[0])) in squeeze("".join(_figure_texts(network.source)))
