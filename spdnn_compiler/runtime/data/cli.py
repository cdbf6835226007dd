"""Click commands of the data side: ``spdnnc data synth|lidar|targets|stats`` and ``spdnnc
stereo``. ``spdnnc data labels`` predicts with a model, so it is the training wing's
(``train/labels_cli.py``), added to this group by ``runtime/cli.py``.

Late imports: every command imports its pipeline module (numpy, cv2, skimage; the worker pool's
multiprocessing) when it runs: the CLI loads this module on start-up, and ``spdnnc --help``
must not pay their ~0.5 s.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from ...clitools import reports_errors
from ...errors import DataError, Location
from ...fileio import output_target
from .choices import SPLITS
from .limits import MAX_COUNT, MAX_DISP, MAX_SEED, MAX_SIZE, MIN_SIZE, SYNTH_VERSIONS


def _size(ctx: click.Context, param: click.Parameter, text: str) -> tuple[int, int]:
    """Parse ``HxW`` (e.g. 160x528) within ``MIN_SIZE`` .. ``MAX_SIZE`` (an option callback)."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(
            f"expected HxW such as 160x528, got '{text[:40]}'", ctx=ctx, param=param
        ) from None
    (h_lo, w_lo), (h_hi, w_hi) = MIN_SIZE, MAX_SIZE
    if h < h_lo or w < w_lo:
        raise click.BadParameter(f"size {text[:40]} is too small (at least {h_lo}x{w_lo})")
    if h > h_hi or w > w_hi:
        raise click.BadParameter(f"size {text[:40]} is too large (at most {h_hi}x{w_hi})")
    return h, w


def _jobs(value: int | None) -> int:
    """Worker processes: the given number capped at the pool's limit (with a note), or every
    CPU this process may use."""
    from ..workers import check_jobs

    return check_jobs(value, note=lambda text: click.echo(f"note: {text}", err=True))


def _multiple_of_16(ctx: click.Context, param: click.Parameter, value: int | None) -> int | None:
    """SGBM needs a disparity range that is a multiple of 16."""
    if value is not None and value % 16:
        raise click.BadParameter("must be a multiple of 16", ctx=ctx, param=param)
    return value


jobs_option = click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes, at most 2 per CPU [default: all CPUs].",
)
skip_bad_option = click.option(
    "--skip-bad",
    is_flag=True,
    help="Skip (and count) samples with missing or corrupt files instead of failing.",
)
max_disp_option = click.option(
    "--max-disp",
    type=click.IntRange(min=16, max=MAX_DISP),
    default=None,
    callback=_multiple_of_16,
    help="SGBM disparity range, a multiple of 16 [default: 12% of the width, e.g. 64].",
)


@click.group("data", context_settings={"help_option_names": ["-h", "--help"]})
def data_group() -> None:
    """Synthetic KITTI-like data sets, stereo targets, their quality and predicted labels.

    \b
    spdnnc data synth --out data/synth --count 1000   render scenes (KITTI 2015 layout)
    spdnnc data targets data/synth                    SGBM raw + post targets, LIDAR-like GT
    spdnnc data stats data/synth                      target quality against the exact depth
    spdnnc data targets data_scene_flow/training      the same on a real KITTI stereo folder
    spdnnc data lidar kitti_raw -o depth              Velodyne scans to sparse depth PNGs
    spdnnc data labels data/synth -o data/predicted   a segmenter's labels, for gray+seg
    """


@data_group.command("synth")
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Output folder (created). Re-running with the same options resumes it.",
)
@click.option(
    "--count",
    type=click.IntRange(min=1, max=MAX_COUNT),
    required=True,
    help=f"Number of stereo samples to render (at most {MAX_COUNT:,}).",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0, max=MAX_SEED),
    default=0,
    show_default=True,
    help="Seed: sample i is drawn from its own (seed, i) stream; same seed, same bytes, and no "
    "scene of one seed is one of another's.",
)
@click.option(
    "--synth-version",
    "version",
    type=click.Choice([str(v) for v in SYNTH_VERSIONS]),
    default=None,
    help=f"Synthesiser version [default: a resumed folder's own, else {SYNTH_VERSIONS[-1]}]. 4: "
    "streets, plazas and facades with KITTI-sized objects to 80 m under skies of every "
    "brightness; 3: version 2's world; 2 reproduces folders made before version 3 byte for byte "
    "(sample i drawn from seed + i, so nearby seeds share scenes).",
)
@click.option(
    "--size",
    "size",
    default="160x528",
    show_default=True,
    metavar="HxW",
    callback=_size,
    help=f"Render size HxW, from {MIN_SIZE[0]}x{MIN_SIZE[1]} to {MAX_SIZE[0]}x{MAX_SIZE[1]}; the "
    "KITTI rig (f = 721.5 px at 1242 px) is scaled to it.",
)
@click.option(
    "--velodyne",
    is_flag=True,
    help="Also write a simulated 64-beam Velodyne scan and its calibration per sample "
    "(velodyne/, calib/: the KITTI object layout) for 'spdnnc data lidar'.",
)
@jobs_option
@reports_errors
def synth_command(
    out: Path,
    count: int,
    seed: int,
    version: str | None,
    size: tuple[int, int],
    velodyne: bool,
    jobs: int | None,
) -> None:
    """Render COUNT road scenes: left/right views, exact depth and disparity, semantic labels."""
    from .synth import generate

    workers = _jobs(jobs)
    start = time.perf_counter()
    number = None if version is None else int(version)
    written = generate(
        out, count, seed, size, workers, desc="synth", velodyne=velodyne, version=number
    )
    rate = count / max(time.perf_counter() - start, 1e-9)
    click.echo(
        f"{out}: {written} samples written, {count - written} already there ({rate:.1f} samples/s)"
    )


