"""Command-line wiring only: every command calls into the pipeline modules."""

from __future__ import annotations

import re
from pathlib import Path

import click

from . import __version__
from .clitools import input_channels_option, on_conflict_option, reports_errors
from .contract import Policy
from .errors import Location, OutputError

__all__ = ["main", "reports_errors"]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spdnnc")
def main() -> None:
    """spdnnc: merge candidate networks (SPDNN) and train the merged depth model.

    \b
    spdnnc merge specs/paper/*.yaml -o model.py   merge specs into one PyTorch model
    spdnnc explain specs/paper/*.yaml             print the contracted graph as a table
    spdnnc render specs/paper/*.yaml -o figures/  draw the paper's figures
    spdnnc schema                                 JSON Schema of the spec language
    """


def _paths(specs: tuple[str, ...]) -> list[str]:
    if not specs:
        raise click.UsageError("give at least one spec file, e.g. specs/paper/*.yaml")
    return list(specs)


def _refuse_overwriting_specs(specs: list[str], outputs: list[str | None]) -> None:
    """An output path that names one of the input specs would destroy it."""
    inputs = {Path(p).resolve(): p for p in specs}
    for out in outputs:
        if out and Path(out).resolve() in inputs:
            raise OutputError(
                "refusing to overwrite an input spec with an output",
                Location(out),
                hint="choose another output path, e.g. -o model.py",
            )


def _spec_name(path: str) -> str:
    """Network name for a written-back spec: its file stem, made a valid name."""
    stem = re.sub(r"[^A-Za-z0-9_\-]", "_", Path(path).stem)
    return stem if stem[:1].isalpha() or stem[:1] == "_" else f"merged_{stem}"


def _options_text(class_name: str, input_channels: int | None, on_conflict: str) -> str:
    """The non-default options, for the regenerate line in the emitted header."""
    text = "" if class_name == "SPDNN" else f" --class-name {class_name}"
    text += "" if input_channels is None else f" --input-channels {input_channels}"
    return text + ("" if on_conflict == "error" else f" --on-conflict {on_conflict}")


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
    "--class-name", default="SPDNN", show_default=True, help="Name of the emitted nn.Module class."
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
    class_name: str,
    input_channels: int | None,
    on_conflict: Policy,
) -> None:
    """Merge SPECS (YAML files in the paper's labels) into one PyTorch model.

    The networks are put in parallel between one input and one output, nodes with the same
    (label, distance) are contracted, and the result is written as a self-contained model file
    that imports torch only. A summary compares the merged model with the separate networks.
    """
    from .emit import emit_model
    from .fileio import write_atomic
    from .graphjson import graph_json
    from .pipeline import compile_paths
    from .summary import merge_summary
    from .writeback import spec_yaml

    paths = _paths(specs)
    _refuse_overwriting_specs(paths, [output, graph_path, emit_spec, svg])
    compiled = compile_paths(paths, input_channels, on_conflict)
    graph = compiled.merge.contracted
    source = emit_model(
        graph,
        list(compiled.specs),
        class_name=class_name,
        output_path=output,
        options=_options_text(class_name, input_channels, on_conflict),
        separate_count=compiled.separate_layers,
    )
    written = [write_atomic(output, source)]
    if graph_path:
        written.append(write_atomic(graph_path, graph_json(graph)))
    if emit_spec:
        written.append(write_atomic(emit_spec, spec_yaml(graph, name=_spec_name(emit_spec))))
    click.echo(merge_summary(compiled), nl=False)
    if svg:
        from .render import write_contracted_svg

        write_contracted_svg(compiled.merge, svg)
        written.append(Path(svg))
    click.echo("wrote: " + ", ".join(str(p) for p in written))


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
    import json

    from .spec import json_schema

    click.echo(json.dumps(json_schema(), indent=2))


# Commands of the other subpackages; their modules import heavy libraries (numpy, cv2, torch)
# only inside the commands, so registering them keeps start-up light.
from .render.cli import render_command  # noqa: E402
from .runtime.data.cli import data_group, stereo_command  # noqa: E402

for _command in (render_command, data_group, stereo_command):
    main.add_command(_command)
