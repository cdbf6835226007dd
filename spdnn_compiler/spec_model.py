"""Stage 1: the spec language. Pydantic models of a network spec's YAML, and its JSON Schema.

Reading a spec file (bounded, located errors in a spec author's words) is :mod:`.spec`, which
re-exports these names.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    field_validator,
    model_validator,
)

from .labels import Label, parse_label
from .layer_kinds import LAYER_KINDS, grammar_text

Activation = Literal["relu", "sigmoid", "tanh", "linear"]
PoolMode = Literal["max", "avg"]
UnpoolMode = Literal["repeat", "bilinear"]
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_\-]*$"  # ASCII; a letter or '_' first
NAME_RULE = (
    "ASCII letters, digits, '_' or '-', starting with a letter or '_', at most 100 characters"
)
Identifier = Annotated[str, Field(pattern=NAME_PATTERN, max_length=100)]
LABEL_PATTERN = "^[1-9][0-9]*(" + "|".join(k.pattern for k in LAYER_KINDS.values()) + ")$"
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

    label: str = Field(description=f"The layer's label: {grammar_text()}.")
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


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a spec, accepting the short layer forms (``3C2P``, ``[3C2P, 4]``)."""
    schema = NetworkSpec.model_json_schema(by_alias=True)
    defs = schema["$defs"]
    layer = defs.pop("LayerSpec")
    defs["LayerObject"] = layer
    defs["LayerSpec"] = {
        "anyOf": [
            {"type": "string", "pattern": LABEL_PATTERN},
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