@data_group.command("lidar")
@click.argument("root", metavar="ROOT", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "-o",
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Output folder: OUT/<the image's path below ROOT>.png, 16-bit, metres x 256, 0 = none.",
)
@jobs_option
@reports_errors
def lidar_command(root: Path, out: Path, jobs: int | None) -> None:
    """Project KITTI Velodyne scans into camera 2: the depth benchmark's sparse 16-bit PNGs.

    \b
    ROOT is KITTI raw (<date>/<drive>_sync/velodyne_points/data/*.bin with the date folder's
    calib_cam_to_cam.txt and calib_velo_to_cam.txt) or the object layout (training/velodyne,
    training/calib, training/image_2; also 'data synth --velodyne' folders). The nearest point
    wins each pixel; points behind the camera are dropped. Score predictions against it with
    'spdnnc eval --pred PRED --gt-dir OUT'.
    """
    from .lidar import write_ground_truth

    frames, pixels = write_ground_truth(root, out, _jobs(jobs), desc="lidar")
    each = pixels / frames
    click.echo(f"{out}: {frames} depth maps written, {each:.0f} pixels with a point each")


@data_group.command("targets")
@click.argument("root", metavar="DIR", type=click.Path(file_okay=False, path_type=Path))
@max_disp_option
@skip_bad_option
@jobs_option
@reports_errors
def targets_command(root: Path, max_disp: int | None, skip_bad: bool, jobs: int | None) -> None:
    """Write disp_raw/ and disp_post/ (SGBM, post-processed) and, on synth folders, lidar/.

    DIR is a 'data synth' folder or a real KITTI stereo 2012/2015 folder (image_2/, image_3/,
    calib_cam_to_cam/ ...), whose disp_occ_0/ already is the sparse LIDAR ground truth.
    """
    from .sources import open_source
    from .targets import make_dataset_targets

    workers = _jobs(jobs)
    counts = make_dataset_targets(open_source(root), max_disp, skip_bad, workers, desc="targets")
    click.echo(
        f"{root}: {counts['written']} written, {counts['kept']} already there, "
        f"{counts['skipped']} skipped (bad input)"
    )


@data_group.command("stats")
@click.argument("root", metavar="DIR", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--split",
    type=click.Choice(SPLITS),
    default=None,
    help="Only this split [default: all samples].",
)
@skip_bad_option
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the figures to this JSON file.",
)
@reports_errors
def stats_command(root: Path, split: str | None, skip_bad: bool, json_out: Path | None) -> None:
    """Coverage, bad-2.0, D1 and Abs Rel of the raw and post targets against the ground truth,
    and per split the depth-brightness shortcut: the Pearson correlation of the true depth
    (clipped to 80 m) and the gray image over valid pixels, and its partial given the row.

    The ground truth is the exact disparity (synth) or KITTI's sparse disp_occ_0 (real KITTI
    stereo folders, whose split is a seeded 70/20/10 one of the sorted frame names).
    """
    from .io import atomic_write_json
    from .sources import open_source
    from .stats import dataset_quality, format_report, report_figures, shortcut_figures

    if json_out is not None:  # a device, FIFO or folder is refused before the work
        output_target(json_out)
    report = dataset_quality(open_source(root), split, skip_bad, desc="stats")
    if report.samples == 0:  # a table of zeros would read as perfect targets
        raise DataError(
            f"no usable sample ({len(report.skipped)} skipped as bad input)",
            Location(str(root)),
            hint="run without --skip-bad to see the first bad file",
        )
    click.echo(format_report(report))
    if json_out is not None:
        figures = report_figures(report)
        atomic_write_json(
            json_out,
            {
                "samples": report.samples,
                "skipped": report.skipped,
                "targets": figures,
                "depth_brightness": shortcut_figures(report.shortcut),
            },
        )


@click.command("stereo", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("left", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("right", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--out",
    "out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output disparity PNG (KITTI 16-bit: px·256, 0 = invalid).",
)
@click.option(
    "--post",
    is_flag=True,
    help="Post-process: right matcher, left-right check, WLS filter, hole filling (dense output).",
)
@max_disp_option
@click.option(
    "--colour",
    is_flag=True,
    help="Also write OUT_color.png: the disparity colour-coded (red near).",
)
@reports_errors
def stereo_command(
    left: Path, right: Path, out: Path, post: bool, max_disp: int | None, colour: bool
) -> None:
    """Disparity of a rectified LEFT/RIGHT pair with OpenCV StereoSGBM.

    Without --post: the raw SGBM map, with holes (0) where matching fails, including the left
    max-disparity columns. With --post: a dense, edge-preserving map. The output is always a
    KITTI 16-bit PNG (disparity × 256, 0 = invalid).
    """
    from .io import write_png16
    from .stereo import match_files

    if out.suffix.lower() != ".png":
        raise click.BadParameter(
            f"'{out}' must end in .png: disparity maps are KITTI 16-bit PNGs", param_hint="-o"
        )
    match = match_files(left, right, post, max_disp)
    write_png16(out, match.disparity)
    if colour:
        from .colour import colour_disparity
        from .io import write_png

        coloured = out.with_name(out.stem + "_color.png")
        write_png(coloured, colour_disparity(match.disparity, match.max_disp))
        click.echo(f"{coloured}: colour-coded disparity (red near, blue far)")
    height, width = match.disparity.shape
    click.echo(
        f"{out}: {width}x{height}, max disparity {match.max_disp}, {match.covered_pct:.1f}% covered"
    )
    if match.covered_pct < 1.0:
        click.echo(
            "note: almost no pixel matched; the views must be a rectified pair of textured "
            "photos (left first), with disparities below --max-disp",
            err=True,
        )
