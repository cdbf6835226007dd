"""How a shipped model was made: the commands behind it, where its run started, its commits.

Part of tools/ship.py: the record's ``commands``, ``init``, ``commit`` and ``data_commit``.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
from collections.abc import Sequence
from pathlib import Path

from spdnn_compiler.errors import SpdnnError
from spdnn_compiler.fileio import file_sha256
from spdnn_compiler.runtime.data.layout import read_manifest
from spdnn_compiler.runtime.model import checkpoint, safefile
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import RECIPES, Precision, Recipe, Task, TrainConfig
from spdnn_compiler.runtime.model.shipped import SEGMENTER, shipped_path
from spdnn_compiler.runtime.model.shiprecord import WarmStart, read_record
from spdnn_compiler.runtime.train import labels

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Origin:
    """Where a run started, read before the new model is written (a run fine-tuned from the
    shipped model it replaces, ``--init paper-gray``, would else read itself): the checkpoint
    its ``--init`` names and, for a shipped model's name, the commands that made that model."""

    start: Checkpoint | None
    base: list[str]


def origin(config: TrainConfig) -> Origin:
    """The run's :class:`Origin`, read before the new model is written."""
    named = shipped_path(config.init) if config.init else None
    if named is None or not named.with_suffix(".json").is_file():
        return Origin(warm_start(config), [])
    base = list(read_record(named.with_suffix(".json")).commands)
    return Origin(checkpoint.load(str(named)), base)  # its epochs and loss: the init record


MAX_STAGES = 8  # the --init chain followed back at most this far


def commands(
    config: TrainConfig, data: str, start: Checkpoint | None = None, base: Sequence[str] = ()
) -> list[str]:
    """The commands that made the data and the run (from the run's own config), the first stage
    first, each data folder's before its first stage. ``base``: the commands of the shipped
    model an ``--init NAME`` started from, which stand for its stages; else the stages are
    those the ``--init`` checkpoint ``start`` came from, followed back."""
    stages: list[TrainConfig] = []
    while not base and start is not None and len(stages) < MAX_STAGES:
        stages.append(start.config)
        start = warm_start(start.config)
    lines = list(base)
    made = {line.split()[4] for line in base if line.startswith("spdnnc data synth --out ")}
    for stage in [*reversed(stages), config]:
        folder = data if stage is config else stage.data
        if folder not in made:
            made.add(folder)
            lines += data_commands(folder)
        lines.append(train_command(stage, folder))
    return lines


LEGACY_DATA = "--count 4400 --seed 7 --synth-version 2"  # the shipped v2 models' folder


def data_commands(data: str) -> list[str]:
    """The commands that rendered a synth folder and its stereo targets, from its manifest
    (:data:`LEGACY_DATA` when it has none that names its count, seed and version); for a labels
    overlay, its data folder's and then the ``spdnnc data labels`` that made it."""
    source = labels.overlay_source(Path(data))
    if source is not None:
        shown = os.path.relpath(source, ROOT) if source.is_relative_to(ROOT) else str(source)
        return [*data_commands(shown), labels_command(data, shown)]
    try:
        m = read_manifest(Path(data))
    except SpdnnError:
        m = None
    synth = LEGACY_DATA
    if m is not None and None not in (m.count, m.seed, m.version):
        synth = f"--count {m.count} --seed {m.seed} --synth-version {m.version}"
    return [f"spdnnc data synth --out {data} {synth}", f"spdnnc data targets {data}"]


def labels_command(overlay: str, source: str) -> str:
    """The ``spdnnc data labels`` line of an overlay: the shipped segmenter when its labels
    record's key names that file, else a placeholder for the checkpoint."""
    record = labels.read_record(Path(overlay) / labels.RECORD)
    named = shipped_path(SEGMENTER)
    model = "SEGMENTER.pt"
    if record is not None and named is not None and record.key.startswith(file_sha256(named)):
        model = SEGMENTER
    return f"spdnnc data labels {source} --model {model} -o {overlay}"


def warm_start(config: TrainConfig) -> Checkpoint | None:
    """The checkpoint a run was fine-tuned from (its ``--init``), or None."""
    init = config.init
    if not init or not safefile.is_checkpoint(init):
        return None
    try:
        return checkpoint.load(init)
    except Exception:  # an init.pt from spdnnc inherit is not a checkpoint
        return None


def train_command(config: TrainConfig, data: str) -> str:
    """One ``spdnnc train`` line with the settings the run was given explicitly."""
    keys = ("epochs", "patience", "batch_size", "seed", "init", "limit", *RECIPES[Recipe.DEFAULT])
    values = config.model_dump(mode="json")
    given = {k: values[k] for k in keys if values[k] is not None}
    if config.precision is not Precision.AUTO:
        given["precision"] = config.precision.value
    flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in sorted(given.items()))
    task = "" if config.task is Task.DEPTH else f" --task {config.task.value}"
    return (
        f"spdnnc train {' '.join(config.model)} --data {data} --out {config.out} "
        f"--input {config.input.value} --target {config.target.value}{task} --recipe "
        f"{config.recipe.value} {flags}"
    )


def init_record(config: TrainConfig, start: Checkpoint | None) -> WarmStart | None:
    """What a fine-tuned model started from: the run, its epochs and its loss."""
    if start is None or config.init is None:
        return None
    loss = start.config.resolved().loss
    return WarmStart(start=config.init, epochs=start.epoch, loss=loss.value)


def data_commit(data: str) -> str:
    """The commit the data folder was rendered at (DATA.commit beside it), else HEAD's; a
    labels overlay's is its data folder's."""
    source = labels.overlay_source(Path(data))
    if source is not None:
        return data_commit(str(source))
    stamp = Path(f"{data.rstrip('/')}.commit")
    if stamp.is_file():
        return stamp.read_text().strip()
    return head()


def head() -> str:
    """The commit checked out now."""
    run = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    return run.stdout.strip()
