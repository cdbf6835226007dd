"""Stage 1: network specs. Pydantic models of the YAML language and loading with locations."""

from __future__ import annotations

import hashlib
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import Location, SpecError, clip
from .labels import Label, parse_label
from .source import Source, parse_yaml
from .validation import validation_error

Activation = Literal["relu", "sigmoid", "tanh", "linear"]
PoolMode = Literal["max", "avg"]
UnpoolMode = Literal["repeat", "bilinear"]
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_\-]*$"  # ASCII; a letter or '_' first
NAME_RULE = (
    "ASCII letters, digits, '_' or '-', starting with a letter or '_', at most 100 characters"
)
Identifier = Annotated[str, Field(pattern=NAME_PATTERN, max_length=100)]
MAX_SPEC_BYTES = 10 * 1024 * 1024  # a spec is a few kB; 10 MB is far beyond any real one
MAX_LAYERS = 100000  # as many as a stated distance may be
# Integers are strict (no `true` or "8" for 8) and bounded, so a typo cannot ask for 10**20 filters.
Channels = Annotated[StrictInt, Field(ge=1, le=65536)]
Size = Annotated[StrictInt, Field(ge=1, le=16384)]
Distance = Annotated[StrictInt, Field(ge=1, le=100000)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class Options(_Strict):
    """Per-layer options; also the shape of a spec's ``defaults``."""

    filters: Channels | None = Field(None, description="Output channels of a conv layer.")
    activation: Activation | None = Field(None, description="Non-linearity after the layer.")
    batch_norm: StrictBool | None = Field(None, description="Batch norm after a conv layer.")
    dropout: Annotated[float, Field(ge=0.0, lt=1.0)] | None = Field(
        None, description="Dropout probability after a dense layer."
    )
    pool: PoolMode | None = Field(None, description="How data is pooled on the way in.")
    unpool: UnpoolMode | None = Field(None, description="How data is un-pooled on the way in.")


# Built-in defaults, below a spec's ``defaults`` (the output layer has its own: see DEFAULT_OUTPUT).
BUILTIN = Options(activation="relu", batch_norm=True, dropout=0.5, pool="max", unpool="repeat")


class InputRef(_Strict):
    """One input of a layer: the id of a layer (or ``input``), with optional edge qualities."""

    id: Identifier
    pool: PoolMode | None = None
    unpool: UnpoolMode | None = None
    networks: tuple[Identifier, ...] | None = Field(
        None,
        min_length=1,
        description="Networks this connection belongs to (written back by --emit-spec); "
        "default: the networks both layers belong to.",
    )

    @model_validator(mode="before")
    @classmethod
    def _short_form(cls, value: Any) -> Any:
        return {"id": value} if isinstance(value, str) else value


class LayerOrigin(_Strict):
    """One network a written-back layer came from: the network, and its layer there."""

    network: Identifier
    layer: Annotated[StrictInt, Field(ge=1, le=MAX_LAYERS)] | Literal["output"] | None = Field(
        None, description="The layer's number in that network's spec (1 = first), or 'output'."
    )
    id: Identifier | None = Field(None, description="The layer's id in that network's spec.")

    @model_validator(mode="before")
    @classmethod
    def _short_form(cls, value: Any) -> Any:
        return {"network": value} if isinstance(value, str) else value


class LayerSpec(Options):
    """A layer: a label such as ``3C2P`` plus options, an optional stated distance and inputs."""

    label: str = Field(description="The paper's label: kC, kCpP or nF (3C, 3C8P, 30F).")
    distance: Distance | None = Field(None, description="Stated distance; checked if given.")
    id: Identifier | None = Field(None, description="Name for use in other layers' 'from'.")
    from_: tuple[InputRef, ...] | None = Field(
        None,
        alias="from",
        min_length=1,
        description="Inputs (ids or 'input'); default: the previous layer.",
    )
    networks: tuple[LayerOrigin, ...] | None = Field(
        None,
        min_length=1,
        description="The networks this layer came from, each a name or {network, layer, id} "
        "(written back by --emit-spec, so that merges of merges keep them); default: this spec.",
    )

    @model_validator(mode="before")
    @classmethod
    def _short_form(cls, value: Any) -> Any:
        if isinstance(value, str):
            return {"label": value}
        if isinstance(value, list | tuple):
            if len(value) != 2:
                raise ValueError("a layer written as a list must be [label, distance]")
            return {"label": value[0], "distance": value[1]}
        if isinstance(value, dict) and isinstance(value.get("from"), str):
            return {**value, "from": [value["from"]]}
        return value

    @field_validator("label")
    @classmethod
    def _check_label(cls, value: str) -> str:
        return str(parse_label(value))

    @property
    def parsed(self) -> Label:
        """The parsed label."""
        return parse_label(self.label)


class InputShape(_Strict):
    """The network input: channels × height × width (the paper: 1 × 80 × 264)."""

    channels: Channels = 1
    height: Size = 80
    width: Size = 264


DEFAULT_OUTPUT = {"label": "3C", "filters": 1, "activation": "sigmoid", "batch_norm": False}


class NetworkSpec(_Strict):
    """A candidate network: its input, defaults, layers (a chain or a DAG) and output layer."""

    name: Identifier | None = Field(None, description="Network name; default: the file stem.")
    description: str | None = None
    input: InputShape = InputShape()
    defaults: Options = Options()
    layers: list[LayerSpec] = Field(min_length=1, max_length=MAX_LAYERS)
    output: LayerSpec = Field(
        default_factory=lambda: LayerSpec.model_validate(DEFAULT_OUTPUT),
        description="Final layer shared by all networks; default 3C, 1 filter, sigmoid, no BN.",
    )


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
    """The bytes of a regular file; never blocks on a FIFO nor reads a device without end."""
    try:
        # O_NONBLOCK: opening a FIFO would otherwise wait for a writer; fstat then refuses it.
        fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise SpecError(f"cannot read spec: {exc.strerror}", Location(file)) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
        raise SpecError(
            f"cannot read spec: {kind}", Location(file), hint="give the path of a .yaml spec file"
        )
    with os.fdopen(fd, "rb") as handle:
        try:
            data = handle.read(MAX_SPEC_BYTES + 1)
        except OSError as exc:
            raise SpecError(f"cannot read spec: {exc.strerror}", Location(file)) from None
    if len(data) > MAX_SPEC_BYTES:
        raise SpecError(
            f"the file is larger than {MAX_SPEC_BYTES // (1024 * 1024)} MB; a spec is a few kB",
            Location(file),
            hint="check that this is the spec you meant",
        )
    return data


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
        hint=_hint,
    )
    assert isinstance(error, SpecError)
    return error


