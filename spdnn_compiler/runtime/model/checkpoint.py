"""The checkpoint: one typed :class:`Checkpoint`, written and read only here.

A checkpoint is data (tensors, numbers, strings), read by the safe reader (:mod:`.safefile`:
``weights_only=True``, the zip's directory checked against size caps first) and validated field
by field before any use (:meth:`Checkpoint.from_payload`; a wrong field is named in the error).
It holds the weights, the optimizer state, epoch and step, every RNG state, the run's
:class:`TrainConfig`, the merged spec (YAML text), the sha256 of the model's code, the history
of every epoch and the convergence record. It is written to a temporary file in the destination
folder, flushed, fsynced and renamed, so a crash at any moment leaves either the old file or the
new one.

Version 1 files (before the typed config) are read too: their settings were the paper's SGD.
"""

from __future__ import annotations

import math
import os
import random
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, cast

import numpy as np
import torch
from pydantic import ValidationError

from ...errors import Location, ModelError, OutputError
from ...fileio import output_target
from ...validation import problem
from .config import Loss, Recipe, TrainConfig
from .fields import PayloadFields
from .records import EpochRow
from .safefile import HINT, payload, read_payload

FORMAT = "spdnnc-checkpoint"
VERSION = 2
WHAT = "an spdnnc checkpoint"


MT_WORDS = 625  # random.getstate()'s Mersenne Twister state: 624 words and the position


