"""Matplotlib figures as PNG bytes (Agg backend: no display needed)."""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any


def loss_curves(runs: Mapping[str, Sequence[Mapping[str, Any]]], title: str = "") -> bytes:
    """Training (solid) and validation (dashed) loss per epoch for each run, as in the paper.

    A run named "" is labelled just "train" / "validation" (a run folder's own loss.png).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    for i, (name, history) in enumerate(sorted(runs.items())):
        epochs = [row["epoch"] for row in history]
        colour = f"C{i % 10}"
        ax.plot(
            epochs,
            [row["train_loss"] for row in history],
            "-",
            color=colour,
            label=f"{name} train".strip(),
        )
        ax.plot(
            epochs,
            [row["val_loss"] for row in history],
            "--",
            color=colour,
            label=f"{name} validation".strip(),
        )
    ax.set_xlabel("epoch")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("MSE loss")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    out = io.BytesIO()
    fig.savefig(out, format="png", metadata={"Software": None})
    plt.close(fig)
    return out.getvalue()
