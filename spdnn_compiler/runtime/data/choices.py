"""The data floor's value lists that command lines offer, declared once and light to import (no
numpy), so loading the CLI stays light: the compiler's commands import neither torch nor numpy."""

from __future__ import annotations

from typing import Literal

Split = Literal["train", "val", "test"]  # a data folder's splits
SPLITS: tuple[Split, ...] = ("train", "val", "test")
# The class-id maps a gray+seg model is fed: the renderer's, or a segmenter's predicted ones.
Labels = Literal["exact", "predicted"]
RANGES = ("fixed", "auto")  # a depth colour map's range: 0-80 m, or each image's own
