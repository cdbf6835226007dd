"""YAML loading that keeps line numbers: safe loading, plus a map from data paths to locations."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import yaml

from .errors import Location, SpecError, clip

# The C loader is several times faster where PyYAML was built with libyaml; behaviour is the same.
_Loader: type[yaml.SafeLoader] | type[yaml.CSafeLoader] = getattr(
    yaml, "CSafeLoader", yaml.SafeLoader
)

Path = tuple[str | int, ...]
# Line breaks as YAML counts them (str.splitlines also splits at \v, \f and others).
_BREAK = re.compile("\r\n|[\r\n\x85\u2028\u2029]")
# A spec is a few levels deep (layers → layer → from → entry); deeper nesting is not a spec.
MAX_DEPTH = 32


@dataclass
class Source:
    """A parsed YAML document with the location of every mapping key and list item."""

    file: str
    text: str
    data: Any
    marks: dict[Path, tuple[int, int]] = field(default_factory=dict)

    @cached_property
    def lines(self) -> list[str]:
        """The file's lines as YAML counts them, split once (every lookup is then O(1))."""
        lines = _BREAK.split(self.text)
        return lines[:-1] if lines and not lines[-1] else lines

    def locate(self, path: Path) -> Location:
        """Return the location of the deepest prefix of ``path`` that the file spells out."""
        for end in range(len(path), -1, -1):
            mark = self.marks.get(path[:end])
            if mark is not None:
                return self.at(*mark)
        return Location(self.file)

    def at(self, line: int, column: int) -> Location:
        """Return a location with the text of ``line`` (1-based)."""
        lines = self.lines
        if lines and line > len(lines):  # errors at the end of the stream: show the last line
            line, column = len(lines), len(lines[-1]) + 1
        text = lines[line - 1] if 0 < line <= len(lines) else None
        return Location(self.file, line, column, text)

    def at_offset(self, offset: int) -> Location:
        """Return the location of an offset into the text (error paths only); libyaml counts
        offsets in bytes of UTF-8, the pure-Python loader in characters."""
        if _Loader is not yaml.SafeLoader:
            offset = len(self.text.encode("utf-8")[:offset].decode("utf-8", errors="ignore"))
        lines = _BREAK.split(self.text[:offset])
        return self.at(len(lines), len(lines[-1]) + 1)


def parse_yaml(text: str, file: str) -> Source:
    """Parse one YAML document safely; raise :class:`SpecError` on syntax errors or empty input."""
    src = Source(file, text, None)
    loader = _Loader(text)
    try:
        if "&" in text or "*" in text:  # cheap test first: most specs have neither
            _refuse_aliases(text, src)
        node = loader.get_single_node()
        if node is None:
            raise SpecError(
                "the file is empty",
                Location(file),
                hint="a spec needs at least 'layers:'; run 'spdnnc schema' to see all keys",
            )
        _record(node, src)  # before constructing: refuses what is too deep to construct
        src.data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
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
    except yaml.reader.ReaderError as exc:
        raise SpecError(
            f"the file holds the control character {_code(exc.character)}, which YAML does not "
            "allow",
            src.at_offset(exc.position),
            hint="remove it; a spec is plain text",
        ) from None
    except yaml.YAMLError as exc:
        raise SpecError(f"YAML error: {exc}", Location(file)) from None
    finally:
        loader.dispose()
    return src


def _refuse_aliases(text: str, src: Source) -> None:
    """Refuse anchors and aliases: a few lines of them can expand to gigabytes (a YAML bomb)."""
    for event in yaml.parse(text, Loader=_Loader):
        anchor = getattr(event, "anchor", None)
        if anchor is not None and event.start_mark is not None:
            kind = "alias" if isinstance(event, yaml.AliasEvent) else "anchor"
            sign = "*" if kind == "alias" else "&"
            raise SpecError(
                f"YAML {kind} '{sign}{clip(anchor)}' is not allowed in a spec",
                src.at(event.start_mark.line + 1, event.start_mark.column + 1),
                hint="write the value out in full; use 'defaults:' to share options between "
                "layers (anchors and aliases can expand a small file into gigabytes)",
            )


def _code(character: object) -> str:
    """``U+000B`` for a character given as text or as its code."""
    code = ord(character) if isinstance(character, str) else character
    return f"U+{code:04X}" if isinstance(code, int) else "?"


def _record(root: yaml.Node, source: Source) -> None:
    """Walk the node tree, recording where each key and item starts; reject duplicate keys."""
    stack: list[tuple[yaml.Node, Path]] = [(root, ())]
    while stack:
        node, path = stack.pop()
        mark = (node.start_mark.line + 1, node.start_mark.column + 1)
        source.marks.setdefault(path, mark)
        if len(path) > MAX_DEPTH:
            raise SpecError(
                f"the YAML is nested more than {MAX_DEPTH} levels deep",
                source.at(*mark),
                hint="a spec nests a few levels: layers → layer → from → entry",
            )
        if isinstance(node, yaml.MappingNode):
            seen: set[str] = set()
            children: list[tuple[yaml.Node, Path]] = []
            for key_node, value_node in node.value:
                key = str(key_node.value)
                if key in seen:
                    raise SpecError(
                        f"duplicate key '{clip(key)}'",
                        source.at(key_node.start_mark.line + 1, key_node.start_mark.column + 1),
                        hint="YAML would silently keep only the last value; remove one of them",
                    )
                seen.add(key)
                child = (*path, key)
                source.marks[child] = (
                    key_node.start_mark.line + 1,
                    key_node.start_mark.column + 1,
                )
                children.append((value_node, child))
            stack.extend(reversed(children))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(reversed([(item, (*path, i)) for i, item in enumerate(node.value)]))
