"""README.md's layout section draws the tree as it is: every module and package of
``spdnn_compiler/`` (and every file of ``tools/`` and ``benchmarks/``) named once with its role,
nothing named that is gone, and the package listed from the bottom floor up (each module after
every module it imports). Read with regular expressions and the import graph of
:mod:`test_imports` (ast); nothing is imported or run.
"""

from __future__ import annotations

import os
import re
from fnmatch import fnmatch
from pathlib import Path

from helpers import ROOT
from test_imports import GRAPH

# The trees the layout section draws, and the files each must name (besides its folders).
TREES = {"spdnn_compiler": ("*.py",), "tools": ("*.py", "*.sh"), "benchmarks": ("*.py",)}
ENTRY = re.compile(r"(?P<indent> *)(?P<name>[^\s/]+/?)(?: {2,}(?P<role>\S.*))?")


def layout_lines(readme: str) -> list[tuple[int, str]]:
    """The lines of the layout section's tree block, with their README line numbers."""
    lines = readme.splitlines()
    start = lines.index("## Layout")
    fence = next(i for i in range(start, len(lines)) if lines[i] == "```")
    end = lines.index("```", fence + 1)
    return [(i + 1, lines[i]) for i in range(fence + 1, end)]


def entries(readme: str) -> tuple[list[tuple[int, str, str]], list[str]]:
    """(line, path, role) of every entry of the drawn trees, in order, and the lines that are
    no entry (an indent that skips a level or goes under a file, a name with spaces)."""
    found: list[tuple[int, str, str]] = []
    bad: list[str] = []
    folders: list[str] = []  # the folders the next line may be drawn in, outermost first
    drawn = False
    for number, line in layout_lines(readme):
        match = ENTRY.fullmatch(line)
        if not line.startswith(" "):
            folders, drawn = [], line.split("/")[0] in TREES
        if not drawn:
            continue
        depth = len(match["indent"]) // 2 if match else -1
        if not match or len(match["indent"]) % 2 or depth > len(folders):
            bad.append(f"README.md:{number}: not an entry of the tree: {line.strip()!r}")
            continue
        name = match["name"]
        found.append((number, "/".join([*folders[:depth], name.rstrip("/")]), match["role"] or ""))
        folders = [*folders[:depth], name.rstrip("/")] if name.endswith("/") else folders[:depth]
    return found, bad


def required(root: Path) -> set[str]:
    """What the trees must name: every folder (no __pycache__ or hidden cache such as
    .mypy_cache) and every file of its kinds
    but ``__init__.py`` (a package's role is its folder's line)."""
    names = set(TREES)
    for tree, patterns in TREES.items():
        for folder, subfolders, files in os.walk(root / tree):  # a link is named, not entered
            subfolders[:] = [n for n in subfolders if n != "__pycache__" and not n.startswith(".")]
            here = Path(folder).relative_to(root)
            kept = [name for name in files if any(fnmatch(name, kind) for kind in patterns)]
            names.update((here / name).as_posix() for name in [*subfolders, *kept])
    return names - {f"{name}/__init__.py" for name in names}


def layout_problems(readme: str, root: Path) -> list[str]:
    """Everything the layout section gets wrong about the trees under ``root``."""
    found, problems = entries(readme)
    named: dict[str, int] = {}
    for number, path, role in found:
        if path in named:
            problems.append(f"README.md:{number}: {path} is named twice (line {named[path]})")
        named.setdefault(path, number)
        if not (root / path).exists():
            problems.append(f"README.md:{number}: {path} is named but does not exist")
        if not role:
            problems.append(f"README.md:{number}: {path} has no role")
    missing = sorted(required(root) - set(named))
    problems += [f"README.md: layout: {path} is not named" for path in missing]
    return problems


def entry_of(module: str) -> str:
    """The layout path of a module of the import graph (a package is its folder)."""
    path = module.replace(".", "/")
    return path if (ROOT / path).is_dir() else f"{path}.py"


def test_the_layout_names_every_module_once_and_nothing_gone() -> None:
    problems = layout_problems((ROOT / "README.md").read_text(encoding="utf-8"), ROOT)
    assert not problems, "\n".join(problems)


def test_the_package_is_drawn_from_the_bottom_floor_up() -> None:
    """Each module is listed after every module it imports, its own package aside."""
    found, _ = entries((ROOT / "README.md").read_text(encoding="utf-8"))
    position = {path: index for index, (_, path, _) in enumerate(found)}
    upward = []
    for module, imported in GRAPH.items():
        here = entry_of(module)
        for target in map(entry_of, imported):
            nested = target.startswith(here + "/") or here.startswith(target + "/")
            if here in position and target in position and not nested:
                if position[target] > position[here]:
                    upward.append(f"{here} imports {target}, listed after it")
    assert not upward, "README.md's layout lists these the wrong way up:\n" + "\n".join(upward)


def test_a_module_not_named_or_named_and_gone_is_reported(tmp_path: Path) -> None:
    for path in ("spdnn_compiler/sub/kept.py", "spdnn_compiler/new.py", "tools/run.sh"):
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text("")
    (tmp_path / "benchmarks").mkdir()
    tree = [
        "spdnn_compiler/   the package",
        "  sub/            a package",
        "    kept.py       kept",
        "  gone.py         moved away",
        "  kept.py",
        "      deep.py     skips a level",
        "tools/            tools",
        "  run.sh          a script",
        "benchmarks/       timings",
        "weights/          not a drawn tree",
        "                  so not checked",
    ]
    readme = "## Layout\n\ntext\n\n```\n" + "\n".join(tree) + "\n```\n"
    assert layout_problems(readme, tmp_path) == [
        "README.md:11: not an entry of the tree: 'deep.py     skips a level'",
        "README.md:9: spdnn_compiler/gone.py is named but does not exist",
        "README.md:10: spdnn_compiler/kept.py is named but does not exist",
        "README.md:10: spdnn_compiler/kept.py has no role",
        "README.md: layout: spdnn_compiler/new.py is not named",
    ]
