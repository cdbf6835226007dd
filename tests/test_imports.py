"""The package's layers point one way: the compiler core never reaches the runtime or the figures,
no modules import each other in a cycle, and every module imports on its own (a child forked
from an interpreter that loaded only the third-party libraries), the core in a fresh one.

The import graph is read from the source (every ``import`` statement, those inside functions
too) and checked against what a fresh interpreter actually loads. An import inside a function
is allowed where its module says why (``Late imports:`` in its docstring, ``# late:`` on the
line): an optional dependency or a measured start-up cost.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from helpers import ROOT

PACKAGE = "spdnn_compiler"
SOURCE = ROOT / PACKAGE
CORE = ("spec", "build", "ir", "contract", "shapes", "emit", "pipeline")
FORBIDDEN = (f"{PACKAGE}.runtime", f"{PACKAGE}.render")  # and what they bring: torch, numpy
HEAVY = ("torch", "numpy")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(SOURCE.rglob("*.py"))}


def _resolve(module: str, level: int, target: str | None) -> str:
    """The absolute name of a (possibly relative) import made in ``module``."""
    if level == 0:
        return target or ""
    is_package = MODULES[module].name == "__init__.py"
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, target] if target else base)


def imports_of(module: str) -> set[str]:
    """The package modules that ``module`` imports anywhere in its source."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, node.level, node.module)
            names = [base]
            # `from . import x` imports the submodule x when there is one.
            names += [f"{base}.{alias.name}" for alias in node.names]
        for name in names:
            if name in MODULES and name != module:
                found.add(name)
    return found


GRAPH = {module: imports_of(module) for module in MODULES}


def _closure(start: str) -> set[str]:
    seen: set[str] = set()
    stack = [start]
    while stack:
        for nxt in GRAPH[stack.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return seen


def test_the_import_graph_is_read_from_the_source() -> None:
    """The reader is right on modules whose imports are known."""
    assert f"{PACKAGE}.errors" in GRAPH[f"{PACKAGE}.spec"]
    assert f"{PACKAGE}.ir" in GRAPH[f"{PACKAGE}.shapes"]
    assert GRAPH[f"{PACKAGE}.errors"] == set()
    assert _resolve(f"{PACKAGE}.render.cli", 2, "clitools") == f"{PACKAGE}.clitools"
    assert _resolve(f"{PACKAGE}.render", 1, "style") == f"{PACKAGE}.render.style"


@pytest.mark.parametrize("core", CORE)
def test_the_compiler_core_never_reaches_runtime_or_render(core: str) -> None:
    reached = _closure(f"{PACKAGE}.{core}")
    assert not {m for m in reached if m.startswith(FORBIDDEN)}, sorted(reached)


def test_no_import_cycles() -> None:
    """No module reaches itself through its imports (so no two modules import each other)."""
    cycles = sorted(m for m in GRAPH if m in _closure(m))
    pairs = sorted((a, b) for a in GRAPH for b in GRAPH[a] if a < b and a in GRAPH[b])
    assert not pairs, f"modules that import each other: {pairs}"
    assert not cycles, f"modules in an import cycle: {cycles}"


_PROBE = (
    "import importlib, json, sys; importlib.import_module(sys.argv[1]); "
    "print(json.dumps(sorted(sys.modules)))"
)


def _fresh_import(module: str) -> tuple[str, int, str, list[str]]:
    """Import one module in a new interpreter; its exit status, errors and loaded modules."""
    run = subprocess.run(
        [sys.executable, "-c", _PROBE, module],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=ROOT,
    )
    loaded = json.loads(run.stdout) if run.returncode == 0 else []
    return module, run.returncode, run.stderr, loaded


def test_the_core_loads_no_runtime_in_a_fresh_interpreter() -> None:
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_fresh_import, [f"{PACKAGE}.{core}" for core in CORE]))
    failed = {m: err.strip().splitlines()[-1:] for m, rc, err, _ in results if rc != 0}
    assert not failed, failed
    for name, _, _, mods in results:
        heavy = {m for m in mods if m.startswith(FORBIDDEN) or m.split(".")[0] in HEAVY}
        assert not heavy, f"{name} loads {sorted(heavy)}"
        # What the interpreter loaded from the package is what the source says, and no more
        # (Python runs the package's __init__ first, so what it imports at its top is loaded).
        ours = {m for m in mods if m.startswith(f"{PACKAGE}.")}
        allowed = _closure(name) | {name} | PACKAGE_TOP
        assert ours <= allowed, sorted(ours - allowed)


def test_every_module_imports_on_its_own() -> None:
    """Each module imports first, with no other module of the package loaded (a child forked
    from an interpreter that loaded only the third-party libraries: tests/import_probe.py)."""
    run = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "import_probe.py"), *sorted(MODULES)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    results = [json.loads(line) for line in run.stdout.splitlines()]
    assert sorted(r["module"] for r in results) == sorted(MODULES)
    failed = {r["module"]: r["error"] for r in results if not r["ok"]}
    assert not failed, failed


