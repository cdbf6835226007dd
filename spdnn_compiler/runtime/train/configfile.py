"""``spdnnc train --config run.yaml``: a :class:`TrainConfig` written as YAML.

The file holds any of the config's fields (``data``, ``out``, ``model`` and the settings, by
their names: ``lr: 0.001``, ``batch_size: 16``); the options given on the command line win over
it. It is read bounded (1 MB) and safely (no tags, anchors or aliases, duplicate keys refused:
the spec files' loader), and a wrong key or value is reported at its line of the file, with the
nearest allowed key. Paths in it are taken as on the command line (from the current folder).

``seeds:`` is ``--seeds`` in the file (``0-9``, ``0,3,7`` or a list of seeds, with the same
limits); it and ``seed:`` are one setting, so the file gives one of them, and a ``--seed`` or
``--seeds`` on the command line wins over either.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ...errors import Location, ModelError, SpecError
from ...fileio import read_bounded
from ...source import Source, parse_yaml
from ...validation import problem, validation_error
from ..model.config import TrainConfig
from ..options import parse_seeds

MAX_CONFIG_BYTES = 1024 * 1024
HINT = "a train config holds TrainConfig's fields (docs/training.md: 'A config file')"


def read_config(path: str | Path) -> tuple[dict[str, Any], Any]:
    """The file's mapping and its parsed source (for locating its keys)."""
    file = Path(path)
    raw = read_bounded(file, MAX_CONFIG_BYTES, "a train config", SpecError)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError("the train config is not UTF-8 text", Location(str(file))) from None
    source = parse_yaml(text, str(file))
    if not isinstance(source.data, dict):
        raise SpecError(
            "a train config is a mapping of TrainConfig's fields (data:, out:, model:, lr:, ...)",
            source.at(1, 1),
            hint=HINT,
        )
    return source.data, source


@dataclass(frozen=True)
class FileRun:
    """What a train config asks for: the run's config, and the file's ``seeds:`` (None when
    it has none)."""

    config: TrainConfig
    seeds: list[int] | None


def config_with(path: str | Path, given: dict[str, Any]) -> TrainConfig:
    """The config of ``path`` with the command line's ``given`` options over it; an error at
    the file's line when the problem is in a value the file gave."""
    return run_with(path, given).config


def run_with(path: str | Path, given: dict[str, Any]) -> FileRun:
    """:func:`config_with`, and the file's ``seeds:`` read as ``--seeds`` is."""
    data, source = read_config(path)
    seeds = _seeds(data, source) if "seeds" in data else None
    data = {k: v for k, v in data.items() if k != "seeds"}
    if isinstance(data.get("model"), str):
        data = {**data, "model": [data["model"]]}  # one spec file needs no list
    merged = {**data, **given}
    for key in ("data", "out", "model"):
        if not merged.get(key):
            raise SpecError(
                f"the train config gives no '{key}' (and neither does the command line)",
                source.at(1, 1),
                hint=f"add '{key}:' to the file or give it on the command line",
            )
    try:
        return FileRun(TrainConfig.model_validate(merged), seeds)
    except ValidationError as exc:
        first = problem(exc)
        top = first.loc[0] if first.loc else None
        if top in given:
            flag = "--" + str(top).replace("_", "-")
            raise SpecError(first.option(flag), Location("command line")) from None
        error = validation_error(exc, TrainConfig, source.locate, hint=lambda *_: HINT)
        raise error from None


def _seeds(data: dict[str, Any], source: Source) -> list[int]:
    """The file's ``seeds:``: ``0-9``, ``0,3,7``, one seed or a list of seeds."""
    value, where = data["seeds"], source.locate(("seeds",))
    if "seed" in data:
        raise SpecError(
            "give seed: or seeds:, not both",
            where,
            hint="seeds: trains one model per seed, each in OUT/seed<k>",
        )
    if isinstance(value, list) and value and all(type(v) is int for v in value):
        text = ",".join(str(v) for v in value)
    elif type(value) is int or isinstance(value, str):
        text = str(value)
    else:
        raise SpecError("seeds: is a list of seeds: 0-9, 0,3,7 or [0, 3, 7]", where, hint=HINT)
    try:
        return parse_seeds(text, "seeds:")
    except ModelError as exc:
        raise SpecError(exc.message, where, hint=exc.hint) from None
