"""The one error family. The CLI catches :class:`SpdnnError` only; anything else is a bug."""

from __future__ import annotations

from dataclasses import dataclass

EXCERPT_WIDTH = 100  # characters of a source line shown under an error


@dataclass(frozen=True)
class Location:
    """A place in a source file: 1-based line and column, plus the text of that line."""

    file: str
    line: int | None = None
    column: int | None = None
    text: str | None = None

    def prefix(self) -> str:
        """Return ``file:line`` (or just ``file`` when the line is unknown)."""
        return f"{self.file}:{self.line}" if self.line else self.file

    def excerpt(self) -> str:
        """Return the source line with a caret under the column, or an empty string; a long line
        is cut to a window around the column."""
        if not self.text or not self.line:
            return ""
        # One character for one: control characters (a terminal would obey them) become '?'.
        text = "".join(c if c.isprintable() else " " if c == "\t" else "?" for c in self.text)
        text, column = text.rstrip(), max((self.column or 1) - 1, 0)
        if len(text) > EXCERPT_WIDTH:
            start = max(0, min(column - EXCERPT_WIDTH // 2, len(text) - EXCERPT_WIDTH))
            end = start + EXCERPT_WIDTH
            head, tail = ("…" if start else ""), ("…" if end < len(text) else "")
            text, column = head + text[start:end] + tail, column - start + len(head)
        return f"    {text}\n    {' ' * column}^"


def printable(text: str) -> str:
    """``text`` with each control or other unprintable character written as an escape."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def clip(text: str, limit: int = 40) -> str:
    """User text shortened for a message (an ellipsis past ``limit`` characters), with each
    control character written as an escape."""
    return printable(text if len(text) <= limit else text[: limit - 1] + "…")


class SpdnnError(Exception):
    """Base of every error the product reports to users (printed as ``file:line: message``)."""

    def __init__(
        self,
        message: str,
        location: Location | None = None,
        *,
        hint: str | None = None,
        related: tuple[Location, ...] = (),
    ) -> None:
        if location is None and hint is None and message.startswith(_WRAPPED):
            message, hint = _unwrap_worker(type(self), message)
        super().__init__(message)
        self.message = message
        self.location = location
        self.hint = hint
        self.related = related

    def __str__(self) -> str:
        return self.format()

    def __reduce__(self) -> tuple[object, ...]:
        """Keep location and hint when the error crosses a process boundary (worker pools)."""
        return (_rebuild, (type(self), self.message, self.location, self.hint, self.related))

    def format(self) -> str:
        """Render the error the way the CLI prints it; text from outside (file names, labels)
        cannot smuggle control characters to the terminal."""
        head = f"{printable(self.location.prefix())}: " if self.location else ""
        parts = [f"{head}{printable(self.message)}"]
        if self.location and self.location.excerpt():
            parts.append(self.location.excerpt())
        for other in self.related:
            parts.append(f"{printable(other.prefix())}: note: the other definition is here")
            if other.excerpt():
                parts.append(other.excerpt())
        if self.hint:
            parts.append(f"hint: {printable(self.hint)}")
        return "\n".join(parts)


_WRAPPED = "Caught "  # torch's DataLoader: "Caught DataError in DataLoader worker process 0.\n…"


def _unwrap_worker(cls: type, message: str) -> tuple[str, str | None]:
    """The worker's own error text out of the message torch re-raises a worker's error with
    (``Caught X in DataLoader worker process N.\nOriginal Traceback ...\nmodule.X: text``):
    the text's first line as the message, its ``hint:`` line as the hint."""
    if "\nOriginal Traceback" not in message:
        return message, None
    marker = f"\n{cls.__module__}.{cls.__qualname__}: "
    cut = message.rfind(marker)
    if cut < 0:
        return message, None
    lines = message[cut + len(marker) :].strip("\n").splitlines()
    hints = [line[len("hint: ") :] for line in lines if line.startswith("hint: ")]
    return (lines[0] if lines else message), (hints[-1] if hints else None)


def _rebuild(
    cls: type[SpdnnError],
    message: str,
    location: Location | None,
    hint: str | None,
    related: tuple[Location, ...],
) -> SpdnnError:
    """Unpickle an error (see ``SpdnnError.__reduce__``)."""
    return cls(message, location, hint=hint, related=related)


class SpecError(SpdnnError):
    """A network spec (or a set of specs) is invalid."""


class ToolError(SpdnnError):
    """An external tool the command needs (Graphviz ``dot``) is missing or failed."""


class OutputError(SpdnnError):
    """An output file cannot be written (or writing it would destroy an input)."""


class DataError(SpdnnError):
    """A data file is missing, corrupt or in the wrong format."""


class InternalError(AssertionError):
    """An invariant of the IR was broken by a compiler pass: a bug, never a user error."""


class ModelError(SpdnnError):
    """A model file, checkpoint or training run cannot be used as asked."""
