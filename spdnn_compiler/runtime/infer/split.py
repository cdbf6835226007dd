"""Concat-free convolutions: a conv over a channel concatenation as a sum of convs, one per input.

``conv(cat([a, b, c], dim=1)) == conv_a(a) + conv_b(b) + conv_c(c)``, where ``conv_a`` holds the
input-channel slice of the weights that meets ``a`` (the bias goes to the first part). The
concatenated tensor is never built, and engines that fuse a conv with a following add (OpenVINO
and ONNX Runtime do) do the sum in the conv's output loop. On the paper model's two full-size
concatenations (64 and 32 channels) this gains about 7-10 % per forward pass in OpenVINO and ONNX
Runtime at one thread; in torch on the CPU nothing in some processes and 35-45 % of a pass in
others (paper-gray, 1-2 threads; :data:`.engines.torch_engine.FEW_IMAGES`).

The pieces' channel counts come from one pass of the traced model over the example input
(:class:`_Channels`), not from ``torch.fx``'s ``ShapeProp``, whose first use imports
``torch.fx.experimental.symbolic_shapes`` and sympy (~0.3 s of a one-photo ``spdnnc predict``).
"""

from __future__ import annotations

import torch
from torch import fx, nn


class SplitConv(nn.Module):
    """A 2-D conv applied to the pieces of a channel concatenation, summed."""

    def __init__(self, conv: nn.Conv2d, widths: list[int]) -> None:
        super().__init__()
        self.parts = nn.ModuleList()
        start = 0
        for i, width in enumerate(widths):
            part = nn.Conv2d(
                width,
                conv.out_channels,
                conv.kernel_size,  # type: ignore[arg-type]
                stride=conv.stride,  # type: ignore[arg-type]
                padding=conv.padding,  # type: ignore[arg-type]
                dilation=conv.dilation,  # type: ignore[arg-type]
                bias=conv.bias is not None and i == 0,
            )
            with torch.no_grad():
                part.weight.copy_(conv.weight[:, start : start + width])
                if part.bias is not None and conv.bias is not None:
                    part.bias.copy_(conv.bias)
            self.parts.append(part)
            start += width

    def forward(self, *pieces: torch.Tensor) -> torch.Tensor:
        total: torch.Tensor = self.parts[0](pieces[0])
        for part, piece in zip(self.parts[1:], pieces[1:], strict=True):
            total = total + part(piece)
        return total


class _Channels(fx.Interpreter):
    """Runs a traced model, keeping each node's output channels (dim 1) in ``meta["channels"]``."""

    def run_node(self, n: fx.Node) -> object:
        result = super().run_node(n)
        if isinstance(result, torch.Tensor) and result.dim() >= 2:
            n.meta["channels"] = int(result.shape[1])
        return result


def _splittable(conv: object, cat: object) -> bool:
    """A plain conv fed only by a channel concatenation of several tensors."""
    if not isinstance(conv, nn.Conv2d) or conv.groups != 1 or conv.padding_mode != "zeros":
        return False
    if not isinstance(cat, fx.Node) or cat.op != "call_function" or cat.target is not torch.cat:
        return False
    pieces = cat.args[0] if cat.args else cat.kwargs.get("tensors")
    dim = cat.args[1] if len(cat.args) > 1 else cat.kwargs.get("dim", 0)
    return (
        len(cat.users) == 1
        and dim in (1, -3)
        and isinstance(pieces, list | tuple)
        and len(pieces) > 1
        and all(isinstance(p, fx.Node) for p in pieces)
    )


def split_concat_convs(model: nn.Module, example: torch.Tensor, min_outputs: int = 1) -> nn.Module:
    """The model with every conv over a channel concatenation split (see the module doc).

    ``example`` (N,C,H,W) fixes the pieces' channel counts. A model that cannot be traced, or
    has no such conv, is returned as it is.
    """
    try:
        traced = fx.symbolic_trace(model)
        with torch.inference_mode():
            _Channels(traced).run(example)
    except Exception:  # untraceable user code: keep the model as it is
        return model
    modules = dict(traced.named_modules())
    changed = 0
    for node in list(traced.graph.nodes):
        if node.op != "call_module" or not node.args:
            continue
        cat = node.args[0]
        conv = modules.get(str(node.target))
        if not _splittable(conv, cat) or conv.out_channels < min_outputs:  # type: ignore[union-attr]
            continue
        pieces = list(cat.args[0] if cat.args else cat.kwargs["tensors"])
        widths = [int(p.meta["channels"]) for p in pieces]
        name = f"split_conv_{changed}"
        traced.add_submodule(name, SplitConv(modules[str(node.target)], widths))
        with traced.graph.inserting_before(node):
            summed = traced.graph.call_module(name, tuple(pieces))
        node.replace_all_uses_with(summed)
        traced.graph.erase_node(node)
        traced.graph.erase_node(cat)
        changed += 1
    if not changed:
        return model
    traced.graph.lint()
    traced.delete_all_unused_submodules()
    traced.recompile()
    return traced


__all__ = ["SplitConv", "split_concat_convs"]
