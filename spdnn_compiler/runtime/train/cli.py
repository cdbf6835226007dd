"""Commands of the training wing: ``spdnnc train`` and ``spdnnc inherit`` (wiring only).

The options of ``train`` are made from :class:`.config.TrainConfig`'s fields.

Late imports: each command imports its modules (torch; the shipped models' records, the config
file's reader) when it runs: the CLI loads this module on start-up, and ``spdnnc --help`` must
not pay torch's ~4.6 s.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from ...clitools import reports_errors
from ..model.config import TrainConfig
from ..options import echo, given, parse_seeds, set_threads, settings_options
from . import interrupt

# The run's own settings: the study's per-run ones first, then the optimisation recipe.
_FIRST = ("input", "target", "seed", "device", "threads", "init")
TRAIN_FIELDS = [
    *_FIRST,
    *[n for n in TrainConfig.model_fields if n not in ("data", "out", "model", *_FIRST)],
]


@click.command("train")
@click.argument("model", nargs=-1)
@click.option(
    "--data",
    type=click.Path(file_okay=False),
    help="Data folder (spdnnc data synth, or a KITTI stereo folder) with targets.  "
    "[required unless --config gives data:]",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="Run folder: config.json, log.csv, loss.png, last.pt, best.pt.  "
    "[required unless --config gives out:]",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="A TrainConfig in YAML (data:, out:, model:, lr:, seeds:, ...); the options given "
    "here win.",
)
@settings_options(TrainConfig, TRAIN_FIELDS)
@click.option(
    "--input-channels",
    type=click.IntRange(1, 2),
    help="Override the specs' input channels (default: those --input gives).",
)
@click.option(
    "--seeds",
    metavar="LIST",
    help="Train one model per seed in this process (0-9, 0,3,7), each in --out/seed<k> "
    "exactly as --seed k alone would; --resume continues each.",
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last.pt.")
@reports_errors
def train_command(
    model: tuple[str, ...],
    data: str | None,
    out: str | None,
    config_file: str | None,
    input_channels: int | None,
    seeds: str | None,
    resume: bool,
    **settings: Any,
) -> None:
    """Train MODEL (spec files, or an emitted or hand-written model.py) on a data folder.

    \b
    spdnnc train specs/paper/*.yaml --data data/synth --out runs/exp2
    spdnnc train specs/paper/*.yaml --data data/synth --out runs/exp1 --input gray+seg
    spdnnc train generated/model.py --data data/synth --out runs/p --recipe paper
    spdnnc train specs/paper/*.yaml --data data/synth --out runs/exp2 --seeds 0-9
    torchrun --nproc_per_node=2 -m spdnn_compiler train ...   (DistributedDataParallel)

    The loss is taken over the target's valid pixels. The default recipe (AdamW, cosine
    schedule with warm-up, photometric augmentation, the mse+rel+ssim loss, early stopping) is
    documented in docs/training.md; --recipe paper is the paper's SGD with Nesterov momentum at
    a constant lr and the MSE loss. Validation on the 'val' split every epoch. Ctrl-C or a
    crash keeps RUN/last.pt; continue with --resume. MODEL, --data and --out (and any setting)
    may come from --config FILE instead.
    """
    from .run import train_run
    from .seeds import check_out, train_seeds

    members = None if seeds is None else parse_seeds(seeds)
    if members is not None and settings.get("seed") is not None:
        raise click.UsageError("give --seed or --seeds, not both")
    options = {"data": data, "out": out, "model": list(model) or None, **settings}
    cfg, members = _config(config_file, options, members)
    out = cfg.out
    if members is not None:
        check_out(out)
    set_threads(cfg.threads)
    try:
        with interrupt.catching():
            if members is None:
                train_run(cfg, input_channels, resume, echo)
            else:
                train_seeds(cfg, members, input_channels, resume, echo)
    except RuntimeError as exc:  # a collective whose peer died: one line, exit 2
        from .distributed import peer_failure

        error = peer_failure(exc)
        if error is None:
            raise
        raise error from None
    except KeyboardInterrupt:
        last = Path(out) / "last.pt"
        kept = f"{last} is intact" if last.is_file() else "no epoch had finished"
        if members is not None:
            kept = "each seed's last.pt is intact (or its run starts again)"
        click.echo(f"\ninterrupted: {kept}; continue with the same command and --resume", err=True)
        sys.exit(130)


def _config(
    config_file: str | None, options: dict[str, Any], members: list[int] | None
) -> tuple[TrainConfig, list[int] | None]:
    """The run's config and seeds: the command line's options over ``--config``'s file, if any
    (the file's ``seeds:`` unless the command line gives --seed or --seeds)."""
    from .configfile import run_with

    cli = given(options, ["data", "out", "model", *TRAIN_FIELDS])
    if config_file is not None:
        run = run_with(config_file, cli)
        on_line = members is not None or "seed" in cli
        return run.config, members if on_line else run.seeds
    for key, missing in (("data", "option '--data'"), ("out", "option '--out'")):
        if key not in cli:
            raise click.UsageError(f"Missing {missing} (or give --config FILE).")
    if "model" not in cli:
        raise click.UsageError("Missing argument 'MODEL...' (or give --config FILE).")
    return TrainConfig.model_validate(cli), members


def _part(ctx: click.Context, param: click.Parameter, value: tuple[str, ...]) -> dict[str, str]:
    """``--from NAME=CKPT`` (repeated)."""
    parts: dict[str, str] = {}
    for item in value:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise click.BadParameter(
                f"expected NAME=CKPT, e.g. net1=runs/net1/best.pt, got {item!r}", ctx, param
            )
        if name in parts:
            raise click.BadParameter(f"network {name!r} is given twice", ctx, param)
        parts[name] = path
    if not parts:
        raise click.BadParameter("give at least one --from NAME=CKPT", ctx, param)
    return parts


@click.command("inherit")
@click.argument("specs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--from",
    "parts",
    multiple=True,
    callback=_part,
    metavar="NAME=CKPT",
    help="A part's trained checkpoint, named after its network (repeat per part).",
)
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="The init file to write (for spdnnc train --init).",
)
@click.option(
    "--input-channels",
    type=click.IntRange(1, 2),
    help="Override the specs' input channels (2 for gray+seg).",
)
@reports_errors
def inherit_command(
    specs: tuple[str, ...], parts: dict[str, str], output: str, input_channels: int | None
) -> None:
    """Starting weights for the model merged from SPECS, from its parts' checkpoints.

    \b
    spdnnc inherit specs/paper/*.yaml --from net1=runs/net1/best.pt ... -o init.pt
    spdnnc train specs/paper/*.yaml --init init.pt --data DIR --out runs/warm

    A node shared by several parts takes the mean of their layers; a node concatenating several
    inputs takes, for each input's slice, the parts' weights for that input divided by the
    number of parts sharing the node (its pre-activation is the mean of theirs); batch-norm
    parameters and statistics are averaged; nodes no part covers keep random weights.
    """
    from .inherit import inherit, write_init

    result = inherit(list(specs), parts, input_channels)
    for node, sources in result.sources.items():
        click.echo(f"{node}: mean of {', '.join(sources)}")
    if result.random:
        click.echo(f"random initialisation (no part given covers them): {', '.join(result.random)}")
    click.echo(f"wrote: {write_init(result, parts, output)}")


@click.command("weights")
@reports_errors
def weights_command() -> None:
    """List the shipped trained models, each usable by name where a checkpoint goes.

    \b
    spdnnc predict paper-gray photo.jpg -o out/
    spdnnc eval paper-gray --data data/synth

    Each has a model card beside it (weights/NAME.md): data, recipe, epochs, wall time, test
    metrics against every baseline, photometric invariance.
    """
    from ..model.shipped import shipped_models, weights_dir

    models = shipped_models()
    if not models:
        click.echo(f"no shipped models in {weights_dir()} (set SPDNNC_WEIGHTS to another folder)")
    for shipped in models:
        click.echo(shipped.summary)
        click.echo(f"  {shipped.checkpoint}  (card: {shipped.checkpoint.with_suffix('.md')})")


def commands() -> list[click.Command]:
    """The wing's commands, for the top-level CLI."""
    return [train_command, inherit_command, weights_command]
