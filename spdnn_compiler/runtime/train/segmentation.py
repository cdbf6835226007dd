"""The segmentation task: a spec whose output has one linear filter per class, cross-entropy.

The paper fed a segmentation network's predicted labels to its gray+seg experiments; this task
trains such a network on the same data folders. Its samples are the gray+seg ones of the data
layer (the class-id map is the second input channel, id / (NUM_CLASSES - 1)), so the cache,
flips and photometric jitter (gray channel only) serve it unchanged: :func:`split_input`
hands the network the gray channel and turns the second one back into class ids.
Metrics: per-class IoU from a confusion matrix, their mean over the classes present (mIoU),
and pixel accuracy.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..data.classes import CLASSES, NUM_CLASSES


def split_input(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B,2,H,W) gray+seg -> gray (B,1,H,W) and class ids (B,H,W) int64."""
    labels = torch.round(x[:, 1] * (NUM_CLASSES - 1)).long().clamp(0, NUM_CLASSES - 1)
    return x[:, :1], labels


def loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy over pixels. logits (B,K,H,W), labels (B,H,W)."""
    return F.cross_entropy(logits.float(), labels)


def confusion(logits: torch.Tensor, labels: torch.Tensor, k: int = NUM_CLASSES) -> torch.Tensor:
    """(K,K) int64 counts: row = true class, column = predicted class."""
    pred = logits.argmax(1).flatten()
    truth = labels.flatten()
    return torch.bincount(truth * k + pred, minlength=k * k).reshape(k, k)


def iou(matrix: torch.Tensor) -> dict[str, float | None]:
    """Per-class IoU (None for a class absent from truth and prediction), mIoU and accuracy."""
    m = matrix.double()
    hits = m.diag()
    union = m.sum(0) + m.sum(1) - hits
    out: dict[str, float | None] = {}
    present = []
    for cls, name in CLASSES.items():
        if cls >= len(union) or union[cls] == 0:
            out[f"iou_{name}"] = None
            continue
        value = float(hits[cls] / union[cls])
        out[f"iou_{name}"] = value
        present.append(value)
    out["miou"] = sum(present) / len(present) if present else None
    out["pixel_accuracy"] = float(hits.sum() / m.sum().clamp(min=1))
    return out
