"""Commands of the inference wing: ``spdnnc eval|predict|export|bench`` (wiring only).

Each command's parameters are the fields of its options model (:mod:`.options`).

Late imports: each command imports the modules that do its work (torch, numpy, OpenCV: the
model's loader, the evaluation, the sources and the colour maps) when it runs: the CLI loads
this module on start-up, and ``spdnnc --help`` must not pay their ~5 s (numpy alone ~0.15 s);
``predict`` and ``eval`` print their first line (on stderr) before torch loads.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from ...clitools import reports_errors
from ...errors import DataError, printable
from ...fileio import refuse_aliases
from ..options import echo, set_threads
from . import bench_cli
from .clifields import takes
from .evalrecords import CheckpointInfo, FolderInfo
from .options import EvalOptions, PredictRunOptions

if TYPE_CHECKING:
    from .evaluate import Evaluation
    from .predict import PredictOptions


@click.command("eval")
@takes(EvalOptions)
@reports_errors
def eval_command(opts: EvalOptions) -> None:
    """Evaluate a CHECKPOINT on a data split, or predicted depth PNGs against ground truth.

    \b
    spdnnc eval runs/demo/best.pt --data data/synth [--split test] [--truth exact|lidar|stereo]
    spdnnc eval --pred preds/ --gt-dir gt/          (16-bit PNGs, metres x 256, 0 = invalid)
    spdnnc eval --pred preds/ --gt-dir depth/ --crop garg --files test_files.txt --median-scaling

    Prints the paper's eight metrics on clip(depth / 80 m, 0, 1) and the KITTI metrics on
    metric depth, per image then averaged over images (definitions: docs/metrics.md). With
    --precision bf16 the run is also made in fp32 and the PSNR change is reported.
    """
    if opts.json_path:  # checked before the evaluation, never over (or into) an input
        inputs = [p for p in (opts.checkpoint, opts.data, opts.pred_dir, opts.gt_dir) if p]
        refuse_aliases(opts.json_path, inputs, "--json file")
    _check_eval(opts)
    click.echo(eval_start_line(opts), err=True)  # before torch: a log shows eval started
    set_threads(opts.threads)  # with --threads: imports torch (after the first line)
    if opts.pred_dir and opts.gt_dir:
        result = _evaluate_folders(opts.pred_dir, opts.gt_dir, opts)
    else:
        from .session import evaluate_checkpoint  # torch: seconds, after the first line

        assert opts.checkpoint and opts.data  # checked by _check_eval

        result = evaluate_checkpoint(opts.checkpoint, opts.data, opts)
    _echo_result(result)
    if isinstance(result.info, FolderInfo) and (missing := result.info.missing_predictions):
        count = len(missing) + result.images
        click.echo(
            f"warning: {len(missing)} of {count} ground-truth images have no prediction "
            f"(first: {printable(missing[0])}); the metrics cover {result.images}"
        )
    if opts.photometric:
        _echo_photometric(result, opts)
    if opts.json_path:
        from .evaluate import write_json  # late: torch, which the first progress line precedes

        write_json(result, opts.json_path)
        click.echo(f"wrote: {printable(opts.json_path)}")


def _check_eval(opts: EvalOptions) -> None:
    """The combinations of eval's options that are usage errors."""
    if opts.photometric and not (opts.checkpoint and opts.data):
        raise click.UsageError("--photometric needs a CHECKPOINT and --data DIR")
    if opts.photometric and opts.flip_average:
        raise click.UsageError("--photometric measures the single prediction: drop --flip-average")
    if opts.pred_dir or opts.gt_dir:
        if opts.checkpoint or not (opts.pred_dir and opts.gt_dir):
            raise click.UsageError(
                "give --pred DIR and --gt-dir DIR together, without a checkpoint"
            )
        if opts.flip_average:
            raise click.UsageError("--flip-average needs a CHECKPOINT (it runs the model)")
        return
    if opts.max_depth or opts.crop or opts.file_list:
        raise click.UsageError("--max-depth, --crop and --files apply to --pred DIR --gt-dir DIR")
    if not opts.checkpoint or not opts.data:
        raise click.UsageError("give a CHECKPOINT and --data DIR (or --pred and --gt-dir)")


def eval_start_line(opts: EvalOptions) -> str:
    """eval's first progress line, made before torch loads: the split's size (when its folder
    can be read; else its error comes in its turn, after the model's) and the model, or the two
    folders compared."""
    if opts.pred_dir and opts.gt_dir:
        return f"eval: {printable(opts.pred_dir)[:200]} against {printable(opts.gt_dir)[:200]} ..."
    from ..data.sources import open_source

    assert opts.checkpoint and opts.data  # checked by _check_eval
    try:
        count = f"{len(open_source(Path(opts.data)).names(opts.split))} image(s), "
    except DataError:
        count = ""
    where = f"{opts.split} split of {printable(opts.data)[:200]}"
    return f"eval: {count}{where}; loading {printable(opts.checkpoint)[:200]} ..."


