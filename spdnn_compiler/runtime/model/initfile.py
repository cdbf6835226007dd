"""The init file (``init.pt``): a merged model's starting weights, made by ``spdnnc inherit``.

One typed :class:`InitFile`, data only like a checkpoint (written by :func:`.checkpoint.save`,
read by the safe reader and validated field by field): the weights, the merged spec, the
sha256 of the model's code, the parts' checkpoints, and which parts each node took its weights
from (or that no part covered it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from ...errors import Location, ModelError
from .fields import PayloadFields
from .safefile import read_payload

FORMAT = "spdnnc-init"
VERSION = 1


@dataclass
class InitFile:
    """Everything ``spdnnc inherit`` writes."""

    model: dict[str, torch.Tensor]
    spec_yaml: str
    source_sha256: str
    parts: dict[str, str] = field(default_factory=dict)  # part name -> its checkpoint
    sources: dict[str, list[str]] = field(default_factory=dict)  # node -> the parts it took
    random: list[str] = field(default_factory=list)  # nodes no part covers

    def to_payload(self) -> dict[str, Any]:
        """The pickled content: plain data only."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "model": self.model,
            "spec_yaml": self.spec_yaml,
            "source_sha256": self.source_sha256,
            "parts": dict(self.parts),
            "sources": self.sources,
            "random": self.random,
        }

    @classmethod
    def from_payload(cls, data: dict[str, Any], where: str) -> InitFile:
        """Validate an unpickled payload field by field; a ModelError names the bad field."""
        if data.get("version") != VERSION:
            raise ModelError(
                f"init file version {str(data.get('version'))[:20]} is not supported (this "
                f"spdnnc reads version {VERSION})",
                Location(where),
            )
        check = PayloadFields(data, where, "init file", "inherit")
        return cls(
            model=check.weights("model"),
            spec_yaml=check.text("spec_yaml"),
            source_sha256=check.text("source_sha256"),
            parts=check.names("parts"),
            sources=check.name_lists("sources"),
            random=check.text_list("random"),
        )

    @classmethod
    def read(cls, path: str | Path) -> InitFile:
        """Read and validate an init file without executing anything in it."""
        data = read_payload(path, FORMAT, f"a {FORMAT} file", "make it with spdnnc inherit")
        return cls.from_payload(data, str(path))


def load_init(path: str, source_sha256: str) -> dict[str, torch.Tensor]:
    """The weights of an ``init.pt`` for a model whose code hashes to ``source_sha256``."""
    init = InitFile.read(path)
    if init.source_sha256 != source_sha256:
        raise ModelError(
            "this init.pt was built for another merged model",
            Location(path),
            hint="build it with spdnnc inherit for the MODEL you train",
        )
    return init.model
