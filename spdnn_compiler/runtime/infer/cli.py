"""Commands of the inference wing: ``spdnnc eval|predict|export|bench`` (wiring only).

torch is imported inside each command, so loading the CLI stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ...clitools import reports_errors
from ..options import echo, json_option, model_file_option, set_threads, threads_option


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
@model_file_option
@click.option("--batch-size", type=click.IntRange(1, 65_536), default=8, show_default=True)
@json_option("Also write the metrics as JSON.")
@threads_option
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
    from .evaluate import evaluate_folders, evaluate_model, write_json

    set_threads(threads)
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
        from ..train.model import load_for_inference

        loaded = load_for_inference([checkpoint], model_file)
        result = evaluate_model(
            loaded.model,
            data,
            inputs=loaded.inputs.value,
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
@model_file_option
@threads_option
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
    from ..train.model import load_for_inference
    from .predict import predict_image

    set_threads(threads)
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
@model_file_option
@reports_errors
def export_command(checkpoint: str, output: str, model_file: str | None) -> None:
    """Export a trained CHECKPOINT (or spec files / a model.py) to ONNX.

    The file is written only after ONNX Runtime agrees with torch to 1e-4 on a random batch.
    """
    from ..train.model import load_for_inference
    from .export import export_onnx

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
@threads_option
@click.option("--train", is_flag=True, help="Also time training steps (samples/s).")
@click.option("--compile", "use_compile", is_flag=True, help="Also time torch.compile.")
@click.option("--repeats", type=click.IntRange(1, 10_000), default=10, show_default=True)
@model_file_option
@json_option("Also write one record per (backend, batch) as JSON.")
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

    from ...fileio import write_atomic
    from ..train.model import load_for_inference
    from .bench import bench, format_table, model_flops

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
        log=echo,
    )
    click.echo(format_table(records), nl=False)
    if json_path:
        write_atomic(json_path, json.dumps(records, indent=2) + "\n")
        click.echo(f"wrote: {json_path}")


def commands() -> list[click.Command]:
    """The wing's commands, for the top-level CLI."""
    return [eval_command, predict_command, export_command, bench_command]
