"""Command-line wiring only: every command calls into the pipeline modules and writes files.

Late imports: each command imports the compiler modules it runs (the pipeline, jinja2's templates,
the summary: ~0.1 s): ``spdnnc --help`` and the runtime's commands do not pay for them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from . import limits
from .clitools import input_channels_option, on_conflict_option, reports_errors
from .contract import Policy
from .errors import Location, OutputError, SpdnnError, ToolError
from .escape import visible
from .fileio import write_all
from .render import contracted_dot, image_file
from .render.graphviz import DOT_MISSING
from .version import __version__

__all__ = ["main", "reports_errors"]


def _max_params(ctx: click.Context, param: click.Parameter, value: str | None) -> None:
    """``--max-params N``: the parameter ceiling for every command (and its subprocesses)."""
    if value is None:
        return
    before = os.environ.get(limits.ENV)
    os.environ[limits.ENV] = value
    try:
        limits.param_limit()
    except SpdnnError as exc:
        if before is None:
            del os.environ[limits.ENV]
        else:
            os.environ[limits.ENV] = before
        raise click.BadParameter(exc.message) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spdnnc")
@click.option(
    "--max-params",
    metavar="N",
    callback=_max_params,
    expose_value=False,
    is_eager=True,
    help="Largest parameter count a spec may have (default: what this machine's memory holds "
    "as float32, at most 1e11); also skips the memory estimate for a checkpoint's model.",
)
def main() -> None:
    """spdnnc: merge candidate networks (SPDNN) and train the merged depth model.

    \b
    spdnnc merge specs/paper/*.yaml -o model.py   merge specs into one PyTorch model
    spdnnc explain specs/paper/*.yaml             print the contracted graph as a table
    spdnnc render specs/paper/*.yaml -o figures/  draw the paper's figures
    spdnnc schema                                 JSON Schema of the spec language
    spdnnc data synth --out data/synth --count N  make a synthetic stereo data set
    spdnnc train model.py --data DIR --out RUN    train (then eval, predict, export, bench)
    spdnnc experiment run STUDY.yaml --data DIR --out OUT; spdnnc report OUT -o report.html
    """


def _paths(specs: tuple[str, ...]) -> list[str]:
    if not specs:
        raise click.UsageError("give at least one spec file, e.g. specs/paper/*.yaml")
    return list(specs)


def _resolved(path: str) -> Path:
    """The path with links followed; a link loop is the user's error, not a traceback."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError):  # RuntimeError: a symlink loop (Python 3.11)
        raise OutputError(
            "the path is a symbolic link loop", Location(path), hint="give a real file's path"
        ) from None


def _refuse_overwriting_specs(specs: list[str], outputs: list[str | None]) -> None:
    """An output path that names one of the input specs (or another output) would destroy it."""
    inputs = {_resolved(p): p for p in specs}
    seen: set[Path] = set()
    for out in outputs:
        if not out:
            continue
        where = _resolved(out)
        if where in inputs:
            raise OutputError(
                "refusing to overwrite an input spec with an output",
                Location(out),
                hint="choose another output path, e.g. -o model.py",
            )
        if where in seen:
            raise OutputError(
                "two outputs are given the same path",
                Location(out),
                hint="give -o, --graph, --emit-spec, --svg and --graphml different paths",
            )
        seen.add(where)


def _class_name(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """``--class-name`` must be a Python identifier that the emitted file does not use."""
    from .emit import class_name_problem

    problem = class_name_problem(value)
    if problem:
        raise click.BadParameter(f"'{value}' {problem}; use e.g. --class-name DepthNet")
    return value


@main.command("merge")
@click.argument("specs", nargs=-1, type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Model source file to write (e.g. model.py).",
)
@click.option(
    "--graph",
    "graph_path",
    type=click.Path(dir_okay=False),
    help="Also write the contracted graph as JSON.",
)
@click.option(
    "--emit-spec",
    type=click.Path(dir_okay=False),
    help="Also write the contracted graph back as one DAG spec (YAML).",
)
@click.option(
    "--svg",
    type=click.Path(dir_okay=False),
    help="Also draw the contracted graph (needs Graphviz 'dot').",
)
@click.option(
    "--graphml",
    type=click.Path(dir_okay=False),
    help="Also write the contracted graph as GraphML (Gephi, yEd, Cytoscape; needs networkx).",
)
@click.option(
    "--class-name",
    default="SPDNN",
    show_default=True,
    callback=_class_name,
    help="Name of the emitted nn.Module class.",
)
@input_channels_option
@on_conflict_option
@reports_errors
def merge_command(
    specs: tuple[str, ...],
    output: str,
    graph_path: str | None,
    emit_spec: str | None,
    svg: str | None,
    graphml: str | None,
    class_name: str,
    input_channels: int | None,
    on_conflict: Policy,
) -> None:
    """Merge SPECS (YAML files in the paper's labels) into one PyTorch model.

    The networks are put in parallel between one input and one output, nodes with the same
    (label, distance) are contracted, and the result is written as a self-contained model file
    that imports torch only. A summary compares the merged model with the separate networks.
    """
    from .pipeline import compile_paths, merge_outputs, options_text, spec_name_for
    from .summary import merge_summary

    paths = _paths(specs)
    _refuse_overwriting_specs(paths, [output, graph_path, emit_spec, svg, graphml])
    compiled = compile_paths(paths, input_channels, on_conflict)
    made = merge_outputs(
        compiled,
        model_path=output,
        class_name=class_name,
        options=options_text(class_name, input_channels, on_conflict),
        spec_name=spec_name_for(emit_spec) if emit_spec else "merged",
        figure=contracted_dot if svg else None,
    )
    files: dict[str, str | bytes] = {output: made.model}
    if graph_path:
        files[graph_path] = made.graph_json
    if emit_spec:
        files[emit_spec] = made.spec_yaml
    if graphml:  # made before anything is written: without networkx, nothing is
        from .api import Merged

        files[graphml] = Merged(compiled, input_channels, on_conflict).graphml()
    image = image_file(svg, made.dot) if svg and made.dot is not None else None
    if image is not None:
        files[str(image.path)] = image.data
    written = write_all(files)
    click.echo(merge_summary(compiled), nl=False)
    click.echo("wrote: " + ", ".join(visible(str(p)) for p in written))
    if image is not None and not image.drawn:
        raise ToolError(DOT_MISSING)


@main.command("explain")
@click.argument("specs", nargs=-1, type=click.Path(dir_okay=False))
@input_channels_option
@on_conflict_option
@reports_errors
def explain_command(
    specs: tuple[str, ...], input_channels: int | None, on_conflict: Policy
) -> None:
    """Print the contracted graph of SPECS as a letter table.

    One row per contracted node: letter, label, distance, the networks that share it, its inputs
    (with the pooling op on each edge), output shape, parameters and FLOPs per sample.
    """
    from .pipeline import compile_paths
    from .summary import explain, merge_summary

    compiled = compile_paths(_paths(specs), input_channels, on_conflict)
    click.echo(explain(compiled), nl=False)
    click.echo()
    click.echo(merge_summary(compiled), nl=False)


@main.command("schema")
@reports_errors
def schema_command() -> None:
    """Print the JSON Schema of a network spec (for editors that validate YAML)."""
    from .spec import json_schema

    click.echo(json.dumps(json_schema(), indent=2))


# Commands of the other subpackages; their modules import heavy libraries (numpy, cv2, torch)
# only inside the commands, so registering them keeps start-up light.
from .render.cli import render_command  # noqa: E402
from .runtime.cli import runtime_commands  # noqa: E402
from .runtime.data.cli import data_group, stereo_command  # noqa: E402

for _command in (render_command, data_group, stereo_command, *runtime_commands()):
    main.add_command(_command)
