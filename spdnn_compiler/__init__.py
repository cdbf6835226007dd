"""spdnn_compiler: merge candidate networks written in the SPDNN paper's labels into one model.

The compiler pipeline is spec -> ir -> contract -> shapes -> emit (and render); none of it imports
torch. The training/evaluation runtime lives in :mod:`spdnn_compiler.runtime`.

    import spdnn_compiler
    merged = spdnn_compiler.compile(["specs/paper/net1.yaml", "specs/paper/net2.yaml"])
    source = merged.model_source(class_name="DepthNet")  # also graph_json(), spec_yaml(),
    graph = merged.to_networkx()                         # summary(), explain()

A trained depth model, as ``timm.create_model(name, pretrained=True)`` gives a classifier (the
runtime: ``pip install "spdnn_compiler[runtime]"``):

    model = spdnn_compiler.load("paper-gray")             # nn.Module, eval mode, .input_spec
    depth = spdnn_compiler.predict(model, "photo.jpg")    # (H, W) float32 metres

Late imports: importing the package loads nothing else: :func:`compile` imports the compiler
when called, and :func:`load` / :func:`predict` the runtime (torch: ~4.6 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .version import __version__

if TYPE_CHECKING:
    import numpy as np
    from torch import nn

    from .api import Merged

__all__ = ["__version__", "compile", "load", "predict"]


def compile(  # the package's verb, as in re.compile
    paths: str | Path | Sequence[str | Path],
    input_channels: int | None = None,
    on_conflict: str = "error",
) -> Merged:
    """Load spec files (in order) and merge them; see :class:`spdnn_compiler.api.Merged`.

    ``on_conflict`` is ``"error"`` or ``"first"`` (keep the first spec's options where
    contracted layers disagree). An invalid spec raises :class:`spdnn_compiler.errors.SpecError`
    with its location and a hint.
    """
    from .api import merge_files

    return merge_files(paths, input_channels, on_conflict)


def load(model: str | Path) -> nn.Module:
    """A shipped model by name (``spdnnc weights`` lists them) or a checkpoint path as an
    ``nn.Module`` in eval mode; ``model.input_spec`` says what it takes
    (:func:`spdnn_compiler.runtime.infer.hub.load`)."""
    from .runtime.infer import hub

    return hub.load(model)


def predict(model: nn.Module, image: object, seg: object = None, **options: str) -> np.ndarray:
    """Depth in metres, (H,W) float32 at the image's size, for a path, a PIL image or an array
    (:func:`spdnn_compiler.runtime.infer.hub.predict`)."""
    from .runtime.infer import hub

    return hub.predict(model, image, seg, **options)
