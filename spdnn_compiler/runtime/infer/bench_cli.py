"""Commands of the inference wing that time or export a model: ``spdnnc export|bench`` (wiring
only).

Late imports: each command imports the modules that load torch when it runs: the CLI loads
this module on start-up, and ``spdnnc --help`` must not pay torch's ~4.6 s.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ...clitools import reports_errors
from ...errors import printable
from ...fileio import refuse_aliases, write_atomic
from ..options import echo
from .clifields import takes
from .engines import AUTO, ENGINES, pick
from .options import ALL, BenchOptions, ExportOptions


@click.command("export")
@takes(ExportOptions)
@reports_errors
def export_command(opts: ExportOptions) -> None:
    """Export a trained CHECKPOINT (or spec files / a model.py) to ONNX.

    The file is written only after ONNX Runtime agrees with torch (run on --device) to 1e-4 on
    a random batch.
    """
    from ..model.device import pick_device
    from ..model.load import load_for_inference
    from .export import export_onnx

    where = pick_device(opts.device)
    model_file = [opts.model_file] if opts.model_file else []
    refuse_aliases(opts.output, [opts.checkpoint, *model_file], "ONNX file")
    loaded = load_for_inference([opts.checkpoint], opts.model_file)
    diff = export_onnx(loaded.model, Path(opts.output), loaded.channels, loaded.size, where)
    click.echo(
        f"wrote: {opts.output} (input N x {loaded.channels} x {loaded.size[0]} x "
        f"{loaded.size[1]}, dynamic N); ONNX Runtime agrees with torch ({where}) to {diff:.2e}"
    )


# What spdnnc bench times for each --engine (the registry's), and for "all" every backend.
ENGINE_BACKENDS = {name: kind.backends for name, kind in ENGINES.items()}
ENGINE_BACKENDS[ALL] = tuple(b for kind in reversed(ENGINES.values()) for b in kind.backends)


@click.command("bench")
@takes(BenchOptions)
@reports_errors
def bench_command(opts: BenchOptions) -> None:
    """Benchmark MODEL (spec files, a model.py or a checkpoint) on this machine's CPU.

    Every engine and batch is timed in rounds interleaved with a float32 matmul, so load hits
    both alike: best and median fps, the spread of repeats, achieved GFLOP/s and the fraction of
    the best-of matmul rate, the load average before and after, with warnings when the figures
    cannot be trusted. The JSON records versions, the CPU, threads and engine settings.
    """
    from ..model.device import pick_device
    from .bench import bench
    from .benchinfo import format_table

    if opts.train_models > 1 and not opts.train:
        raise click.UsageError("--seeds K times K models' training steps: give --train too")
    if pick_device(opts.device).type != "cpu":
        raise click.UsageError(
            "bench times the CPU engines against the CPU's matmul rate; use --device cpu"
        )
    from ..model.load import load_for_inference

    loaded = load_for_inference(list(opts.model), opts.model_file)
    shape = opts.size or loaded.size
    run = bench(
        loaded.model,
        loaded.channels,
        shape,
        opts.batches,
        opts.threads,
        backends=backends(opts),
        precisions=opts.precisions,
        compile=opts.use_compile,
        train=opts.train,
        train_models=opts.train_models,
        repeats=opts.repeats,
        flops=loaded.plan.flops if tuple(shape) == tuple(loaded.size) else None,
        log=echo,
        clock=opts.clock,
        own_size=loaded.size,
    )
    click.echo(format_table(run.records, run.meta), nl=False)
    for line in run.warnings:
        click.echo(f"warning: {line}")
    if opts.json_path:
        write_atomic(opts.json_path, json.dumps(run.to_json(), indent=2) + "\n")
        click.echo(f"wrote: {printable(opts.json_path)}")


def backends(opts: BenchOptions) -> list[str]:
    """The backends bench times for its --engine names (each once; auto: the engine it picks)."""
    from ..model.device import pick_device

    found: list[str] = []
    for name in opts.engine_names or (ALL,):
        key = pick(AUTO, pick_device("cpu"), opts.precisions[-1]) if name == AUTO else name
        found += [b for b in ENGINE_BACKENDS[key] if b not in found]
    return found


def commands() -> list[click.Command]:
    """The export and bench commands, for the wing's command list."""
    return [export_command, bench_command]
