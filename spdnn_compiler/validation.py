"""The one translation of a pydantic :class:`~pydantic.ValidationError` into the project's error.

:func:`validation_error` picks the first problem in the file (a missing key last: a misspelt
key usually explains it), locates it, says it in the caller's words and, for an unknown key,
suggests the closest allowed one (``unknown option 'activaton'`` with the hint ``did you mean
'activation'? allowed: ...``). The model that owns a key is found by walking the root model's
field annotations along the error's path, so a caller needs no table of its nested models.

:func:`problem` words the first problem of a document that has no lines to point at (a JSON
record, a checkpoint's config, a command's values) by the same rule: ``'data.train' is
invalid: Input should be a valid list``, or, for a command-line option, ``Invalid value for
'--lr': Input should be greater than 0``. pydantic's message is said the same way in both
(:func:`error_text`): its ``Value error, `` prefix dropped, clipped.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, get_args, get_origin

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from .errors import Location, SpdnnError, SpecError, clip

Loc = tuple[str | int, ...]
TEXT_LIMIT, PATH_LIMIT = 300, 80  # characters of pydantic's message, of a field's path


@dataclass(frozen=True)
class Problem:
    """A validation error's first problem (:func:`problem`): its data path, that path as a
    message names it and pydantic's message (:func:`error_text`)."""

    loc: Loc
    path: str  # dotted and clipped ('config.lr'); '' for the document itself
    text: str

    def __str__(self) -> str:
        """``'data.train' is invalid: Input should be a valid list`` (``'the file'`` when the
        document itself is wrong)."""
        return f"'{self.path or 'the file'}' is invalid: {self.text}"

    def option(self, flag: str) -> str:
        """The problem as a command-line option's (click's words for its own refusals):
        ``Invalid value for '--lr': Input should be greater than 0``."""
        return f"Invalid value for '{clip(flag, PATH_LIMIT)}': {self.text}"


def problem(exc: ValidationError, under: str = "") -> Problem:
    """The first problem of ``exc`` (pydantic's order, a missing key after every other one: a
    misspelt key usually explains it); ``under`` is the validated value's own path in its
    document (``config``: ``'config.lr' is invalid``)."""
    first = min(exc.errors(), key=lambda e: e["type"] == "missing")
    loc = tuple(first["loc"])
    path = ".".join(str(part) for part in ((under,) if under else ()) + loc)
    return Problem(loc, clip(path, PATH_LIMIT), error_text(first))


def error_text(error: ErrorDetails) -> str:
    """pydantic's message of one error as ours say it: without its ``Value error, `` prefix,
    clipped to :data:`TEXT_LIMIT` characters, control characters escaped."""
    return clip(str(error["msg"]).removeprefix("Value error, "), TEXT_LIMIT)


def validation_error(
    exc: ValidationError,
    root: type[BaseModel],
    locate: Callable[[Loc], Location],
    *,
    error: type[SpdnnError] = SpecError,
    word: str = "key",
    where: Callable[[Loc, str], str] | None = None,
    plain: Mapping[str, str] | None = None,
    hint: Callable[[Loc, str, str], str | None] | None = None,
) -> SpdnnError:
    """``exc`` (raised validating ``root``) as one located ``error``.

    ``locate`` maps an error's data path to a :class:`Location`; ``word`` names a key in the
    unknown-key message; ``where(loc, kind)`` is the prefix naming the place (default: the
    dotted path, ``train.lr: ``); ``plain`` rewords pydantic's messages by error type;
    ``hint(loc, kind, text)`` gives the hint of any problem but an unknown key, whose hint is
    the suggestion and the allowed keys.
    """
    first = first_error(exc, locate)
    loc, kind = tuple(first["loc"]), first["type"]
    prefix = (where or dotted)(loc, kind)
    if kind == "extra_forbidden":
        key = str(loc[-1])
        allowed = allowed_keys(model_at(root, loc[:-1]))
        close = suggest(key, allowed)
        lead = f"did you mean '{close}'? " if close else ""
        return error(
            f"{prefix}unknown {word} '{clip(key)}'",
            locate(loc),
            hint=(lead + "allowed: " + ", ".join(allowed)) if allowed else None,
        )
    if kind == "missing":
        text = f"missing required key '{clip(str(loc[-1]))}'"
    else:
        text = (plain or {}).get(kind) or error_text(first)
    return error(prefix + text, locate(loc), hint=hint(loc, kind, text) if hint else None)


def first_error(exc: ValidationError, locate: Callable[[Loc], Location]) -> ErrorDetails:
    """The first problem in the file, by line; a missing key counts after every other one."""
    return min(
        exc.errors(),
        key=lambda e: (e["type"] == "missing", locate(tuple(e["loc"])).line or 0),
    )


def dotted(loc: Loc, kind: str) -> str:
    """The default place of a problem: ``train.lr: `` (the owner's path for an unknown key)."""
    path = loc[:-1] if kind in ("extra_forbidden", "missing") else loc
    return ".".join(clip(str(part)) for part in path) + ": " if path else ""


def suggest(key: str, allowed: Sequence[str]) -> str | None:
    """The allowed key closest to a misspelt ``key`` (difflib, ignoring case), or None when none
    is close."""
    lowered = {name.lower(): name for name in reversed(allowed)}  # the first of equal spellings
    close = difflib.get_close_matches(key[:40].lower(), list(lowered), n=1)
    return lowered[close[0]] if close else None


def allowed_keys(model: type[BaseModel] | None) -> list[str]:
    """The keys a model accepts, as a file spells them (aliases where set), sorted."""
    if model is None:
        return []
    return sorted(field.alias or name for name, field in model.model_fields.items())


def model_at(root: type[BaseModel], loc: Loc) -> type[BaseModel] | None:
    """The model that owns the keys at data path ``loc`` under ``root`` (None if none does).

    List indexes and mapping keys are stepped over; a union's member named in the path (as
    pydantic names it) is taken; otherwise the first model in the annotation."""
    annotation: Any = root
    for part in loc:
        if isinstance(part, int):
            continue  # an item of a list or tuple: the items' models are in the annotation
        models = _models(annotation)
        field = next(
            (f for m in models for n, f in m.model_fields.items() if part in (n, f.alias)), None
        )
        named = [m for m in models if m.__name__ == part]
        if field is not None:
            annotation = field.annotation
        elif named:
            annotation = named[0]
        elif not _is_mapping(annotation):
            return None
    models = _models(annotation)
    return models[0] if models else None


def _models(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation can hold (through unions, lists, tuples, dicts)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [model for arg in get_args(annotation) for model in _models(arg)]


def _is_mapping(annotation: Any) -> bool:
    """Whether an annotation is, or can be, a mapping (whose keys then appear in a path)."""
    origin = get_origin(annotation)
    if isinstance(origin, type) and issubclass(origin, Mapping):
        return True
    return any(_is_mapping(arg) for arg in get_args(annotation))