def _where(loc: tuple[Any, ...], kind: str, data: Any) -> str:
    """The place of a problem: the layer (``layer 3 (3C2P): ``) and, for a wrong value, its key."""
    where = _describe(loc, data)
    if kind in ("extra_forbidden", "missing", "value_error"):
        return where
    return where + (f"{loc[-1]}: " if loc and isinstance(loc[-1], str) else "")


def _hint(loc: tuple[Any, ...], kind: str, text: str) -> str | None:
    """The hint for a wrong or missing value."""
    if kind == "missing":
        return None
    if kind == "value_error" and "label" in text:
        return "labels are the paper's: 3C = 3×3 conv, 3C8P = 3×3 conv on data pooled 8×, 30F"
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


def _label_of(item: Any) -> str:
    """The label a layer's raw YAML gives, shortened for a message; ``?`` if it has none."""
    if isinstance(item, list) and item:
        item = item[0]
    elif isinstance(item, dict):
        item = item.get("label", "?")
    return clip(str(item)) if isinstance(item, str | int | float) else "?"


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a spec, accepting the short layer forms (``3C2P``, ``[3C2P, 4]``)."""
    schema = NetworkSpec.model_json_schema(by_alias=True)
    defs = schema["$defs"]
    layer = defs.pop("LayerSpec")
    defs["LayerObject"] = layer
    defs["LayerSpec"] = {
        "anyOf": [
            {"type": "string", "pattern": r"^[1-9][0-9]*(C([1-9][0-9]*P)?|F)$"},
            {
                "type": "array",
                "prefixItems": [{"type": "string"}, {"type": "integer", "minimum": 1}],
                "minItems": 2,
                "maxItems": 2,
            },
            {"$ref": "#/$defs/LayerObject"},
        ]
    }
    # Options say None for "not given here"; what applies then is the built-in default.
    for model in ("Options", "LayerObject"):
        for key, value in BUILTIN.model_dump(exclude_none=True).items():
            prop = defs[model]["properties"][key]
            prop["default"] = value
            prop["description"] = f"{prop['description']} Default: {_json(value)}" + (
                "." if model == "Options" else " (the output layer has its own, see 'output')."
            )
    origin = defs.pop("LayerOrigin")
    defs["LayerOriginObject"] = origin
    defs["LayerOrigin"] = {
        "anyOf": [
            {"type": "string", "pattern": NAME_PATTERN},
            {"$ref": "#/$defs/LayerOriginObject"},
        ]
    }
    ref = defs.pop("InputRef")
    defs["InputRefObject"] = ref
    defs["InputRef"] = {"anyOf": [{"type": "string"}, {"$ref": "#/$defs/InputRefObject"}]}
    schema["title"] = "SPDNN network spec"
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"  # prefixItems needs 2020-12
    return schema


def _json(value: object) -> str:
    """A default as a spec author writes it: ``true``, ``0.5``, ``max``."""
    return str(value).lower() if isinstance(value, bool) else str(value)