def test_the_probe_reports_a_module_that_fails_to_import(tmp_path: Path) -> None:
    targets = {
        "broken_probe_target": "import this_module_does_not_exist\n",
        "dying_probe_target": "import os\nos._exit(3)\n",  # no report: a failure, no hang
        "chatty_probe_target": "print('hello from an import')\n",  # its stdout is not the report
        "pil_probe_target": "import PIL\nX = PIL.Image.Resampling.LANCZOS\n",  # fresh: fails
    }
    for name, text in targets.items():
        (tmp_path / f"{name}.py").write_text(text)
    run = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "import_probe.py"), *targets, "json"],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("{")]
    results = {r["module"]: r for r in map(json.loads, lines)}
    assert results["json"]["ok"] and results["chatty_probe_target"]["ok"]
    assert "this_module_does_not_exist" in results["broken_probe_target"]["error"]
    assert "no report" in results["dying_probe_target"]["error"]
    assert not results["pil_probe_target"]["ok"]  # PIL.Image is not preloaded for it


def _top_level_imports(module: str) -> set[str]:
    """The package modules that ``module`` imports when it is loaded: statements at the top of
    its source, not those inside functions or under ``if TYPE_CHECKING:``."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level:
            base = _resolve(module, node.level, node.module)
            found |= {base, *(f"{base}.{a.name}" for a in node.names)} & set(MODULES)
    found.discard(module)
    return found | {m for f in found for m in _closure(f)}


PACKAGE_TOP = _top_level_imports(PACKAGE)


def test_the_package_loads_only_its_version() -> None:
    """``import spdnn_compiler`` stays light: the API imports the compiler when called."""
    assert PACKAGE_TOP == {f"{PACKAGE}.version"}


RUNTIME = f"{PACKAGE}.runtime"
# Each wing may import only the wings below it: study -> {train, infer} -> model -> data -> the
# compiler; infer imports nothing from train.
WINGS_BELOW = {
    "data": set(),
    "model": {"data"},
    "train": {"model", "data"},
    "infer": {"model", "data"},
    "study": {"infer", "train", "model", "data"},
}


def _wing(module: str) -> str | None:
    parts = module.split(".")
    return (
        parts[2] if len(parts) > 3 and parts[1] == "runtime" and parts[2] in WINGS_BELOW else None
    )


@pytest.mark.parametrize("wing", sorted(WINGS_BELOW))
def test_the_runtime_wings_depend_only_downward(wing: str) -> None:
    allowed = WINGS_BELOW[wing] | {wing}
    bad = []
    for module, imported in GRAPH.items():
        if _wing(module) != wing:
            continue
        for target in imported:
            other = _wing(target)
            if other is not None and other not in allowed:
                bad.append(f"{module} -> {target}")
    assert not bad, bad


def test_the_wing_reader_knows_the_wings() -> None:
    assert _wing(f"{RUNTIME}.train.trainer") == "train"
    assert _wing(f"{RUNTIME}.study.runner") == "study"
    assert _wing(f"{RUNTIME}.model.load") == "model"
    assert _wing(f"{RUNTIME}.options") is None and _wing(f"{PACKAGE}.spec") is None
    assert any(_wing(m) == "infer" for m in GRAPH)


# An import inside a function needs a reason (issue 26 item 5): an optional dependency, a
# measured start-up cost (`spdnnc --help` must not pay torch's ~4.6 s) or a cycle. A module says
# it once in its docstring (a paragraph starting "Late imports:") or on the one import's line.
LATE_DOCSTRING = "Late imports:"
LATE_COMMENT = "# late:"


def late_imports(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """The import statements inside functions (not those under ``if TYPE_CHECKING:``)."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            test = child.test if isinstance(child, ast.If) else None
            if isinstance(test, ast.Name | ast.Attribute) and "TYPE_CHECKING" in ast.unparse(test):
                continue
            if in_function and isinstance(child, ast.Import | ast.ImportFrom):
                found.append(child)
            functions = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)
            visit(child, in_function or isinstance(child, functions))

    visit(tree, False)
    return found


def undeclared_late_imports(source: str, name: str) -> list[str]:
    """``name:line`` of each late import that neither the docstring nor its line explains."""
    tree = ast.parse(source)
    if LATE_DOCSTRING in (ast.get_docstring(tree) or ""):
        return []
    lines = source.splitlines()
    return [
        f"{name}:{node.lineno}"
        for node in late_imports(tree)
        if LATE_COMMENT not in "\n".join(lines[node.lineno - 1 : node.end_lineno])
    ]


def test_the_late_import_reader() -> None:
    source = (
        '"""Doc."""\nimport os\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
        "    import numpy\ndef f():\n    import json\n    if TYPE_CHECKING:\n        import torch\n"
        "    return lambda: __import__('x')\nclass C:\n    def g(self):\n"
        "        from x import (\n            y,  # late: optional\n        )\n"
    )
    assert [n.lineno for n in late_imports(ast.parse(source))] == [7, 13]
    assert undeclared_late_imports(source, "m") == ["m:7"]
    assert undeclared_late_imports(source.replace("Doc.", "Late imports: json."), "m") == []


def test_imports_are_at_the_top_unless_the_module_says_why() -> None:
    """Every import inside a function is explained; a module that declares late imports has
    some (so the sentence cannot outlive them)."""
    undeclared, stale = [], []
    for module, path in MODULES.items():
        source = path.read_text(encoding="utf-8")
        tree = ast.parse(source)
        undeclared += undeclared_late_imports(source, module)
        if LATE_DOCSTRING in (ast.get_docstring(tree) or "") and not late_imports(tree):
            stale.append(f"{module} (its docstring declares late imports; it has none)")
    assert not undeclared, f"imports inside functions, no reason given: {undeclared}"
    assert not stale, stale
