"""Figures of a merge (Figs 13-22 and Fig 2) drawn with Graphviz; no torch here.

``dotsource`` builds the DOT text of every figure; ``graphviz`` runs Graphviz ``dot`` on it.
"""

from __future__ import annotations

from .dotsource import KINDS, contracted_dot, figures_for
from .graphviz import ToolError, image_file, render_figures, write_contracted_svg

__all__ = [
    "KINDS",
    "ToolError",
    "contracted_dot",
    "figures_for",
    "image_file",
    "render_figures",
    "write_contracted_svg",
]
