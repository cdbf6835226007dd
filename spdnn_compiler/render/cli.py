"""``spdnnc render``: draw the paper's figures for a set of specs (registered by the main CLI).

Late imports: the command imports the pipeline when it runs (~0.1 s with jinja2's templates), so
that registering it keeps ``spdnnc --help`` light.
"""

from __future__ import annotations

from pathlib import Path

import click

from ..clitools import input_channels_option, on_conflict_option, reports_errors
from ..contract import Policy
from ..escape import visible
from .dotsource import KINDS, figures_for
from .graphviz import FORMATS, render_figures


@click.command("render")
@click.argument("specs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Directory for the figures (created if missing).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default="svg",
    show_default=True,
    help="Image format written by Graphviz dot.",
)
@click.option(
    "--only",
    type=click.Choice(KINDS),
    multiple=True,
    help="Draw only these figures (repeatable); default: all.",
)
@click.option("--keep-dot", is_flag=True, help="Also keep the .dot source of every figure.")
@input_channels_option
@on_conflict_option
@reports_errors
def render_command(
    specs: tuple[Path, ...],
    out_dir: Path,
    fmt: str,
    only: tuple[str, ...],
    keep_dot: bool,
    input_channels: int | None,
    on_conflict: Policy,
) -> None:
    """Draw the figures of SPECS: per-network diagrams (Figs 13-20), the parallel graph (Fig 21),
    the contracted graph (Fig 22) and the merged network (Fig 2).

    \b
    Files written: network-<name>.<fmt>, parallel.<fmt>, contracted.<fmt>, model.<fmt>.
    Without Graphviz 'dot' the .dot sources are written and the command exits non-zero.
    """
    from ..pipeline import compile_paths

    figures = figures_for(compile_paths(specs, input_channels, on_conflict).merge, only or None)

    def report(path: Path) -> None:
        click.echo(f"wrote {visible(str(path))}")

    render_figures(figures, out_dir, fmt, keep_dot, on_write=report)


if __name__ == "__main__":  # pragma: no cover - `python -m spdnn_compiler.render.cli`
    render_command()
