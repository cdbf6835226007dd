"""Warm-start the merged model from its parts' trained checkpoints (``spdnnc inherit``).

Each part is one network of the merge, trained alone. A merged node keyed (label, distance) is
the contraction of the parts' layers with that key, so it inherits from them:

- a node shared by m parts takes the mean of their layers: weights, biases, batch-norm
  parameters and running statistics;
- a node that concatenates several inputs splits its weights by input (channel slices of a
  conv, feature slices of a dense layer, in letter order). A part whose layer has that input
  contributes its slice divided by m, so the node's pre-activation is the mean of the parts'
  pre-activations (an input no part had keeps zero weights there). Which weights are sliced,
  along which axis, is the layer kind's ``slices`` (``layer_kinds``): a depthwise-separable
  conv's depthwise filters of an input are the mean of those of the parts having that input
  (exact where one part has it), its pointwise weights are sliced as a conv's;
- a node no given part covers keeps its random initialisation, and the command says which.

Every tensor of a part is checked (shape and dtype) against the part's own model before use,
and every inherited tensor against the merged model's before the init file is written: a
mismatch is an error naming the part and the tensor, and nothing is written.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from ...emit import attr_name
from ...errors import Location, ModelError, OutputError
from ...ir import Graph, Node
from ...layer_kinds import InputSlice
from ...shapes import edge_output_shape
from ..model import checkpoint
from ..model.build import instantiate
from ..model.initfile import InitFile
from ..model.load import plan_from_checkpoint
from ..model.plan import plan_from_specs
from ..model.shipped import checkpoint_path

Key = tuple[str, int | str]


@dataclass
class Inheritance:
    """The merged model's starting weights and what each node got them from."""

    state: dict[str, torch.Tensor]
    spec_yaml: str
    source_sha256: str
    sources: dict[str, list[str]] = field(default_factory=dict)  # node -> parts
    random: list[str] = field(default_factory=list)  # nodes no part covers
    inputs: list[str] = field(default_factory=list)  # the spec files read (never overwritten)

    def payload(self, parts: Mapping[str, str]) -> dict[str, Any]:
        """The ``init.pt`` content (data only, like a checkpoint)."""
        init = InitFile(
            self.state, self.spec_yaml, self.source_sha256, dict(parts), self.sources, self.random
        )
        return init.to_payload()


@dataclass(frozen=True)
class _Part:
    name: str
    graph: Graph  # the part's own contracted graph (its module names)
    state: dict[str, torch.Tensor]
    where: str


def _slices(graph: Graph, node: Node) -> list[tuple[Key, int, int]]:
    """(source key, start, stop) of each input's share of a node's input channels/features."""
    out, start = [], 0
    for edge in graph.inputs_of(node.id):
        shape = edge_output_shape(graph, edge)
        out.append((graph.node(edge.source).key, start, start + shape[0]))  # channels or features
        start += shape[0]
    return out


def _load_part(name: str, path: str) -> _Part:
    """A part's checkpoint, its graph and weights (each checked against the part's own model)."""
    ckpt = checkpoint.load(path)
    plan = plan_from_checkpoint(ckpt, path, None)
    assert plan.graph is not None
    expected = instantiate(plan).state_dict()
    for key, want in expected.items():
        if key not in ckpt.model:
            continue  # reported by _tensor if the merge needs it
        _check_fits(ckpt.model[key], want, f"network '{name}': the checkpoint's {key[:80]}", path)
    return _Part(name, plan.graph, ckpt.model, path)


def _check_fits(tensor: torch.Tensor, want: torch.Tensor, what: str, where: str) -> None:
    """Refuse a tensor whose shape or dtype differs from the model's ``want``."""
    if tensor.shape != want.shape or tensor.dtype != want.dtype:
        raise ModelError(
            f"{what} is {tuple(tensor.shape)} {tensor.dtype}, the model's "
            f"{tuple(want.shape)} {want.dtype}",
            Location(where),
            hint="the part must be a checkpoint of spdnnc train for that network's spec",
        )


def _tensor(part: _Part, key: str) -> torch.Tensor:
    if key not in part.state:
        raise ModelError(
            f"the checkpoint of '{part.name}' has no weight {key}",
            Location(part.where),
            hint="pass the checkpoint of that network alone",
        )
    return part.state[key]


