"""Commands of the inference wing that time or export a model: ``spdnnc export|bench`` (wiring
only; torch is imported inside each command, so loading the CLI stays light)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ...clitools import reports_errors
from ...errors import printable
from ..options import (
    device_option,
    echo,
    json_option,
    model_file_option,
    parse_batches,
    parse_size,
    threads_option,
)
from .engines import CHOICES, ENGINES
from .options import Clock, choice, parse_precisions

ALL = "all"  # spdnnc bench --engine all: every registered engine


@click.command("export")
@click.argument("checkpoint", type=click.Path())  # or a shipped name
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="ONNX file to write (dynamic batch axis).",
)
@model_file_option
@device_option
@reports_errors
def export_command(checkpoint: str, output: str, model_file: str | None, device: str) -> None:
    """Export a trained CHECKPOINT (or spec files / a model.py) to ONNX.

    The file is written only after ONNX Runtime agrees with torch (run on --device) to 1e-4 on
    a random batch.
    """
    from ...fileio import refuse_aliases
    from ..model.device import pick_device
    from ..model.load import load_for_inference
    from .export import export_onnx

    where = pick_device(device)
    refuse_aliases(output, [checkpoint, *([model_file] if model_file else [])], "ONNX file")
    loaded = load_for_inference([checkpoint], model_file)
    diff = export_onnx(loaded.model, Path(output), loaded.channels, loaded.size, where)
    click.echo(
        f"wrote: {output} (input N x {loaded.channels} x {loaded.size[0]} x "
        f"{loaded.size[1]}, dynamic N); ONNX Runtime agrees with torch ({where}) to {diff:.2e}"
    )


# What spdnnc bench times for each --engine (the registry's), and for "all" every backend.
ENGINE_BACKENDS = {name: kind.backends for name, kind in ENGINES.items()}
ENGINE_BACKENDS[ALL] = tuple(b for kind in reversed(ENGINES.values()) for b in kind.backends)


@click.command("bench")
@click.argument("model", nargs=-1, required=True)
@click.option("--size", callback=parse_size, help="Input HxW (default: the model's, e.g. 80x264).")
@click.option(
    "--batch",
    "batches",
    default="1,8",
    show_default=True,
    callback=parse_batches,
    help="Batch sizes, comma-separated.",
)
@threads_option
@click.option(
    "--engine",
    "engine_names",
    multiple=True,
    type=click.Choice([ALL, *CHOICES]),
    help="Engines to time (repeatable; default all installed; torch: eager and folded).",
)
@click.option(
    "--precision",
    "precisions",
    default="fp32",
    show_default=True,
    callback=parse_precisions,
    help="fp32, bf16 or fp32,bf16 (bf16 only where the CPU has it).",
)
@click.option(
    "--clock",
    type=choice(Clock),
    default=Clock.WALL.value,
    show_default=True,
    help="wall clock, or cpu: one thread timed by process CPU time (stable on a busy machine).",
)
@device_option
@click.option("--train", is_flag=True, help="Also time training steps (samples/s).")
@click.option(
    "--seeds",
    "train_models",
    type=click.IntRange(1, 64),
    default=1,
    show_default=True,
    help="With --train: K models stepped in turn, as train --seeds K (per model and in all).",
)
@click.option("--compile", "use_compile", is_flag=True, help="Also time torch.compile.")
@click.option("--repeats", type=click.IntRange(1, 10_000), default=10, show_default=True)
@model_file_option
@json_option("Also write the run (meta, records, warnings) as JSON.")
@reports_errors
def bench_command(model: tuple[str, ...], **opts: Any) -> None:
    """Benchmark MODEL (spec files, a model.py or a checkpoint) on this machine's CPU.

    Every engine and batch is timed in rounds interleaved with a float32 matmul, so load hits
    both alike: best and median fps, the spread of repeats, achieved GFLOP/s and the fraction of
    the best-of matmul rate, the load average before and after, with warnings when the figures
    cannot be trusted. The JSON records versions, the CPU, threads and engine settings.
    """
    import json

    from ...fileio import write_atomic
    from ..model.device import pick_device
    from .bench import bench
    from .benchinfo import format_table
    from .engines import pick

    if opts["train_models"] > 1 and not opts["train"]:
        raise click.UsageError("--seeds K times K models' training steps: give --train too")
    if pick_device(opts["device"]).type != "cpu":
        raise click.UsageError(
            "bench times the CPU engines against the CPU's matmul rate; use --device cpu"
        )
    from ..model.load import load_for_inference

    loaded = load_for_inference(list(model), opts["model_file"])
    shape = opts["size"] or loaded.size
    names = opts["engine_names"] or ("all",)
    backends: list[str] = []
    for name in names:
        key = pick("auto", pick_device("cpu"), opts["precisions"][-1]) if name == "auto" else name
        backends += [b for b in ENGINE_BACKENDS[key] if b not in backends]
    flops = loaded.plan.flops if tuple(shape) == tuple(loaded.size) else None
    run = bench(
        loaded.model,
        loaded.channels,
        shape,
        opts["batches"],
        opts["threads"],
        backends=backends,
        precisions=opts["precisions"],
        compile=opts["use_compile"],
        train=opts["train"],
        train_models=opts["train_models"],
        repeats=opts["repeats"],
        flops=flops,
        log=echo,
        clock=opts["clock"],
        own_size=loaded.size,
    )
    click.echo(format_table(run.records, run.meta), nl=False)
    for line in run.warnings:
        click.echo(f"warning: {line}")
    if opts["json_path"]:
        write_atomic(opts["json_path"], json.dumps(run.to_json(), indent=2) + "\n")
        click.echo(f"wrote: {printable(opts['json_path'])}")


def commands() -> list[click.Command]:
    """The export and bench commands, for the wing's command list."""
    return [export_command, bench_command]
