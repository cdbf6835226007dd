"""Typed reads of the fields of an unpickled payload (a checkpoint, an init file): each
failure is a located ModelError naming the field."""

from __future__ import annotations

import math
from typing import Any

import torch
from pydantic import ValidationError

from ...errors import Location, ModelError
from .records import EpochRow


class PayloadFields:
    """Typed reads of a payload's fields, each failure a located ModelError naming the field."""

    def __init__(
        self, data: dict[Any, Any], where: str, kind: str = "checkpoint", writer: str = "train"
    ) -> None:
        self.data, self.where, self.kind, self.writer = data, where, kind, writer

    def fail(self, key: str, what: str) -> ModelError:
        return ModelError(
            f"the {self.kind}'s '{key}' is {what}",
            Location(self.where),
            hint=f"the file is damaged or was not written by spdnnc {self.writer}; use another "
            f"{self.kind}",
        )

    def text(self, key: str, optional: bool = False) -> Any:
        value = self.data.get(key)
        if value is None and optional:
            return None
        if not isinstance(value, str) or len(value) > 10_000_000:
            raise self.fail(key, "missing or not text")
        return value

    def count(self, key: str, default: int | None = None) -> int:
        value = self.data.get(key, default)
        if type(value) is not int or not 0 <= value <= 10**12:
            raise self.fail(key, "missing or not a count >= 0")
        return value

    def loss(self, key: str) -> float:
        value: Any = self.data.get(key)
        if type(value) not in (int, float) or math.isnan(value) or value < 0:
            raise self.fail(key, "missing or not a loss >= 0")
        return float(value)

    def mapping(self, key: str, optional: bool = False) -> Any:
        value = self.data.get(key)
        if value is None and optional:
            return None
        if not isinstance(value, dict):
            raise self.fail(key, "missing or not a mapping")
        return value

    def weights(self, key: str) -> dict[str, torch.Tensor]:
        value = self.mapping(key)
        for name, tensor in value.items():
            if not isinstance(name, str) or not isinstance(tensor, torch.Tensor):
                raise self.fail(key, "not a mapping of names to tensors")
            if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
                raise self.fail(key, f"holding NaN or infinite values (in {name[:80]})")
        return dict(value)

    def rows(self, key: str) -> list[EpochRow]:
        """Epoch rows (:class:`EpochRow`): an epoch 1..10^12 each, every number finite."""
        value = self.data.get(key, [])
        if not isinstance(value, list):
            raise self.fail(key, "not a list of epoch rows")
        rows = []
        for index, row in enumerate(value):
            try:
                rows.append(EpochRow.model_validate(row, strict=True))
            except ValidationError as exc:
                name = ".".join(str(p) for p in exc.errors()[0]["loc"])[:80]
                if not isinstance(row, dict) or name in ("", "epoch"):
                    why = f"not a list of epoch rows (row {index + 1} has no epoch)"
                else:
                    why = f"holding a {name} that is not a finite number (row {index + 1})"
                raise self.fail(key, why) from None
        return rows

    def names(self, key: str) -> dict[str, str]:
        """A mapping of names to text (an init file's parts and their checkpoints)."""
        value = self.mapping(key)
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in value.items()):
            raise self.fail(key, "not a mapping of names to text")
        return dict(value)

    def name_lists(self, key: str) -> dict[str, list[str]]:
        """A mapping of names to lists of names (which parts each node took its weights from)."""
        value = self.mapping(key)
        for name, items in value.items():
            if not isinstance(name, str) or not _texts(items):
                raise self.fail(key, "not a mapping of names to lists of names")
        return {name: list(items) for name, items in value.items()}

    def text_list(self, key: str) -> list[str]:
        """A list of names."""
        value: Any = self.data.get(key)
        if not _texts(value):
            raise self.fail(key, "missing or not a list of names")
        return list(value)


def _texts(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)