def _evaluate_folders(pred_dir: str, gt_dir: str, opts: EvalOptions) -> Evaluation:
    """``eval --pred DIR --gt-dir DIR``: predicted depth PNGs against sparse ground truth."""
    from ..data.camera import MAX_DEPTH
    from .lidar_eval import SparseEval, evaluate_folders

    sparse = SparseEval(
        median_scaling=opts.median_scaling,
        max_depth=opts.max_depth or MAX_DEPTH,
        crop=opts.crop,
        files=None if opts.file_list is None else Path(opts.file_list),
        strict=opts.strict,
    )
    return evaluate_folders(pred_dir, gt_dir, sparse, name=Path(pred_dir).name or "prediction")


def _echo_result(result: Evaluation) -> None:
    """The metric tables of an evaluation (and bf16's PSNR change when it was measured)."""
    info = result.info
    click.echo(f"{result.images} images; truth: {info.shown_truth}")
    click.echo(result.tables(), nl=False)
    if isinstance(info, CheckpointInfo) and info.psnr_change_vs_fp32 is not None:
        engine = info.engine.engine if info.engine is not None else None
        click.echo(f"bf16 vs fp32 ({engine}): PSNR {info.psnr_change_vs_fp32:+.3f} dB")


def _echo_photometric(result: Evaluation, opts: EvalOptions) -> None:
    """``eval --photometric``: the test PSNR under brightness and gamma changes."""
    from .photometric import checkpoint_invariance, invariance_lines

    assert opts.checkpoint and opts.data  # checked by _check_eval
    psnr, results = checkpoint_invariance(opts.checkpoint, opts.data, opts.model_file, opts.split)
    click.echo("photometric invariance (exact truth):")
    click.echo("".join(f"  {line}\n" for line in invariance_lines(results)), nl=False)
    assert isinstance(result.info, CheckpointInfo)  # a checkpoint's (checked by _check_eval)
    result.info.photometric_psnr = psnr


@click.command("predict")
@takes(PredictRunOptions)
@reports_errors
def predict_command(opts: PredictRunOptions) -> None:
    """Predict depth for IMAGES (files, folders, globs, videos; any size) with a CHECKPOINT.

    \b
    spdnnc predict runs/demo/best.pt photo.jpg photos/ 'shots/*.png' clip.mp4 -o preds
    spdnnc eval --pred preds --gt-dir truth/      (preds/NAME_depth.png vs truth/NAME.png)
    """
    from ..data.colour import lut
    from .sources import expand, job_work

    lut(opts.cmap)  # an unknown colour map or a missing input fails before the model loads
    sources = expand(opts.images, opts.recursive, Path(opts.out))
    videos = sum(s.video for s in sources)  # the first progress line, before the slow loading
    shown = printable(opts.checkpoint)[:200]
    counts = f"{len(sources) - videos} image(s), {videos} video(s)"
    click.echo(f"predict: {counts}; loading {shown} ...", err=True)
    set_threads(opts.threads)  # with --threads: imports torch (after the first line)
    from .session import by_cache, engine_for, export_key, load, run_predict  # imports torch

    loaded = load([opts.checkpoint], opts.model_file, opts.random_weights, depth=True)
    key = export_key(loaded, opts.engine)  # the weights hashed once: the cache asked, then read
    work = job_work(opts.engine, sources, by_cache(opts.engine, key))  # auto: torch for a few
    engine = engine_for(  # a few images: the torch engine that builds quickest
        loaded, work.engine, opts.precision, opts.device, opts.threads, True, work.images, key
    )
    segmenter = _segmenter(opts, work.images) if loaded.channels == 2 and not opts.seg else None
    run_predict(
        loaded,
        engine,
        sources,
        opts.seg,
        Path(opts.out),
        drawing(opts),
        keep_frames=opts.frames,
        echo=echo,
        segmenter=segmenter,
    )


def drawing(opts: PredictRunOptions) -> PredictOptions:
    """How predict's options say each prediction is made and drawn."""
    from .predict import PredictOptions

    return PredictOptions(
        upsample=opts.upsample,
        fit=opts.fit,
        cmap=opts.cmap,
        range=opts.value_range,
        colour=not opts.no_colour,
        format=opts.depth_format,
        strict=opts.strict,
    )


def _segmenter(opts: PredictRunOptions, images: int | None) -> Any:
    """The shipped segmenter on the torch engine, for a gray+seg model given no --seg, built
    for ``images`` images (None: many)."""
    from .segment import Segmenter, check_segmenter, shipped_segmenter_path
    from .session import engine_for, load

    path = shipped_segmenter_path()
    click.echo(f"predict: no --seg; segmenting with {path.stem} first", err=True)
    loaded = load([str(path)], None, False)
    check_segmenter(loaded)
    engine = engine_for(loaded, "torch", "fp32", opts.device, opts.threads, images=images)
    return Segmenter(engine, loaded.size, path.stem)


def commands() -> list[click.Command]:
    """The wing's commands, for the top-level CLI."""
    return [eval_command, predict_command, *bench_cli.commands()]
