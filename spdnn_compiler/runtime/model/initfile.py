"""The init file (``init.pt``): a merged model's starting weights, made by ``spdnnc inherit``.

Data only, like a checkpoint (written by :func:`.checkpoint.save`, read by the safe reader):
the weights, the merged spec, the sha256 of the model's code, and which part each node took
its weights from.
"""

from __future__ import annotations

import torch

from ...errors import Location, ModelError
from .safefile import read_payload

FORMAT = "spdnnc-init"
VERSION = 1


def load_init(path: str, source_sha256: str) -> dict[str, torch.Tensor]:
    """The weights of an ``init.pt`` for a model whose code hashes to ``source_sha256``."""
    data = read_payload(path, FORMAT, f"a {FORMAT} file", "make it with spdnnc inherit")
    if data["source_sha256"] != source_sha256:
        raise ModelError(
            "this init.pt was built for another merged model",
            Location(path),
            hint="build it with spdnnc inherit for the MODEL you train",
        )
    return dict(data["model"])
