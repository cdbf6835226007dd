"""YAML loading that keeps line numbers: safe loading, plus a map from data paths to locations."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import yaml

from .errors import Location, SpecError

# The C loader is several times faster where PyYAML was built with libyaml; behaviour is the same.
_Loader: type[yaml.SafeLoader] | type[yaml.CSafeLoader] = getattr(
    yaml, "CSafeLoader", yaml.SafeLoader
)

Path = tuple[str | int, ...]


@dataclass
class Source:
    """A parsed YAML document with the location of every mapping key and list item."""

    file: str
    text: str
    data: Any
    marks: dict[Path, tuple[int, int]] = field(default_factory=dict)

    def locate(self, path: Path) -> Location:
        """Return the location of the deepest prefix of ``path`` that the file spells out."""
        for end in range(len(path), -1, -1):
            mark = self.marks.get(tuple(path[:end]))
            if mark is not None:
                return self.at(*mark)
        return Location(self.file)

    def at(self, line: int, column: int) -> Location:
        """Return a location with the text of ``line`` (1-based)."""
        lines = self.text.splitlines()
        if lines and line > len(lines):  # errors at the end of the stream: show the last line
            line, column = len(lines), len(lines[-1]) + 1
        text = lines[line - 1] if 0 < line <= len(lines) else None
        return Location(self.file, line, column, text)


def parse_yaml(text: str, file: str) -> Source:
    """Parse one YAML document safely; raise :class:`SpecError` on syntax errors or empty input."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise SpecError(
                "the file is empty",
                Location(file),
                hint="a spec needs at least 'layers:'; run 'spdnnc schema' to see all keys",
            )
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        src = Source(file, text, None)
        loc = src.at(mark.line + 1, mark.column + 1) if mark else Location(file)
        # Where the unfinished construct began is often the more useful line (an unclosed '{').
        opened = exc.context_mark
        context = (
            f" ({exc.context} at line {opened.line + 1})"
            if exc.context and opened and opened.line + 1 != loc.line
            else ""
        )
        raise SpecError(
            f"YAML syntax error: {exc.problem or exc}{context}",
            loc,
            hint="check the brackets, quotes and indentation around these lines",
        ) from None
    except yaml.YAMLError as exc:
        raise SpecError(f"YAML error: {exc}", Location(file)) from None
    finally:
        loader.dispose()
    source = Source(file, text, data)
    _record(node, (), source)
    return source


def _record(node: yaml.Node, path: Path, source: Source) -> None:
    """Walk the node tree, recording where each key and item starts; reject duplicate keys."""
    source.marks.setdefault(path, (node.start_mark.line + 1, node.start_mark.column + 1))
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            key = str(key_node.value)
            if key in seen:
                raise SpecError(
                    f"duplicate key '{key}'",
                    source.at(key_node.start_mark.line + 1, key_node.start_mark.column + 1),
                    hint="YAML would silently keep only the last value; remove one of them",
                )
            seen.add(key)
            child = (*path, key)
            source.marks[child] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            _record(value_node, child, source)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            _record(item, (*path, index), source)