@dataclass(frozen=True)
class RngState:
    """Python's, NumPy's and torch's RNG states (and CUDA's, one per device) as plain data
    (tuples, ints, tensors): what a resumed run restores to continue the same streams."""

    python: tuple[Any, ...]  # random.getstate(): (version, 625 ints, gauss)
    numpy: tuple[str, torch.Tensor, int, int, float]  # np.random.get_state(), keys as int64
    cpu: torch.Tensor  # torch's (the payload's "torch")
    cuda: list[torch.Tensor]

    @classmethod
    def capture(cls) -> RngState:
        """This process's RNG states now."""
        kind, keys, pos, has_gauss, cached = np.random.get_state()
        keys64 = torch.from_numpy(np.asarray(keys, dtype=np.int64))
        return cls(
            python=random.getstate(),
            numpy=(str(kind), keys64, int(pos), int(has_gauss), float(cached)),
            cpu=torch.get_rng_state(),
            cuda=torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        )

    def restore(self) -> None:
        """Set this process's RNG states to these."""
        random.setstate(self.python)
        kind, keys, pos, has_gauss, cached = self.numpy
        np.random.set_state((kind, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
        torch.set_rng_state(self.cpu)
        if self.cuda and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(self.cuda)

    def to_payload(self) -> dict[str, Any]:
        """The pickled content (the checkpoint's ``rng``)."""
        return {"python": self.python, "numpy": self.numpy, "torch": self.cpu, "cuda": self.cuda}

    @classmethod
    def from_payload(cls, value: dict[Any, Any], check: PayloadFields) -> RngState:
        """The checkpoint's ``rng``, each state checked for its shape (a ModelError if not)."""
        python, numpy, cpu, cuda = (value.get(k) for k in ("python", "numpy", "torch", "cuda"))
        if not _python_state(python):
            raise check.fail("rng.python", "not a Python RNG state")
        if not _numpy_state(numpy):
            raise check.fail("rng.numpy", "not a NumPy RNG state")
        if not _byte_tensor(cpu):
            raise check.fail("rng.torch", "not a torch RNG state")
        if not isinstance(cuda, list) or not all(_byte_tensor(t) for t in cuda):
            raise check.fail("rng.cuda", "not a list of CUDA RNG states")
        return cls(
            python=cast(tuple[Any, ...], python),
            numpy=cast(tuple[str, torch.Tensor, int, int, float], numpy),
            cpu=cast(torch.Tensor, cpu),
            cuda=cuda,
        )


def _python_state(value: object) -> bool:
    if not isinstance(value, tuple) or len(value) != 3 or not isinstance(value[1], tuple):
        return False
    words = value[1]
    return len(words) == MT_WORDS and all(type(w) is int and 0 <= w < 2**32 for w in words)


def _numpy_state(value: object) -> bool:
    if not isinstance(value, tuple) or len(value) != 5:
        return False
    kind, keys, pos, has_gauss, cached = value
    return (
        kind == "MT19937"
        and isinstance(keys, torch.Tensor)
        and keys.dtype == torch.int64
        and tuple(keys.shape) == (MT_WORDS - 1,)
        and type(pos) is int
        and 0 <= pos <= MT_WORDS - 1
        and type(has_gauss) is int
        and type(cached) is float
    )


def _byte_tensor(value: object) -> bool:
    return isinstance(value, torch.Tensor) and value.dtype == torch.uint8 and value.dim() == 1


def rng_state() -> RngState:
    """Python, NumPy and torch RNG states now (:meth:`RngState.capture`)."""
    return RngState.capture()


def set_rng_state(state: RngState) -> None:
    """Restore what :func:`rng_state` captured."""
    state.restore()


@dataclass
class Checkpoint:
    """Everything a run saves at the end of an epoch."""

    config: TrainConfig
    model: dict[str, torch.Tensor]
    source_sha256: str
    spec_yaml: str | None = None  # None for a hand-written model
    model_file: str | None = None
    optimizer: dict[str, Any] | None = None
    epoch: int = 0
    step: int = 0
    best_val_loss: float = math.inf
    best_epoch: int = 0
    history: list[EpochRow] = field(default_factory=list)
    rng: RngState | None = None
    parameters: int = 0
    converged: bool = False

    def to_payload(self) -> dict[str, Any]:
        """The pickled content: plain data only."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "config": self.config.to_dict(),
            "model": self.model,
            "source_sha256": self.source_sha256,
            "spec_yaml": self.spec_yaml,
            "model_file": self.model_file,
            "optimizer": self.optimizer,
            "epoch": self.epoch,
            "step": self.step,
            "best_val_loss": self.best_val_loss,
            "best_epoch": self.best_epoch,
            "history": [row.model_dump() for row in self.history],
            "rng": None if self.rng is None else self.rng.to_payload(),
            "parameters": self.parameters,
            "converged": self.converged,
        }

    @classmethod
    def from_payload(cls, data: object, where: str) -> Checkpoint:
        """Validate an unpickled payload field by field; a ModelError names the bad field."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ModelError("not an spdnnc checkpoint", Location(where), hint=HINT)
        version = data.get("version")
        if version not in (1, VERSION):
            raise ModelError(
                f"checkpoint version {str(version)[:20]} is not supported (this spdnnc reads "
                f"versions 1 and {VERSION})",
                Location(where),
            )
        check = PayloadFields(data, where)
        rng = check.mapping("rng", optional=True)
        return cls(
            config=_config(data.get("config"), version, where),
            model=check.weights("model"),
            source_sha256=check.text("source_sha256"),
            spec_yaml=check.text("spec_yaml", optional=True),
            model_file=check.text("model_file", optional=True),
            optimizer=check.mapping("optimizer", optional=True),
            epoch=check.count("epoch"),
            step=check.count("step"),
            best_val_loss=check.loss("best_val_loss"),
            best_epoch=check.count("best_epoch", default=0),
            history=check.rows("history"),
            rng=None if rng is None else RngState.from_payload(rng, check),
            parameters=check.count("parameters", default=0),
            converged=bool(data.get("converged", False)),
        )


def _config(raw: object, version: object, where: str) -> TrainConfig:
    """The run's config; version 1 stored the paper's SGD settings as a flat dict."""
    if not isinstance(raw, dict):
        raise ModelError(
            "the checkpoint's 'config' is missing or not a mapping", Location(where), hint=HINT
        )
    values = dict(raw)
    if version == 1:
        known = set(TrainConfig.model_fields)
        values = {k: v for k, v in values.items() if k in known and v is not None}
        if isinstance(values.get("model"), str):
            values["model"] = values["model"].split(" ") if values["model"] else []
        values.update(recipe=Recipe.PAPER.value, patience=0, cache=False, workers=0)
    values.setdefault("loss", Loss.MSE.value)  # written before the loss was a setting
    try:
        return TrainConfig.model_validate(values)
    except ValidationError as exc:
        raise ModelError(f"the checkpoint's {problem(exc, 'config')}", Location(where)) from None


def save(path: Path, ckpt: Checkpoint | dict[str, Any]) -> None:
    """Write a checkpoint (or an init file's payload, :mod:`.initfile`) atomically: temp,
    fsync, rename, fsync."""
    path = output_target(path)  # a special file is refused, a symlink written through
    payload = ckpt.to_payload() if isinstance(ckpt, Checkpoint) else ckpt
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        message = f"cannot write the checkpoint: {exc.strerror}"
        raise OutputError(message, Location(str(path))) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(payload, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        message = f"cannot write the checkpoint: {exc.strerror}"
        raise OutputError(message, Location(str(path))) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load(path: str | Path) -> Checkpoint:
    """Read and validate a training checkpoint without executing anything in it."""
    return Checkpoint.from_payload(read_payload(path, FORMAT, WHAT, HINT), str(path))


def from_handle(handle: BinaryIO, where: str) -> Checkpoint:
    """:func:`load` of a file already open (:func:`.safefile.opened`)."""
    return Checkpoint.from_payload(payload(handle, Path(where), FORMAT, WHAT, HINT), where)
