"""Stage 1: network specs. Reading a spec file into its validated model, with locations.

The language itself (the pydantic models, the name rules, the JSON Schema) is
:mod:`.spec_model`; its names are re-exported here, so ``spdnn_compiler.spec`` is the one import
for a spec's reader and its types.
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .errors import Location, SpecError, clip
from .fileio import read_bounded
from .labels import suggest_label
from .layer_kinds import glossary_text
from .source import Source, parse_yaml
from .spec_model import (
    BUILTIN,
    DEFAULT_OUTPUT,
    MAX_LAYERS,
    NAME_PATTERN,
    NAME_RULE,
    Activation,
    Channels,
    Distance,
    Identifier,
    InputRef,
    InputShape,
    LayerOrigin,
    LayerSpec,
    NetworkSpec,
    Options,
    PoolMode,
    Size,
    UnpoolMode,
    json_schema,
)
from .validation import validation_error

__all__ = [
    "Activation",
    "BUILTIN",
    "Channels",
    "DEFAULT_OUTPUT",
    "Distance",
    "Identifier",
    "InputRef",
    "InputShape",
    "json_schema",
    "LayerOrigin",
    "LayerSpec",
    "load_spec",
    "MAX_LAYERS",
    "MAX_SPEC_BYTES",
    "NAME_PATTERN",
    "NAME_RULE",
    "NetworkSpec",
    "Options",
    "parse_spec",
    "PoolMode",
    "Size",
    "SpecFile",
    "UnpoolMode",
]

MAX_SPEC_BYTES = 10 * 1024 * 1024  # a spec is a few kB; 10 MB is far beyond any real one


@dataclass(frozen=True)
class SpecFile:
    """A loaded spec together with its source (for error locations) and its name."""

    path: str
    source: Source
    spec: NetworkSpec
    name: str

    @property
    def sha256(self) -> str:
        """Hash of the file's text, recorded in the emitted model's header."""
        return hashlib.sha256(self.source.text.encode()).hexdigest()

    def locate(self, *path: str | int) -> Location:
        """Location of a key path such as ``("layers", 3, "from")``."""
        return self.source.locate(path)


def load_spec(path: str | Path) -> SpecFile:
    """Read and validate one spec file (a regular file of at most ``MAX_SPEC_BYTES``)."""
    file = str(path)
    data = _read_regular(file)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SpecError(
            f"the file is not UTF-8 text (byte {exc.start} cannot be decoded)",
            Location(file),
            hint="save the spec as UTF-8",
        ) from None
    return parse_spec(text, file)


def _read_regular(file: str) -> bytes:
    """The bytes of a regular spec file of at most ``MAX_SPEC_BYTES``, read by
    :func:`fileio.read_bounded`; a folder, a device, a FIFO or a large file is refused first in
    a spec author's words (the bounded read checks again: the file cannot be swapped meanwhile)."""
    try:
        info = os.stat(file)
    except OSError as exc:
        raise SpecError(f"cannot read spec: {exc.strerror}", Location(file)) from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise SpecError(
            f"cannot read spec: {kind}", Location(file), hint="give the path of a .yaml spec file"
        )
    if info.st_size > MAX_SPEC_BYTES:
        raise SpecError(
            f"the file is larger than {MAX_SPEC_BYTES // (1024 * 1024)} MB; a spec is a few kB",
            Location(file),
            hint="check that this is the spec you meant",
        )
    return read_bounded(file, MAX_SPEC_BYTES, "spec", SpecError)


def parse_spec(text: str, file: str = "<spec>") -> SpecFile:
    """Validate YAML text as a network spec; raise one :class:`SpecError` on the first problem."""
    source = parse_yaml(text, file)
    if not isinstance(source.data, dict):
        raise SpecError(
            "a spec must be a mapping with at least a 'layers' key",
            source.locate(()),
            hint="run 'spdnnc schema' to see the keys a spec may have",
        )
    layers = source.data.get("layers")
    if isinstance(layers, list) and len(layers) > MAX_LAYERS:  # before validating each of them
        raise SpecError(
            f"layers: has {len(layers):,} items, more than {MAX_LAYERS:,}",
            source.locate(("layers",)),
            hint="a network has at most as many layers as a distance may be large",
        )
    try:
        spec = NetworkSpec.model_validate(source.data)
    except ValidationError as exc:
        raise _spec_error(exc, source) from None
    return SpecFile(file, source, spec, spec.name or _stem_name(file, source))


def _stem_name(file: str, source: Source) -> str:
    """The network name taken from the file's stem, which must be a valid name like ``name:``."""
    stem = Path(file).stem
    if len(stem) <= 100 and re.fullmatch(NAME_PATTERN, stem):
        return stem
    raise SpecError(
        f"the spec has no 'name:', and its file stem '{clip(stem)}' is not a valid network "
        f"name ({NAME_RULE})",
        source.at(1, 1),
        hint="add a line such as 'name: net1' to the spec, or rename the file (e.g. net1.yaml)",
    )


