"""Click commands of the training runtime: ``spdnnc train|eval|predict|export|bench``.

Wiring only, and nothing heavy at import time: the top-level CLI loads this module on start-up,
so torch is imported inside each command.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from ..clitools import reports_errors

_DEVICE = click.Choice(["cpu", "cuda", "auto"])


def _echo(text: str) -> None:
    """A line on stdout that does not break a live progress bar."""
    from tqdm import tqdm

    tqdm.write(text)


def _threads(threads: int | None) -> None:
    """Intra-op threads for torch (default: torch's own choice)."""
    if threads is not None:
        import torch

        torch.set_num_threads(threads)


@click.command("train")
@click.argument("model", nargs=-1, required=True)
@click.option(
    "--data",
    required=True,
    type=click.Path(file_okay=False),
    help="Data folder (spdnnc data synth, or a KITTI stereo folder) with targets.",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Run folder: config.json, log.csv, loss.png, last.pt, best.pt.",
)
@click.option(
    "--input",
    "inputs",
    type=click.Choice(["gray", "gray+seg"]),
    default="gray",
    show_default=True,
    help="Network input: gray image, or gray + segmentation map.",
)
@click.option(
    "--target",
    type=click.Choice(["post", "raw", "exact", "lidar"]),
    default="post",
    show_default=True,
    help="Training target: post-processed or raw stereo, exact "
    "depth, or the LIDAR-like sparse depth.",
)
@click.option("--epochs", type=click.IntRange(1, 100_000), default=10, show_default=True)
@click.option("--batch-size", type=click.IntRange(1, 65_536), default=8, show_default=True)
@click.option(
    "--lr",
    type=click.FloatRange(0, 10, min_open=True),
    default=0.01,
    show_default=True,
    help="Learning rate (SGD with Nesterov momentum).",
)
@click.option(
    "--momentum", type=click.FloatRange(0, 1, max_open=True), default=0.9, show_default=True
)
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=0, show_default=True)
@click.option(
    "--workers",
    type=click.IntRange(0, 64),
    default=1,
    show_default=True,
    help="DataLoader worker processes.",
)
@click.option("--device", type=_DEVICE, default="auto", show_default=True)
@click.option(
    "--augment",
    type=click.Choice(["none", "random", "expand"]),
    default="none",
    show_default=True,
    help="Flips: none; random per epoch; expand = the paper's "
    "fourfold set (as is, flipped horizontally, vertically, both).",
)
@click.option("--limit", type=click.IntRange(1), help="Use only the first N training samples.")
@click.option("--threads", type=click.IntRange(1, 1024), help="torch intra-op threads.")
@click.option(
    "--input-channels",
    type=click.IntRange(1, 2),
    help="Override the specs' input channels (when MODEL is spec files).",
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last.pt.")
@click.option(
    "--init",
    "init",
    type=click.Path(dir_okay=False),
    help="Starting weights from 'spdnnc inherit' (warm start from trained parts).",
)
@reports_errors
def train_command(
    model: tuple[str, ...],
    data: str,
    out: str,
    inputs: str,
    target: str,
    epochs: int,
    batch_size: int,
    lr: float,
    momentum: float,
    seed: int,
    workers: int,
    device: str,
    augment: str,
    limit: int | None,
    threads: int | None,
    input_channels: int | None,
    resume: bool,
    init: str | None,
) -> None:
    """Train MODEL (spec files, or an emitted or hand-written model.py) on a data folder.

    \b
    spdnnc train generated/model.py --data data/synth --out runs/exp2 --epochs 20
    spdnnc train specs/paper/*.yaml --data data/synth --out runs/exp1 --input gray+seg
    torchrun --nproc_per_node=2 -m spdnn_compiler train ...   (DistributedDataParallel)

    Loss: MSE over the target's valid pixels; SGD with Nesterov momentum; validation on the
    'val' split every epoch. Ctrl-C or a crash keeps RUN/last.pt; continue with --resume.
    """
    from .train.trainer import TrainConfig, train_run

    if (
        input_channels is None
        and inputs == "gray+seg"
        and all(m.endswith((".yaml", ".yml")) for m in model)
    ):
        input_channels = 2
    cfg = TrainConfig(
        data=data,
        out=out,
        model=" ".join(model),
        input=inputs,
        target=target,
        epochs=epochs,
        batch_size=batch_size,
        lr=lr,
        momentum=momentum,
        seed=seed,
        workers=workers,
        device=device,
        augment=augment,
        limit=limit,
        threads=threads,
        init=init,
    )
    _threads(threads)
    try:
        train_run(list(model), cfg, input_channels, resume, _echo)
    except KeyboardInterrupt:
        last = Path(out) / "last.pt"
        kept = f"{last} is intact" if last.is_file() else "no epoch had finished"
        click.echo(f"\ninterrupted: {kept}; continue with the same command and --resume", err=True)
        sys.exit(130)


@click.command("eval")
@click.argument("checkpoint", required=False, type=click.Path(dir_okay=False))
@click.option("--data", type=click.Path(file_okay=False), help="Data folder to evaluate on.")
@click.option(
    "--split", type=click.Choice(["train", "val", "test"]), default="test", show_default=True
)
@click.option(
    "--truth",
    type=click.Choice(["exact", "lidar", "stereo"]),
    default="exact",
    show_default=True,
    help="Ground truth: exact depth, the LIDAR-like sparse depth, "
    "or the post-processed stereo target.",
)
@click.option(
    "--pred",
    "pred_dir",
    type=click.Path(file_okay=False),
    help="Instead of a checkpoint: a folder of predicted 16-bit depth PNGs.",
)
@click.option(
    "--gt-dir",
    type=click.Path(file_okay=False),
    help="With --pred: the ground-truth depth PNGs (matched by file name).",
)
@click.option(
    "--median-scaling",
    is_flag=True,
    help="Scale each prediction by median(gt) / median(pred) before the KITTI metrics.",
)
@click.option(
    "--model",
    "model_file",
    type=click.Path(dir_okay=False),
    help="The model file of a checkpoint of a hand-written model.",
)
@click.option("--batch-size", type=click.IntRange(1, 65_536), default=8, show_default=True)
@click.option(
    "--json", "json_path", type=click.Path(dir_okay=False), help="Also write the metrics as JSON."
)
@click.option("--threads", type=click.IntRange(1, 1024), help="torch intra-op threads.")
@reports_errors
def eval_command(
    checkpoint: str | None,
    data: str | None,
    split: str,
    truth: str,
    pred_dir: str | None,
    gt_dir: str | None,
    median_scaling: bool,
    model_file: str | None,
    batch_size: int,
    json_path: str | None,
    threads: int | None,
) -> None:
    """Evaluate a CHECKPOINT on a data split, or predicted depth PNGs against ground truth.

    \b
    spdnnc eval runs/demo/best.pt --data data/synth [--split test] [--truth exact|lidar|stereo]
    spdnnc eval --pred preds/ --gt-dir gt/          (16-bit PNGs, metres x 256, 0 = invalid)

    Prints the paper's eight metrics on clip(depth / 80 m, 0, 1) and the KITTI metrics on
    metric depth, per image then averaged over images (definitions: docs/metrics.md).
    """
    from .infer.evaluate import evaluate_folders, evaluate_model, write_json

    _threads(threads)
    if pred_dir or gt_dir:
        if checkpoint or not (pred_dir and gt_dir):
            raise click.UsageError(
                "give --pred DIR and --gt-dir DIR together, without a checkpoint"
            )
        result = evaluate_folders(
            pred_dir,
            gt_dir,
            median_scaling=median_scaling,
            name=Path(pred_dir).name or "prediction",
        )
    else:
        if not checkpoint or not data:
            raise click.UsageError("give a CHECKPOINT and --data DIR (or --pred and --gt-dir)")
        from .train.model import load_for_inference

        loaded = load_for_inference([checkpoint], model_file)
        config: dict[str, Any] = loaded.checkpoint["config"] if loaded.checkpoint else {}  # type: ignore[assignment]
        result = evaluate_model(
            loaded.model,
            data,
            inputs=str(config.get("input", "gray")),
            size=loaded.size,
            split=split,
            truth=truth,
            batch_size=batch_size,
            median_scaling=median_scaling,
            name=Path(checkpoint).parent.name or "model",
        )
        result.info["checkpoint"] = checkpoint
    click.echo(
        f"{result.images} images; truth: {result.info.get('truth', result.info.get('gt_dir'))}"
    )
    click.echo(result.tables(), nl=False)
    if json_path:
        write_json(result, json_path)
        click.echo(f"wrote: {json_path}")


@click.command("predict")
@click.argument("checkpoint", type=click.Path(dir_okay=False))
@click.argument("images", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Folder for <name>_depth.png (16-bit, metres x 256) and <name>_color.png.",
)
@click.option(
    "--seg",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="Segmentation map (class-id PNG) for a gray+seg model; one per image.",
)
@click.option(
    "--upsample",
    type=click.Choice(["bilateral", "bilinear"]),
    default="bilateral",
    show_default=True,
    help="How depth is brought back to the image's size.",
)
@click.option(
    "--model",
    "model_file",
    type=click.Path(dir_okay=False),
    help="The model file of a checkpoint of a hand-written model.",
)
@click.option("--threads", type=click.IntRange(1, 1024), help="torch intra-op threads.")
@reports_errors
def predict_command(
    checkpoint: str,
    images: tuple[str, ...],
    out: str,
    seg: tuple[str, ...],
    upsample: str,
    model_file: str | None,
    threads: int | None,
) -> None:
    """Predict depth for IMAGES (any size, 8- or 16-bit) with a trained CHECKPOINT."""
    from .infer.predict import predict_image
    from .train.model import load_for_inference

    _threads(threads)
    loaded = load_for_inference([checkpoint], model_file)
    if loaded.channels == 2 and len(seg) != len(images):
        raise click.UsageError(
            f"this model takes gray + segmentation: give one --seg per image "
            f"({len(images)} image(s), {len(seg)} --seg)"
        )
    if loaded.channels == 1 and seg:
        raise click.UsageError("this model takes a gray image only; drop --seg")
    target = Path(out)
    for i, image in enumerate(images):
        mask = Path(seg[i]) if seg else None
        depth, colour = predict_image(
            loaded.model, Path(image), mask, loaded.size, target, upsample
        )
        click.echo(f"{image}: {depth}, {colour}")


@click.command("export")
@click.argument("checkpoint", type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="ONNX file to write (dynamic batch axis).",
)
@click.option(
    "--model",
    "model_file",
    type=click.Path(dir_okay=False),
    help="The model file of a checkpoint of a hand-written model.",
)
@reports_errors
def export_command(checkpoint: str, output: str, model_file: str | None) -> None:
    """Export a trained CHECKPOINT (or spec files / a model.py) to ONNX.

    The file is written only after ONNX Runtime agrees with torch to 1e-4 on a random batch.
    """
    from .infer.export import export_onnx
    from .train.model import load_for_inference

    loaded = load_for_inference([checkpoint], model_file)
    diff = export_onnx(loaded.model, Path(output), loaded.channels, loaded.size)
    click.echo(
        f"wrote: {output} (input N x {loaded.channels} x {loaded.size[0]} x "
        f"{loaded.size[1]}, dynamic N); ONNX Runtime agrees with torch to {diff:.2e}"
    )


def _sizes(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    """``--size HxW``."""
    if value is None:
        return None
    try:
        h, w = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter("expected HxW such as 80x264", ctx, param) from None
    if not (1 <= h <= 4096 and 1 <= w <= 4096):
        raise click.BadParameter("height and width must be 1 to 4096", ctx, param)
    return h, w


def _batches(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, ...]:
    """``--batch 1,8``."""
    try:
        batches = tuple(int(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter("expected batch sizes such as 1,8", ctx, param) from None
    if not batches or any(not 1 <= b <= 1024 for b in batches):
        raise click.BadParameter("batch sizes must be 1 to 1024", ctx, param)
    return batches


@click.command("bench")
@click.argument("model", nargs=-1, required=True)
@click.option("--size", callback=_sizes, help="Input HxW (default: the model's, e.g. 80x264).")
@click.option(
    "--batch",
    "batches",
    default="1,8",
    show_default=True,
    callback=_batches,
    help="Batch sizes, comma-separated.",
)
@click.option("--threads", type=click.IntRange(1, 1024), help="torch and ONNX Runtime threads.")
@click.option("--train", is_flag=True, help="Also time training steps (samples/s).")
@click.option("--compile", "use_compile", is_flag=True, help="Also time torch.compile.")
@click.option("--repeats", type=click.IntRange(1, 10_000), default=10, show_default=True)
@click.option(
    "--model",
    "model_file",
    type=click.Path(dir_okay=False),
    help="The model file of a checkpoint of a hand-written model.",
)
@click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False),
    help="Also write one record per (backend, batch) as JSON.",
)
@reports_errors
def bench_command(
    model: tuple[str, ...],
    size: tuple[int, int] | None,
    batches: tuple[int, ...],
    threads: int | None,
    train: bool,
    use_compile: bool,
    repeats: int,
    model_file: str | None,
    json_path: str | None,
) -> None:
    """Benchmark MODEL (spec files, a model.py or a checkpoint) on this machine's CPU.

    Per backend (eager; batch norm folded into the convs, channels-last; ONNX Runtime when
    installed; torch.compile with --compile) and batch: fps, seconds per megapixel, achieved
    GFLOP/s and the fraction of the machine's float32 matmul rate, measured in the same run with
    the same threads. Warm-up excluded, median of repeats.
    """
    import json

    from ..fileio import write_atomic
    from .infer.bench import bench, format_table, model_flops
    from .train.model import load_for_inference

    loaded = load_for_inference(list(model), model_file)
    shape = size or loaded.size
    flops = model_flops(loaded.model, loaded.channels, shape, loaded.plan.spec_yaml, loaded.size)
    records = bench(
        loaded.model,
        loaded.channels,
        shape,
        batches,
        threads,
        compile=use_compile,
        train=train,
        repeats=repeats,
        flops=flops,
        log=_echo,
    )
    click.echo(format_table(records), nl=False)
    if json_path:
        write_atomic(json_path, json.dumps(records, indent=2) + "\n")
        click.echo(f"wrote: {json_path}")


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
    from .train.inherit import inherit, write_init

    result = inherit(list(specs), parts, input_channels)
    for node, sources in result.sources.items():
        click.echo(f"{node}: mean of {', '.join(sources)}")
    if result.random:
        click.echo(f"random initialisation (no part given covers them): {', '.join(result.random)}")
    click.echo(f"wrote: {write_init(result, parts, output)}")


def _seeds(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[int, ...] | None:
    """``--seeds 0,1,2``."""
    if value is None:
        return None
    try:
        seeds = tuple(int(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter("expected seeds such as 0,1,2", ctx, param) from None
    if not 1 <= len(seeds) <= 16 or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise click.BadParameter("1 to 16 distinct seeds >= 0", ctx, param)
    return seeds


@click.group("experiment")
def experiment_group() -> None:
    """Run a study described in a file (the paper's four experiments, an ablation)."""


@experiment_group.command("run")
@click.argument("study", type=click.Path(dir_okay=False))
@click.option(
    "--data",
    required=True,
    type=click.Path(file_okay=False),
    help="Data folder with targets (spdnnc data synth + spdnnc data targets).",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Study folder: runs/, examples/, results.json, tables.txt.",
)
@click.option("--epochs", type=click.IntRange(1, 100_000), help="Override the study's epochs.")
@click.option("--seeds", callback=_seeds, help="Override the study's seeds, e.g. 0,1,2.")
@click.option("--limit", type=click.IntRange(1), help="Use only the first N training samples.")
@click.option(
    "--ablation",
    is_flag=True,
    help="Also train each spec alone (the study's "
    "ablation setting) and time merged against separate training steps.",
)
@click.option("--device", type=_DEVICE, default="auto", show_default=True)
@click.option("--threads", type=click.IntRange(1, 1024), help="torch intra-op threads.")
@reports_errors
def experiment_run_command(
    study: str,
    data: str,
    out: str,
    epochs: int | None,
    seeds: tuple[int, ...] | None,
    limit: int | None,
    ablation: bool,
    device: str,
    threads: int | None,
) -> None:
    """Train and evaluate every run of STUDY, then print and write the paper's tables.

    Finished runs are skipped and an interrupted one resumes, so the same command continues a
    study after a crash. Then: spdnnc report OUT -o report.html
    """
    from .study.runner import Options, run_study

    _threads(threads)
    options = Options(epochs, seeds, limit, ablation, device, threads)
    try:
        run_study(study, data, out, options, _echo)
    except KeyboardInterrupt:
        click.echo("\ninterrupted: finished runs are kept; the same command continues", err=True)
        sys.exit(130)


@click.command("report")
@click.argument("study_dir", type=click.Path(file_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="HTML file to write (self-contained: images inline).",
)
@reports_errors
def report_command(study_dir: str, output: str) -> None:
    """Write one self-contained HTML page with the results of a study folder."""
    from .study.report import write_report

    click.echo(f"wrote: {write_report(Path(study_dir), Path(output))}")


def runtime_commands() -> list[Any]:
    """Every command of this module, for the top-level CLI."""
    return [
        train_command,
        eval_command,
        predict_command,
        export_command,
        bench_command,
        inherit_command,
        experiment_group,
        report_command,
    ]


__all__ = ["runtime_commands"]
