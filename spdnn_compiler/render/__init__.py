"""Figures of a merge (Figs 13-22 and Fig 2) drawn with Graphviz; no torch here."""

from __future__ import annotations

from .dot import KINDS, figures_for
from .run import ToolError, render_figures, write_contracted_svg

__all__ = ["KINDS", "ToolError", "figures_for", "render_figures", "write_contracted_svg"]
