"""Inference rewrites of a trained model: batch norm folded into convs, tap sums, channels-last."""

from __future__ import annotations

import copy

import torch
from torch import fx, nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval


def _pair(conv: object, bn: object) -> tuple[nn.Conv2d, nn.BatchNorm2d] | None:
    """The pair when it is a 2-D conv followed by a batch norm with running stats over its output
    channels, else None."""
    if (
        isinstance(conv, nn.Conv2d)
        and isinstance(bn, nn.BatchNorm2d)
        and bn.track_running_stats
        and bn.running_mean is not None
        and bn.num_features == conv.out_channels
    ):
        return conv, bn
    return None


def _fold_sequentials(model: nn.Module) -> int:
    """Fold every (conv, bn) pair that sits next to each other in an ``nn.Sequential``."""
    folded = 0
    for module in model.modules():
        if not isinstance(module, nn.Sequential):
            continue
        names = list(module._modules)
        for first, second in zip(names, names[1:], strict=False):
            pair = _pair(module._modules[first], module._modules[second])
            if pair is not None:
                module._modules[first] = fuse_conv_bn_eval(*pair)
                module._modules[second] = nn.Identity()
                folded += 1
    return folded


def _fold_traced(model: nn.Module) -> nn.Module:
    """Fold conv -> bn pairs anywhere in the traced graph (a conv used only by its bn)."""
    try:
        traced = fx.symbolic_trace(model)
    except Exception:  # untraceable user code: keep the model as it is
        return model
    modules = dict(traced.named_modules())
    changed = False
    for node in list(traced.graph.nodes):
        if node.op != "call_module" or not isinstance(modules.get(node.target), nn.BatchNorm2d):
            continue
        source = node.args[0] if node.args else None
        if not isinstance(source, fx.Node) or source.op != "call_module" or len(source.users) > 1:
            continue
        pair = _pair(modules.get(str(source.target)), modules[node.target])
        if pair is None:
            continue
        _replace(traced, str(source.target), fuse_conv_bn_eval(*pair))
        node.replace_all_uses_with(source)
        traced.graph.erase_node(node)
        changed = True
    if not changed:
        return model
    traced.graph.lint()
    traced.delete_all_unused_submodules()
    traced.recompile()
    return traced


def _replace(root: nn.Module, target: str, new: nn.Module) -> None:
    """Put ``new`` at the dotted submodule path ``target``."""
    *parents, name = target.split(".")
    owner = root
    for part in parents:
        owner = getattr(owner, part)
    setattr(owner, name, new)


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """An eval-mode copy of ``model`` with every foldable batch norm merged into its conv.

    The conv gets the bias ``beta - gamma * mean / sqrt(var + eps)`` and weights scaled by
    ``gamma / sqrt(var + eps)``; the batch norm becomes ``nn.Identity`` (in ``nn.Sequential``
    blocks, as the emitted models have them) or disappears from the traced graph.
    """
    folded = copy.deepcopy(model).eval()
    _fold_sequentials(folded)
    if any(isinstance(m, nn.BatchNorm2d) for m in folded.modules()):
        folded = _fold_traced(folded)
    for p in folded.parameters():
        p.requires_grad_(False)
    return folded


class TapSumConv(nn.Module):
    """A k×k conv with few outputs, as a 1×1 conv to one map per (output, tap) and a shifted sum.

    Same result as the conv (to float rounding); much faster for 1 or 2 output channels, which
    the usual conv kernels, made for 16 or more, run at a few percent of the machine's rate.
    """

    def __init__(self, conv: nn.Conv2d) -> None:
        super().__init__()
        cout, cin, kh, kw = conv.weight.shape
        self.kernel = (kh, kw)
        self.outputs = cout
        self.pad = (kw // 2, kw // 2, kh // 2, kh // 2)  # 'same' padding (see _tap_summable)
        self.taps = nn.Conv2d(cin, cout * kh * kw, 1, bias=False)
        with torch.no_grad():  # row (o, dy, dx) of the 1×1 conv is conv.weight[o, :, dy, dx]
            self.taps.weight.copy_(conv.weight.permute(0, 2, 3, 1).reshape(-1, cin, 1, 1))
        self.bias = None if conv.bias is None else nn.Parameter(conv.bias.detach().clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[2], x.shape[3]
        kh, kw = self.kernel
        y = F.pad(self.taps(x).contiguous(), self.pad)  # plain layout: the slices are cheap
        maps = []
        for o in range(self.outputs):
            parts = [
                y[:, t : t + 1, dy : dy + h, dx : dx + w]
                for t, (dy, dx) in enumerate(
                    ((dy, dx) for dy in range(kh) for dx in range(kw)), start=o * kh * kw
                )
            ]
            total = parts[0]
            for part in parts[1:]:
                total = total + part
            maps.append(total)
        out = maps[0] if len(maps) == 1 else torch.cat(maps, 1)
        if self.bias is not None:
            out = out + self.bias.view(1, -1, 1, 1)
        return out


def _tap_summable(conv: nn.Conv2d, max_outputs: int) -> bool:
    """A stride-1, ungrouped, zero-padded 'same' conv with few outputs and a kernel over 1×1."""
    kh, kw = conv.kernel_size
    return (
        type(conv) is nn.Conv2d
        and conv.out_channels <= max_outputs
        and (kh, kw) != (1, 1)
        and conv.stride == (1, 1)
        and conv.dilation == (1, 1)
        and conv.groups == 1
        and conv.padding_mode == "zeros"
        and conv.padding == (kh // 2, kw // 2)
        and kh % 2 == 1
        and kw % 2 == 1
    )


def tap_sum_small_convs(model: nn.Module, max_outputs: int = 2) -> nn.Module:
    """Replace (in place) every conv with at most ``max_outputs`` channels by a TapSumConv."""
    for module in list(model.modules()):
        for name, child in list(module._modules.items()):
            if isinstance(child, nn.Conv2d) and _tap_summable(child, max_outputs):
                module._modules[name] = TapSumConv(child)
    return model


def channels_last(model: nn.Module) -> nn.Module:
    """The model with its 4-D weights in channels-last memory format (in place, returned)."""
    return model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]


def inference_model(model: nn.Module) -> nn.Module:
    """The model as the "folded" backend runs it: a copy with batch norm folded, convs with 1-2
    outputs as tap sums, in channels-last."""
    return channels_last(tap_sum_small_convs(fold_batchnorm(model)))


def batchnorm_count(model: nn.Module) -> int:
    """How many 2-D batch norms a model still has."""
    return sum(isinstance(m, nn.BatchNorm2d) for m in model.modules())
