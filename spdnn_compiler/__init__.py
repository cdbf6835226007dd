"""spdnn_compiler: merge candidate networks written in the SPDNN paper's labels into one model.

The compiler pipeline is spec -> ir -> contract -> shapes -> emit (and render); none of it imports
torch. The training/evaluation runtime lives in :mod:`spdnn_compiler.runtime`.

    import spdnn_compiler
    merged = spdnn_compiler.compile(["specs/paper/net1.yaml", "specs/paper/net2.yaml"])
    source = merged.model_source(class_name="DepthNet")  # also graph_json(), spec_yaml(),
    graph = merged.to_networkx()                         # summary(), explain()

Importing the package loads nothing else: :func:`compile` imports the compiler when called.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .version import __version__

if TYPE_CHECKING:
    from .api import Merged

__all__ = ["__version__", "compile"]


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