def _merge_weight(
    merged: torch.Tensor,
    node: Node,
    graph: Graph,
    covering: list[tuple[_Part, Node]],
    cut: InputSlice,
) -> torch.Tensor:
    """A weight whose axis ``cut.axis`` runs over the node's inputs, from the parts' weights
    slice by input (shared as the layer kind's table entry says: ``InputSlice``)."""
    out = torch.zeros_like(merged)
    having = Counter(key for part, pnode in covering for key, _, _ in _slices(part.graph, pnode))
    targets = {key: (a, b) for key, a, b in _slices(graph, node)}
    into = out.movedim(cut.axis, 0)  # a view: writing it writes out
    for part, pnode in covering:
        weight = _tensor(part, f"{attr_name(pnode)}.{cut.tensor}")
        if weight.movedim(cut.axis, 0).shape[1:] != into.shape[1:]:
            raise ModelError(
                f"network '{part.name}', layer {pnode.label} at distance {pnode.distance}: weight "
                f"of shape {tuple(weight.shape)} does not fit the merged {tuple(merged.shape)}",
                Location(part.where),
                hint="the part must be trained from the same spec",
            )
        for key, a, b in _slices(part.graph, pnode):
            if key not in targets:
                raise ModelError(
                    f"network '{part.name}': layer {pnode.label} at distance "
                    f"{pnode.distance} has an input the merged node lacks",
                    Location(part.where),
                )
            ta, tb = targets[key]
            if tb - ta != b - a:
                raise ModelError(
                    f"network '{part.name}': layer {pnode.label} at distance "
                    f"{pnode.distance} gets {b - a} inputs from one source, the "
                    f"merged node {tb - ta}",
                    Location(part.where),
                )
            share = len(covering) if cut.share == "parts" else having[key]
            into[ta:tb] += weight.movedim(cut.axis, 0)[a:b] / share
    return out


def inherit(
    merged_specs: list[str], parts: Mapping[str, str], input_channels: int | None = None
) -> Inheritance:
    """Starting weights for the model of ``merged_specs`` from the parts' checkpoints."""
    plan = plan_from_specs(merged_specs, input_channels)
    model = instantiate(plan)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    assert plan.spec_yaml is not None and plan.graph is not None
    graph = original = plan.graph  # the written-back spec keeps every node's networks
    names = list(original.node("input").networks)
    loaded = []
    for name, path in parts.items():
        if name not in names:
            raise ModelError(
                f"'{name}' is not one of the merged networks ({', '.join(names)})",
                Location(path),
                hint="name each checkpoint NAME=CKPT after its spec",
            )
        loaded.append(_load_part(name, checkpoint_path(path)))  # a shipped name works too
    result = Inheritance(state, plan.spec_yaml, plan.source_sha256, inputs=list(merged_specs))
    for node in graph.nodes:
        if node.role == "input":
            continue
        networks = original.node(node.id).networks
        covering = []
        for part in loaded:
            if part.name not in networks:
                continue
            pnode = next((n for n in part.graph.nodes if n.key == node.key), None)
            if pnode is None:
                raise ModelError(
                    f"network '{part.name}' has no layer {node.label} at distance {node.distance}",
                    Location(part.where),
                    hint="the checkpoint is of another network",
                )
            covering.append((part, pnode))
        attr = attr_name(node)
        if not covering:
            result.random.append(node.name)
            continue
        result.sources[node.name] = [p.name for p, _ in covering]
        cuts = node.layer_kind.slices
        for cut in cuts:
            key = f"{attr}.{cut.tensor}"
            state[key] = _merge_weight(state[key], node, graph, covering, cut)
        keys = [k.removeprefix(f"{attr}.") for k in state if k.startswith(f"{attr}.")]
        for key in keys:
            if key in {cut.tensor for cut in cuts}:
                continue
            values = [_tensor(p, f"{attr_name(pn)}.{key}") for p, pn in covering]
            stacked = torch.stack([v.double() for v in values])
            mean = stacked.max(0).values if key.endswith("num_batches_tracked") else stacked.mean(0)
            state[f"{attr}.{key}"] = mean.to(state[f"{attr}.{key}"].dtype)
    _check_merged(state, model.state_dict(), parts)
    return result


def _check_merged(
    state: Mapping[str, torch.Tensor], model: Mapping[str, torch.Tensor], parts: Mapping[str, str]
) -> None:
    """Every inherited tensor against the merged model's parameter or buffer, before writing."""
    where = ", ".join(parts.values())
    if state.keys() != model.keys():
        odd = sorted(set(state) ^ set(model))[:3]
        what = f"the inherited weights do not match the merged model ({odd})"
        raise ModelError(what, Location(where))
    for key, tensor in state.items():
        _check_fits(tensor, model[key], f"the inherited {key[:80]}", where)
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            what = f"the inherited {key[:80]} holds NaN or infinite values"
            raise ModelError(what, Location(where))


def write_init(result: Inheritance, parts: Mapping[str, str], output: str) -> Path:
    """Write ``init.pt`` atomically; an output that is one of the inputs (a part's checkpoint,
    a spec) is refused, not replaced."""
    path = Path(output)
    for given in [*map(checkpoint_path, parts.values()), *result.inputs]:
        if _same_file(path, Path(given)):
            raise OutputError(
                "refusing to overwrite an input (a part's checkpoint or a spec) with the init file",
                Location(output),
                hint="choose another output path, e.g. -o init.pt",
            )
    checkpoint.save(path, result.payload(parts))
    return path


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (through links; False when either does not exist)."""
    try:
        return a.samefile(b)
    except OSError:
        return False


__all__ = ["Inheritance", "inherit", "write_init"]
