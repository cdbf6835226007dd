"""The records a study keeps to decide whether a finished run can be reused: a run's
:class:`Stamp` (in its ``eval.json`` as ``training.stamp``, and in ``results.json``), and a
warm start's :class:`InitRecord` (``init-seed<k>.json`` beside its ``init.pt``: what it was
derived from, :class:`InitKey`). :func:`stamp_of` makes a stamp, :func:`stamp_changes` names
what differs between two; :mod:`.runs` decides with them.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_serializer

from ..model.config import TrainConfig

Digest = str  # a sha256, hex (or a marker such as "(unchanged)": see :mod:`.runs`)


class Stamp(BaseModel):
    """What a finished run computed: the settings that define it (canonical JSON of
    :func:`settings_of`), the data folder's fingerprint, the sha256 of the model's code
    and, for a warm start, the sha256 of what its init file derives from. A stamp of an older
    spdnnc may lack any of them (then everything differs); those absent are not written."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    settings: str | None = None
    data: Digest | None = None
    model: Digest | None = None
    init: Digest | None = None  # warm starts only (older stamps have none)

    @model_serializer(mode="wrap")
    def _present_only(self, handler: Any) -> dict[str, Any]:
        data: dict[str, Any] = handler(self)
        return {k: v for k, v in data.items() if v is not None}

    def settings_values(self) -> dict[str, Any]:
        """The settings as a mapping by name; empty when absent, not JSON, nested past
        Python's limit, or not an object."""
        try:
            values = json.loads(self.settings if self.settings is not None else "{}")
        except (ValueError, RecursionError):
            return {}
        return values if isinstance(values, dict) else {}


# How a run runs, not what it computes; the data and the model are compared by their
# fingerprint and code hash, not their paths. (Unlike a resume, epochs and patience count.)
NOT_STAMPED = frozenset(
    {"out", "workers", "threads", "device", "cache", "compile", "data", "init", "model"}
)


def settings_of(cfg: TrainConfig) -> dict[str, Any]:
    """The settings that define what a run computes."""
    data = cfg.resolved().model_dump(mode="json")
    return {k: v for k, v in data.items() if k not in NOT_STAMPED}


def stamp_of(
    cfg: TrainConfig, model_sha256: str, fingerprint: str, init: str | None = None
) -> Stamp:
    """The stamp of a run: its settings (canonical JSON), data fingerprint, model hash, and a
    warm start's ``init`` (the sha256 of what its init file derives from)."""
    settings = json.dumps(settings_of(cfg), sort_keys=True, separators=(",", ":"))
    return Stamp(settings=settings, data=fingerprint, model=model_sha256, init=init)


def stamp_changes(old: Stamp, new: Stamp) -> list[str]:
    """What differs between two stamps, in words (empty: the same run)."""
    changes = []
    try:
        a = json.loads(old.settings if old.settings is not None else "{}")
        b = json.loads(new.settings or "")
    except json.JSONDecodeError:
        a, b = {}, {"settings": "?"}
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            changes.append(f"{key} {a.get(key)!r} -> {b.get(key)!r}")
    if old.data != new.data:
        changes.append("the data folder's content")
    if old.model != new.model:
        changes.append("the model (its specs)")
    if old.init is not None and old.init != new.init:  # older stamps have none
        changes.append("the warm start's parts (its init file)")
    return changes


class _Trained(BaseModel):
    """The ``training`` of an ``eval.json``, as far as the stamp (other keys ignored)."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    stamp: Stamp = Field(default_factory=Stamp)


class _Stamped(BaseModel):
    """An ``eval.json`` (a seed's result, or the segmenter's), as far as its stamp."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    training: _Trained = Field(default_factory=_Trained)


def recorded_stamp(eval_json: object) -> Stamp:
    """The stamp an ``eval.json``'s content records; an empty one (everything differs) when it
    has none or one of another shape (an older spdnnc's)."""
    try:
        return _Stamped.model_validate(eval_json).training.stamp
    except ValidationError:
        return Stamp()


class InitKey(BaseModel):
    """What a warm start's ``init.pt`` derives from: the sha256 of every spec file and of every
    part's checkpoint (by part name), and the input channels."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    specs: list[Digest]
    channels: int
    parts: dict[str, Digest]


class InitRecord(BaseModel):
    """``init-seed<k>.json``: the :class:`InitKey` its ``init.pt`` was made from."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    derived_from: InitKey

    def text(self) -> str:
        """The file's text (sorted keys, one line)."""
        return json.dumps(self.model_dump(), sort_keys=True) + "\n"
