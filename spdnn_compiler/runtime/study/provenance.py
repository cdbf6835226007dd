"""What a study ran with, as ``results.json`` keeps it: :class:`StudySettings` (the training
settings as run, with the seeds, ablation and quick flags) and :class:`Versions` (the software
and machine). The fields readers use are typed; every other key is kept as given (the training
settings grow with spdnnc), and only keys given are written, so a file reads back as it was.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_serializer

Scalar = str | int | float | bool | None


class Listing(BaseModel):
    """A record of named values: the declared fields typed, other keys kept; written with the
    keys it was given only."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    @model_serializer(mode="wrap")
    def _given_only(self, handler: Any) -> dict[str, Any]:
        data: dict[str, Any] = handler(self)
        unset = set(type(self).model_fields) - self.model_fields_set
        return {k: v for k, v in data.items() if k not in unset}

    def listing(self) -> dict[str, Any]:
        """Every key given and its value, sorted by key (as the file holds them)."""
        return dict(sorted(self.model_dump().items()))


class StudySettings(Listing):
    """The study's training settings as run (its ``train:`` block with the command line's
    overrides; a recipe's field left unset is None) and its seeds, ablation and quick flags."""

    __pydantic_extra__: dict[str, Scalar | list[int]] = Field(init=False)

    seeds: list[int] = Field(default_factory=list, max_length=1000)
    epochs: int | None = None
    patience: int | None = None
    recipe: str | None = None


class Versions(Listing):
    """The versions a result depends on (spdnnc, Python, torch, numpy, OpenCV, the platform)
    and the machine's CPU count and torch's threads."""

    __pydantic_extra__: dict[str, Scalar] = Field(init=False)

    cpu_count: int | None = None
    threads: int | None = None
