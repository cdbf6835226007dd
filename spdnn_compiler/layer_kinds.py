"""The table of layer kinds: what each label letter means, declared once.

A label is ``<size><letter>[<pool>P]``; its letter names a :class:`LayerKind`, and every stage
asks the kind instead of testing the letter: the grammar and its messages (:mod:`.labels`), the
options a layer takes (:mod:`.build`), its shape, parameters and FLOPs (:mod:`.shapes`), the
emitted module (a template under ``templates/layers/``), the figure text (:mod:`.render`), the
options written back (:mod:`.writeback`) and how ``spdnnc inherit`` slices a merged node's
weights by input. A new kind is one entry in :data:`LAYER_KINDS` and one emitter template, as
torch.fx keeps an op's meaning in its call target rather than in branches.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

Shape = tuple[int, ...]
# The options of a layer that works on maps, and of one that works on vectors.
MAP_OPTIONS = frozenset({"filters", "batch_norm", "pool", "unpool"})
VECTOR_OPTIONS = frozenset({"dropout"})


class Layer(Protocol):
    """What a kind reads of a layer (an ``ir.Node``): its resolved label and options."""

    @property
    def size(self) -> int: ...
    @property
    def outputs(self) -> int: ...
    @property
    def batch_norm(self) -> bool: ...
    @property
    def activation(self) -> str: ...
    @property
    def dropout(self) -> float: ...


@dataclass(frozen=True)
class Cost:
    """Parameters and FLOPs (per sample) of a node or a whole graph."""

    params: int = 0
    flops: int = 0

    def __add__(self, other: Cost) -> Cost:
        return Cost(self.params + other.params, self.flops + other.flops)


@dataclass(frozen=True)
class InputSlice:
    """A weight whose ``axis`` runs over a layer's concatenated inputs, for ``spdnnc inherit``:
    each input's share of the merged weight comes from the parts' layers that have that input.

    ``share="parts"``: each part adds its slice divided by the number m of parts covering the
    node (a linear map: the pre-activation is then the mean of the parts'); ``"having"``: the
    slice is the mean over the parts that have that input (a per-channel filter)."""

    tensor: str  # the state-dict key under the node's module, e.g. "0.weight"
    axis: int
    share: Literal["parts", "having"] = "parts"


def plural(count: int, word: str) -> str:
    """``word`` for one, ``words`` otherwise (the count is written by the caller)."""
    return word if count == 1 else f"{word}s"


@dataclass(frozen=True)
class LayerKind:
    """One label letter: its grammar, the data it works on, its costs, code and figure text."""

    letter: str
    noun: str  # in messages: "a conv layer needs 'filters'"
    maps: bool  # works on (C, H, W) maps at a pooling factor; else on flat vectors
    max_size: int  # the largest kernel or unit count a label may give
    template: str  # the emitter template under templates/layers/
    glossary: str  # the labels hint: "3C = 3×3 conv, 3C8P = 3×3 conv on data pooled 8×"
    examples: tuple[str, ...]  # in the unknown-label message
    slices: tuple[InputSlice, ...] = (InputSlice("0.weight", 1),)
    paper: bool = True  # a kind of the SPDNN paper's Appendix A
    box_style: str = "rounded,filled"  # the DOT style of its boxes in figures

    @property
    def options(self) -> frozenset[str]:
        """The spec options this kind takes besides ``activation``."""
        return MAP_OPTIONS if self.maps else VECTOR_OPTIONS

    @property
    def forms(self) -> tuple[str, ...]:
        """The label forms: ``kC`` and ``kCpP`` for a map layer, ``nF`` for a vector one."""
        if self.maps:
            return (f"k{self.letter}", f"k{self.letter}pP")
        return (f"n{self.letter}",)

    @property
    def pattern(self) -> str:
        """The letter and what may follow it, as a regular expression (JSON Schema)."""
        return f"{self.letter}([1-9][0-9]*P)?" if self.maps else self.letter

    def cost(self, node: Layer, in_shape: Shape) -> Cost:
        """Parameters and FLOPs of a layer given the shape it takes (multiply-add = 2): a k×k
        conv's; a kind with another rule overrides it."""
        k2cin = node.size * node.size * in_shape[0]
        extra = 2 * node.outputs if node.batch_norm else node.outputs  # BN affine, or conv bias
        _, h, w = in_shape
        return Cost(k2cin * node.outputs + extra, 2 * k2cin * node.outputs * h * w)

    def figure_lines(self, node: Layer) -> list[str]:
        """The lines describing a layer in figures: what it is, its width, its options."""
        return [
            f"{node.size}×{node.size} {self.noun}",
            f"{node.outputs} {plural(node.outputs, 'filter')}",
            ", ".join((["BN"] if node.batch_norm else []) + [node.activation]),
        ]


CONV = LayerKind(
    letter="C",
    noun="conv",
    maps=True,
    max_size=255,
    template="conv.j2",
    glossary="3C = 3×3 conv, 3C8P = 3×3 conv on data pooled 8×",
    examples=("3C", "3C2P"),
)


@dataclass(frozen=True)
class Dense(LayerKind):
    """``nF``: a fully connected layer of n units (weights and biases), activation, dropout."""

    def cost(self, node: Layer, in_shape: Shape) -> Cost:
        """C_in·n weights and n biases; 2·C_in·n FLOPs."""
        units = in_shape[0] * node.outputs
        return Cost(units + node.outputs, 2 * units)

    def figure_lines(self, node: Layer) -> list[str]:
        """``dense``, its units, its activation and dropout."""
        extras = [node.activation] + ([f"dropout {node.dropout:g}"] if node.dropout else [])
        return ["dense", f"{node.outputs} {plural(node.outputs, 'unit')}", ", ".join(extras)]


DENSE = Dense(
    letter="F",
    noun="fully connected",
    maps=False,
    max_size=10**8,
    template="dense.j2",
    glossary="30F",
    examples=("30F",),
)


@dataclass(frozen=True)
class Separable(LayerKind):
    """``kD``: a depthwise k×k conv (one filter per input channel, no bias), then a pointwise
    1×1 conv to the filters (bias unless batch norm follows), batch norm, activation."""

    def cost(self, node: Layer, in_shape: Shape) -> Cost:
        """k²·C_in depthwise weights plus C_in·C_out pointwise ones, and the BN affine or bias;
        FLOPs 2·(k²·C_in + C_in·C_out) per pixel."""
        cin, h, w = in_shape
        depthwise, pointwise = node.size * node.size * cin, cin * node.outputs
        extra = 2 * node.outputs if node.batch_norm else node.outputs
        return Cost(depthwise + pointwise + extra, 2 * (depthwise + pointwise) * h * w)


SEPARABLE = Separable(
    letter="D",
    noun="depthwise-separable conv",
    maps=True,
    max_size=255,
    template="separable.j2",
    glossary="3D = 3×3 depthwise-separable conv (depthwise 3×3, then pointwise 1×1)",
    examples=("3D",),
    # The depthwise filters run over the input channels (axis 0), the pointwise weights mix them.
    slices=(InputSlice("0.weight", 0, "having"), InputSlice("1.weight", 1)),
    paper=False,
    box_style="rounded,filled,dashed",
)
# The paper's kinds first (their order is the order of the messages), then the others.
LAYER_KINDS: dict[str, LayerKind] = {kind.letter: kind for kind in (CONV, DENSE, SEPARABLE)}


def kind_of(letter: str) -> LayerKind:
    """The kind a label letter names (``KeyError`` for a letter that names none)."""
    return LAYER_KINDS[letter]


def either(words: list[str]) -> str:
    """``a``, ``a or b``, ``a, b or c``."""
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def grammar_text() -> str:
    """The unknown-label message's list: ``kC, kCpP or nF, such as 3C, 3C2P or 30F``."""
    kinds = list(LAYER_KINDS.values())
    forms = [form for kind in kinds for form in kind.forms]
    examples = [example for kind in kinds for example in kind.examples]
    return f"{either(forms)}, such as {either(examples)}"


def glossary_text() -> str:
    """The labels hint: the paper's labels, then the kinds beyond the paper."""
    paper = [k.glossary for k in LAYER_KINDS.values() if k.paper]
    more = [k.glossary for k in LAYER_KINDS.values() if not k.paper]
    return (
        "labels are the paper's: "
        + ", ".join(paper)
        + ("; also " + ", ".join(more) if more else "")
    )


def having(option: str) -> str:
    """The letters of the kinds that take ``option``: ``C`` or ``C and D``."""
    letters = [k.letter for k in LAYER_KINDS.values() if option in k.options]
    return " and ".join(letters) if len(letters) <= 2 else ", ".join(letters)