def _spec_error(exc: ValidationError, source: Source) -> SpecError:
    """Turn pydantic's first error into a SpecError that names the line and the layer."""
    error = validation_error(
        exc,
        NetworkSpec,
        source.locate,
        word="option",
        where=lambda loc, kind: _where(loc, kind, source.data),
        plain=_PLAIN,
        hint=lambda loc, kind, text: _hint(loc, kind, text, source.data),
    )
    assert isinstance(error, SpecError)
    return error


def _where(loc: tuple[Any, ...], kind: str, data: Any) -> str:
    """The place of a problem: the layer (``layer 3 (3C2P): ``) and, for a wrong value, its key."""
    where = _describe(loc, data)
    if kind in ("extra_forbidden", "missing", "value_error"):
        return where
    return where + (f"{loc[-1]}: " if loc and isinstance(loc[-1], str) else "")


def _hint(loc: tuple[Any, ...], kind: str, text: str, data: Any) -> str | None:
    """The hint for a wrong or missing value; for a label written in the wrong case (``3c2p``)
    the label meant."""
    if kind == "missing":
        return None
    if kind == "value_error" and "label" in text:
        meant = suggest_label(_raw_label(loc, data))
        return (f"did you mean {meant}? " if meant else "") + glossary_text()
    field = str(loc[-1]) if loc and isinstance(loc[-1], str) and kind != "value_error" else ""
    return _HINTS.get(field, "run 'spdnnc schema' for every key and the values it takes")


# Pydantic's wording for the common cases, said the way a spec author thinks of them.
_PLAIN = {
    "dict_type": "expected a mapping (key: value)",
    "model_type": "expected a label such as 3C2P, [label, distance], or a mapping with 'label'",
    "list_type": "expected a list",
    "tuple_type": "expected a list",
    "too_short": "must not be empty",
    "string_pattern_mismatch": f"must be a name of {NAME_RULE}",
    "string_too_long": f"must be a name of {NAME_RULE}",
    "too_long": f"has more than {MAX_LAYERS:,} items",
    "string_type": "expected text",
    "int_type": "expected a whole number",
    "bool_type": "expected true or false",
    "float_type": "expected a number",
}
_HINTS = {
    "filters": "filters is a whole number of output channels, 1 to 65536",
    "distance": "the distance of layer i of a chain is i (the input is 0)",
    "activation": "one of relu, sigmoid, tanh, linear",
    "pool": "pooling is max or avg",
    "unpool": "un-pooling is repeat (the paper's value repeating) or bilinear",
    "dropout": "a probability in [0, 1)",
    "batch_norm": "true or false",
    "layers": "a spec needs a list of layers, e.g. 'layers: [3C, 3C2P, 3C]'",
    "from": "'from' lists layer ids (or 'input'), e.g. 'from: [a, b]'",
    "height": "height and width are whole pixels, 1 to 16384",
    "width": "height and width are whole pixels, 1 to 16384",
    "channels": "1 for a gray image, 2 for gray + segmentation",
    "name": "a network name such as net1 or small_depth",
    "id": "an id such as enc1 or skip_a",
    "networks": "networks lists network names or {network: net1, layer: 3, id: first} entries",
    "network": "a network name such as net1",
}


def _describe(loc: tuple[Any, ...], data: Any) -> str:
    """Name the layer an error path points into, e.g. ``layer 3 (3C2P): ``: the words of
    ``ir.describe``, taken from the raw YAML (the spec is not valid yet, so there is no node)."""
    if len(loc) >= 2 and loc[0] == "layers" and isinstance(loc[1], int):
        item = data["layers"][loc[1]] if isinstance(data, dict) else None
        return f"layer {loc[1] + 1} ({_label_of(item)}): "
    if loc and loc[0] == "output":
        return "the output layer: "
    return ""


def _raw_label(loc: tuple[Any, ...], data: Any) -> str:
    """The label text of the layer an error path points into, as the YAML gives it; '' if none."""
    item: Any = None
    if len(loc) >= 2 and loc[0] == "layers" and isinstance(loc[1], int) and isinstance(data, dict):
        item = data["layers"][loc[1]]
    elif loc and loc[0] == "output" and isinstance(data, dict):
        item = data["output"]
    if isinstance(item, list) and item:
        item = item[0]
    elif isinstance(item, dict):
        item = item.get("label")
    return item if isinstance(item, str) else ""


def _label_of(item: Any) -> str:
    """The label a layer's raw YAML gives, shortened for a message; ``?`` if it has none."""
    if isinstance(item, list) and item:
        item = item[0]
    elif isinstance(item, dict):
        item = item.get("label", "?")
    return clip(str(item)) if isinstance(item, str | int | float) else "?"
