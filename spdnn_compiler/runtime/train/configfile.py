"""``spdnnc train --config run.yaml``: a :class:`TrainConfig` written as YAML.

The file holds any of the config's fields (``data``, ``out``, ``model`` and the settings, by
their names: ``lr: 0.001``, ``batch_size: 16``); the options given on the command line win over
it. It is read bounded (1 MB) and safely (no tags, anchors or aliases, duplicate keys refused:
the spec files' loader), and a wrong key or value is reported at its line of the file, with the
nearest allowed key. Paths in it are taken as on the command line (from the current folder).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ...errors import Location, SpecError
from ...fileio import read_bounded
from ...source import parse_yaml
from ...validation import validation_error
from ..model.config import TrainConfig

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


def config_with(path: str | Path, given: dict[str, Any]) -> TrainConfig:
    """The config of ``path`` with the command line's ``given`` options over it; an error at
    the file's line when the problem is in a value the file gave."""
    data, source = read_config(path)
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
        return TrainConfig.model_validate(merged)
    except ValidationError as exc:
        first = exc.errors()[0]
        top = first["loc"][0] if first["loc"] else None
        if top in given:
            raise SpecError(
                f"--{str(top).replace('_', '-')}: {first['msg']}"[:300], Location("command line")
            ) from None
        error = validation_error(exc, TrainConfig, source.locate, hint=lambda *_: HINT)
        raise error from None
