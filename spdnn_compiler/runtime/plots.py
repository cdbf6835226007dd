"""Matplotlib figures as PNG bytes: the one set-up (Agg backend, no display, deterministic bytes)
shared by every chart of the package, and the loss curves of a run (``loss.png``) and a study.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import matplotlib
import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator

matplotlib.use("Agg")  # no display needed (pyplot picks no backend before a figure is made)


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    return plt


def png_bytes(fig: Any) -> bytes:
    """The figure as PNG bytes without a ``Software`` tag (same data, same bytes); closes it."""
    out = io.BytesIO()
    fig.savefig(out, format="png", metadata={"Software": None}, bbox_inches="tight")
    plt.close(fig)
    return out.getvalue()


def legend_outside(ax: Any) -> None:
    """The legend to the right of the axes, so it never covers a curve."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


class LossRow(Protocol):
    """One epoch of a run's history as the loss curves read it (model.records.EpochRow is one)."""

    @property
    def epoch(self) -> int: ...

    @property
    def train_loss(self) -> float | None: ...

    @property
    def val_loss(self) -> float | None: ...


def _nan(value: float | None) -> float:
    """A loss not recorded, as a gap in the curve."""
    return float("nan") if value is None else value


def loss_curves(runs: Mapping[str, Sequence[LossRow]], title: str = "", loss: str = "") -> bytes:
    """Training (solid) and validation (dashed) loss per epoch for each run, as in the paper.

    ``loss`` names the loss on the y axis (e.g. "mse+rel+ssim"); "" labels it just "loss".

    A run named "" is labelled just "train" / "validation" (a run folder's own loss.png).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    for i, (name, history) in enumerate(sorted(runs.items())):
        epochs = [row.epoch for row in history]
        colour = f"C{i % 10}"
        prefix = f"{name} " if name else ""
        train = [_nan(row.train_loss) for row in history]
        ax.plot(epochs, train, "-", color=colour, label=f"{prefix}train")
        val = [_nan(row.val_loss) for row in history]
        ax.plot(epochs, val, "--", color=colour, label=f"{prefix}validation")
    ax.set_xlabel("epoch")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(f"{loss} loss" if loss else "loss")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    legend_outside(ax)
    if title:
        ax.set_title(title)
    return png_bytes(fig)
