"""Commands of the inference wing: ``spdnnc eval|predict|export|bench`` (wiring only).

torch is imported inside each command, so loading the CLI stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ...clitools import reports_errors
from ...errors import printable
from ..data.choices import RANGES, SPLITS
from ..options import (
    device_option,
    echo,
    json_option,
    model_file_option,
    random_weights_option,
    set_threads,
    threads_option,
)
from . import bench_cli
from .options import (
    Crop,
    DepthFormat,
    Fit,
    Truth,
    Upsample,
    choice,
    engine_option,
    precision_option,
)


@click.command("eval")
@click.argument("checkpoint", required=False, type=click.Path())  # or a shipped name
@click.option("--data", type=click.Path(file_okay=False), help="Data folder to evaluate on.")
@click.option("--split", type=click.Choice(SPLITS), default="test", show_default=True)
@click.option(
    "--truth",
    type=choice(Truth),
    default=Truth.EXACT.value,
    show_default=True,
    help="Ground truth: exact depth, the LIDAR-like sparse depth, "
    "or the post-processed stereo target.",
)
@click.option(
    "--pred",
    "pred_dir",
    type=click.Path(file_okay=False),
    help="Instead of a checkpoint: a folder of predicted 16-bit depth PNGs "
    "(NAME.png or predict's NAME_depth.png).",
)
@click.option(
    "--gt-dir",
    type=click.Path(file_okay=False),
    help="With --pred: the ground-truth depth PNGs (NAME.png, read recursively; 'spdnnc data "
    "lidar' writes KITTI's sparse LIDAR maps).",
)
@click.option(
    "--max-depth",
    type=click.FloatRange(1.0, 255.0),
    default=None,
    help="With --pred: cap of the ground truth counted and of the prediction (metres) [80].",
)
@click.option(
    "--crop",
    type=choice(Crop),
    default=None,
    help="With --pred: score only the Garg or Eigen crop of each map (monodepth2's fractions).",
)
@click.option(
    "--files",
    "file_list",
    type=click.Path(dir_okay=False),
    default=None,
    help="With --pred: score only these frames: lines 'FOLDER FRAME l|r' (the Eigen split's "
    "test_files.txt) or one name per line.",
)
@click.option(
    "--median-scaling",
    is_flag=True,
    help="Scale each prediction by median(gt) / median(pred) before the KITTI metrics.",
)
@click.option(
    "--flip-average",
    is_flag=True,
    help="Average each prediction with the mirrored prediction of the mirrored image "
    "(monodepth2's post-processing; twice the cost).",
)
@model_file_option
@click.option("--batch-size", type=click.IntRange(1, 65_536), default=8, show_default=True)
@engine_option
@precision_option
@device_option
@random_weights_option
@click.option(
    "--photometric",
    is_flag=True,
    help="Also report the test PSNR under brightness x0.6 and x1.4 and gamma 0.7 and 1.4 "
    "(a model that reads geometry keeps it within 0.5 dB).",
)
@click.option(
    "--strict", is_flag=True, help="With --pred: a ground truth without a prediction is an error."
)
@json_option("Also write the metrics as JSON.")
@threads_option
@reports_errors
def eval_command(
    checkpoint: str | None,
    data: str | None,
    pred_dir: str | None,
    gt_dir: str | None,
    json_path: str | None,
    threads: int | None,
    **opts: Any,
) -> None:
    """Evaluate a CHECKPOINT on a data split, or predicted depth PNGs against ground truth.

    \b
    spdnnc eval runs/demo/best.pt --data data/synth [--split test] [--truth exact|lidar|stereo]
    spdnnc eval --pred preds/ --gt-dir gt/          (16-bit PNGs, metres x 256, 0 = invalid)
    spdnnc eval --pred preds/ --gt-dir depth/ --crop garg --files test_files.txt --median-scaling

    Prints the paper's eight metrics on clip(depth / 80 m, 0, 1) and the KITTI metrics on
    metric depth, per image then averaged over images (definitions: docs/metrics.md). With
    --precision bf16 the run is also made in fp32 and the PSNR change is reported.
    """
    from ...fileio import refuse_aliases
    from .evaluate import write_json

    set_threads(threads)
    if json_path:  # checked before the evaluation, never over (or into) an input
        inputs = [p for p in (checkpoint, data, pred_dir, gt_dir) if p]
        refuse_aliases(json_path, inputs, "--json file")
    if opts.get("photometric") and not (checkpoint and data):
        raise click.UsageError("--photometric needs a CHECKPOINT and --data DIR")
    if opts.get("photometric") and opts["flip_average"]:
        raise click.UsageError("--photometric measures the single prediction: drop --flip-average")
    if pred_dir or gt_dir:
        if checkpoint or not (pred_dir and gt_dir):
            raise click.UsageError(
                "give --pred DIR and --gt-dir DIR together, without a checkpoint"
            )
        result = _evaluate_folders(pred_dir, gt_dir, opts)
    else:
        if opts["max_depth"] or opts["crop"] or opts["file_list"]:
            raise click.UsageError(
                "--max-depth, --crop and --files apply to --pred DIR --gt-dir DIR"
            )
        if not checkpoint or not data:
            raise click.UsageError("give a CHECKPOINT and --data DIR (or --pred and --gt-dir)")
        from .session import evaluate_checkpoint

        result = evaluate_checkpoint(checkpoint, data, threads, opts)
    _echo_result(result)
    if missing := result.info.get("missing_predictions"):
        count = len(missing) + result.images
        click.echo(
            f"warning: {len(missing)} of {count} ground-truth images have no prediction "
            f"(first: {printable(missing[0])}); the metrics cover {result.images}"
        )
    if opts.get("photometric"):
        assert checkpoint and data  # checked above
        _echo_photometric(result, checkpoint, data, opts)
    if json_path:
        write_json(result, json_path)
        click.echo(f"wrote: {printable(json_path)}")


def _evaluate_folders(pred_dir: str, gt_dir: str, opts: dict[str, Any]) -> Any:
    """``eval --pred DIR --gt-dir DIR``: predicted depth PNGs against sparse ground truth."""
    if opts["flip_average"]:
        raise click.UsageError("--flip-average needs a CHECKPOINT (it runs the model)")
    from ..data.camera import MAX_DEPTH
    from .lidar_eval import SparseEval, evaluate_folders

    sparse = SparseEval(
        median_scaling=opts["median_scaling"],
        max_depth=opts["max_depth"] or MAX_DEPTH,
        crop=opts["crop"],
        files=None if opts["file_list"] is None else Path(opts["file_list"]),
        strict=opts.get("strict", False),
    )
    return evaluate_folders(pred_dir, gt_dir, sparse, name=Path(pred_dir).name or "prediction")


def _echo_result(result: Any) -> None:
    """The metric tables of an evaluation (and bf16's PSNR change when it was measured)."""
    click.echo(
        f"{result.images} images; truth: {result.info.get('truth', result.info.get('gt_dir'))}"
    )
    click.echo(result.tables(), nl=False)
    if "psnr_change_vs_fp32" in result.info:
        click.echo(
            f"bf16 vs fp32 ({result.info['engine']['engine']}): PSNR "
            f"{result.info['psnr_change_vs_fp32']:+.3f} dB"
        )


def _echo_photometric(result: Any, checkpoint: str, data: str, opts: dict[str, Any]) -> None:
    """``eval --photometric``: the test PSNR under brightness and gamma changes."""
    from .photometric import checkpoint_invariance, invariance_lines

    psnr, results = checkpoint_invariance(
        checkpoint, data, opts.get("model_file"), opts.get("split") or "test"
    )
    click.echo("photometric invariance (exact truth):")
    click.echo("".join(f"  {line}\n" for line in invariance_lines(results)), nl=False)
    result.info["photometric_psnr"] = psnr


@click.command("predict")
@click.argument("checkpoint", type=click.Path())  # or a shipped name
@click.argument("images", nargs=-1, required=True)
@click.option(
    "-o",
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Folder for NAME_depth.png (16-bit, metres x 256; eval --pred reads it) and "
    "NAME_color.png; videos: NAME_depth.mp4 (and NAME_frames/ with --frames).",
)
@click.option("-r", "--recursive", is_flag=True, help="Look into subfolders (and ** in globs).")
@click.option(
    "--seg",
    multiple=True,
    type=click.Path(),
    help="Segmentation map (class-id PNG) for a gray+seg model: one per image, or one folder "
    "of NAME.png maps by image name; none: the shipped segmenter's maps.",
)
@click.option(
    "--upsample",
    type=choice(Upsample),
    default=Upsample.BILATERAL.value,
    show_default=True,
    help="How depth is brought back to the image's size.",
)
@click.option(
    "--fit",
    type=choice(Fit),
    default=Fit.STRETCH.value,
    show_default=True,
    help="An image of another aspect ratio: stretch it, crop its centre, or pad it.",
)
@click.option(
    "--cmap",
    default="jet",
    show_default=True,
    help="matplotlib colour map (near end = its top colour; jet: the paper's red near, blue far).",
)
@click.option(
    "--range",
    "value_range",
    type=click.Choice(RANGES),
    default=RANGES[0],
    show_default=True,
    help="Colour scale: fixed 0-80 m, or auto (each image's 5th-95th percentile).",
)
@click.option("--frames", is_flag=True, help="Videos: also write each frame's 16-bit depth PNG.")
@click.option("--no-colour", "no_colour", is_flag=True, help="Write the depth PNGs only.")
@click.option(
    "--format",
    "depth_format",
    type=choice(DepthFormat),
    default=DepthFormat.PNG16.value,
    show_default=True,
    help="Depth files: NAME_depth.png (16-bit, metres x 256), NAME_depth.npy (float32 "
    "metres) or both.",
)
@click.option(
    "--strict", is_flag=True, help="Undecodable video frames are an error, not a warning."
)
@model_file_option
@engine_option
@precision_option
@device_option
@random_weights_option
@threads_option
@reports_errors
def predict_command(checkpoint: str, images: tuple[str, ...], out: str, **opts: Any) -> None:
    """Predict depth for IMAGES (files, folders, globs, videos; any size) with a CHECKPOINT.

    \b
    spdnnc predict runs/demo/best.pt photo.jpg photos/ 'shots/*.png' clip.mp4 -o preds
    spdnnc eval --pred preds --gt-dir truth/      (preds/NAME_depth.png vs truth/NAME.png)
    """
    from ..data.colour import lut
    from .predict import PredictOptions
    from .sources import engine_for_work, expand

    set_threads(opts["threads"])
    lut(opts["cmap"])  # an unknown colour map or a missing input fails before the model loads
    sources = expand(images, opts["recursive"], Path(out))
    videos = sum(s.video for s in sources)  # the first progress line, before the slow loading
    shown = printable(checkpoint)[:200]
    counts = f"{len(sources) - videos} image(s), {videos} video(s)"
    click.echo(f"predict: {counts}; loading {shown} ...", err=True)
    from .session import engine_for, load, run_predict  # torch: ~4 s, after the first line

    loaded = load([checkpoint], opts["model_file"], opts["random_weights"])
    chosen = engine_for_work(opts["engine"], sources)  # auto: torch for a few images
    engine = engine_for(loaded, chosen, opts["precision"], opts["device"], opts["threads"], True)
    segmenter = _segmenter(opts) if loaded.channels == 2 and not opts["seg"] else None
    options = PredictOptions(
        upsample=opts["upsample"],
        fit=opts["fit"],
        cmap=opts["cmap"],
        range=opts["value_range"],
        colour=not opts["no_colour"],
        format=opts["depth_format"],
        strict=opts["strict"],
    )
    run_predict(
        loaded,
        engine,
        sources,
        opts["seg"],
        Path(out),
        options,
        keep_frames=opts["frames"],
        echo=echo,
        segmenter=segmenter,
    )


def _segmenter(opts: dict[str, Any]) -> Any:
    """The shipped segmenter on the torch engine, for a gray+seg model given no --seg."""
    from .segment import Segmenter, check_segmenter, shipped_segmenter_path
    from .session import engine_for, load

    path = shipped_segmenter_path()
    click.echo(f"predict: no --seg; segmenting with {path.stem} first", err=True)
    loaded = load([str(path)], None, False)
    check_segmenter(loaded)
    engine = engine_for(loaded, "torch", "fp32", opts["device"], opts["threads"])
    return Segmenter(engine, loaded.size, path.stem)


def commands() -> list[click.Command]:
    """The wing's commands, for the top-level CLI."""
    return [eval_command, predict_command, *bench_cli.commands()]
