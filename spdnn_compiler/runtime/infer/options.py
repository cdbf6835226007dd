"""The inference commands' options: their value lists, each declared once, and one pydantic model
per command (:class:`EvalOptions`, :class:`PredictRunOptions`, :class:`BenchOptions`,
:class:`ExportOptions`) whose fields make the command's click parameters (:mod:`.clifields`)."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

import click
from pydantic import BaseModel, ConfigDict, Field

from ..data.choices import RANGES, SPLITS
from ..model.config import Device, Precision
from ..options import parse_batches, parse_size
from .clifields import Cli, OneOf, PathKind
from .engines import AUTO, CHOICES, SMALL_WORK

FIXED_PRECISIONS = tuple(p.value for p in Precision if p is not Precision.AUTO)  # no auto here
ALL = "all"  # spdnnc bench --engine all: every registered engine


class Truth(StrEnum):
    """What an evaluation scores against: exact depth, the LIDAR-like sparse depth, or the
    post-processed stereo target."""

    EXACT = "exact"
    LIDAR = "lidar"
    STEREO = "stereo"


class Fit(StrEnum):
    """An image of another aspect ratio than the model's: stretched, centre-cropped or padded."""

    STRETCH = "stretch"
    CROP = "crop"
    PAD = "pad"


class Upsample(StrEnum):
    """How depth is brought back to the image's size."""

    BILATERAL = "bilateral"
    BILINEAR = "bilinear"


class DepthFormat(StrEnum):
    """predict's depth files: 16-bit PNG (metres x 256), float32 .npy (metres), or both."""

    PNG16 = "png16"
    NPY = "npy"
    BOTH = "both"


class Crop(StrEnum):
    """eval --pred's crop of each map: Garg's or Eigen's (monodepth2's fractions)."""

    GARG = "garg"
    EIGEN = "eigen"


class Clock(StrEnum):
    """bench's clock: wall time, or one thread's process CPU time."""

    WALL = "wall"
    CPU = "cpu"


def parse_precisions(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    """``--precision fp32,bf16``."""
    found = tuple(v.strip() for v in value.split(",") if v.strip())
    if not found or any(v not in FIXED_PRECISIONS for v in found):
        raise click.BadParameter("expected fp32, bf16 or fp32,bf16", ctx, param)
    return found


# The fields several commands share, each declared once.
Checkpoint = Annotated[str, Cli(argument=True, path=PathKind.ANY)]  # or a shipped name
ModelFile = Annotated[
    str | None,
    Cli(flags=("--model",), path=PathKind.FILE),
    Field(description="The model file of a checkpoint of a hand-written model."),
]
Engine = Annotated[
    str,
    OneOf(CHOICES),
    Field(
        description="Inference engine; auto: the first installed of openvino, onnxruntime, "
        "torch that runs the device and precision (torch on CUDA; openvino or torch for bf16); "
        f"predict and eval run a job of at most {SMALL_WORK:,} images (no video) on torch."
    ),
]
FixedPrecision = Annotated[
    str,
    OneOf(FIXED_PRECISIONS),
    Field(
        description="Inference precision; bf16 only on CPUs with AMX or AVX-512 BF16 (or bf16 "
        "GPUs)."
    ),
]
Where = Annotated[
    Device, Field(description="Where to run: cpu, cuda, or auto (CUDA when available).")
]
RandomWeights = Annotated[
    bool,
    Field(
        description="Allow a model without trained weights (spec files or a model.py): its "
        "output is noise."
    ),
]
Threads = Annotated[
    int | None, Field(ge=1, le=1024, description="torch (and engine) intra-op threads.")
]
JsonFile = Annotated[str | None, Cli(flags=("--json",), path=PathKind.FILE)]
Folder = Annotated[str | None, Cli(path=PathKind.DIR)]


class CommandOptions(BaseModel):
    """A command's parsed options (immutable; no others)."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class EvalOptions(CommandOptions):
    """``spdnnc eval``."""

    checkpoint: Checkpoint | None = None
    data: Folder = Field(None, description="Data folder to evaluate on.")
    split: Annotated[str, OneOf(SPLITS)] = "test"
    truth: Truth = Field(
        Truth.EXACT,
        description="Ground truth: exact depth, the LIDAR-like sparse depth, or the "
        "post-processed stereo target.",
    )
    pred_dir: Annotated[str | None, Cli(flags=("--pred",), path=PathKind.DIR)] = Field(
        None,
        description="Instead of a checkpoint: a folder of predicted 16-bit depth PNGs "
        "(NAME.png or predict's NAME_depth.png).",
    )
    gt_dir: Folder = Field(
        None,
        description="With --pred: the ground-truth depth PNGs (NAME.png, read recursively; "
        "'spdnnc data lidar' writes KITTI's sparse LIDAR maps).",
    )
    max_depth: float | None = Field(
        None,
        ge=1.0,
        le=255.0,
        description="With --pred: cap of the ground truth counted and of the prediction "
        "(metres) [80].",
    )
    crop: Crop | None = Field(
        None,
        description="With --pred: score only the Garg or Eigen crop of each map (monodepth2's "
        "fractions).",
    )
    file_list: Annotated[str | None, Cli(flags=("--files",), path=PathKind.FILE)] = Field(
        None,
        description="With --pred: score only these frames: lines 'FOLDER FRAME l|r' (the Eigen "
        "split's test_files.txt) or one name per line.",
    )
    median_scaling: bool = Field(
        False,
        description="Scale each prediction by median(gt) / median(pred) before the KITTI metrics.",
    )
    flip_average: bool = Field(
        False,
        description="Average each prediction with the mirrored prediction of the mirrored image "
        "(monodepth2's post-processing; twice the cost).",
    )
    model_file: ModelFile = None
    batch_size: int = Field(8, ge=1, le=65_536)
    engine: Engine = AUTO
    precision: FixedPrecision = Precision.FP32.value
    device: Where = Device.AUTO
    random_weights: RandomWeights = False
    photometric: bool = Field(
        False,
        description="Also report the test PSNR under brightness x0.6 and x1.4 and gamma 0.7 and "
        "1.4 (a model that reads geometry keeps it within 0.5 dB).",
    )
    strict: bool = Field(
        False, description="With --pred: a ground truth without a prediction is an error."
    )
    json_path: JsonFile = Field(None, description="Also write the metrics as JSON.")
    threads: Threads = None


class PredictRunOptions(CommandOptions):
    """``spdnnc predict`` (how each prediction is drawn: :meth:`.cli.drawing`)."""

    checkpoint: Checkpoint
    images: Annotated[tuple[str, ...], Cli(argument=True)]
    out: Annotated[str, Cli(flags=("-o", "--out"), path=PathKind.DIR)] = Field(
        description="Folder for NAME_depth.png (16-bit, metres x 256; eval --pred reads it) and "
        "NAME_color.png; videos: NAME_depth.mp4 (and NAME_frames/ with --frames)."
    )
    recursive: Annotated[bool, Cli(flags=("-r", "--recursive"))] = Field(
        False, description="Look into subfolders (and ** in globs)."
    )
    seg: Annotated[tuple[str, ...], Cli(path=PathKind.ANY, multiple=True)] = Field(
        (),
        description="Segmentation map (class-id PNG) for a gray+seg model: one per image, or "
        "one folder of NAME.png maps by image name; none: the shipped segmenter's maps.",
    )
    upsample: Upsample = Field(
        Upsample.BILATERAL, description="How depth is brought back to the image's size."
    )
    fit: Fit = Field(
        Fit.STRETCH,
        description="An image of another aspect ratio: stretch it, crop its centre, or pad it.",
    )
    cmap: str = Field(
        "jet",
        description="matplotlib colour map (near end = its top colour; jet: the paper's red "
        "near, blue far).",
    )
    value_range: Annotated[str, OneOf(RANGES), Cli(flags=("--range",))] = Field(
        RANGES[0],
        description="Colour scale: fixed 0-80 m, or auto (each image's 5th-95th percentile).",
    )
    frames: bool = Field(False, description="Videos: also write each frame's 16-bit depth PNG.")
    no_colour: bool = Field(False, description="Write the depth PNGs only.")
    depth_format: Annotated[DepthFormat, Cli(flags=("--format",))] = Field(
        DepthFormat.PNG16,
        description="Depth files: NAME_depth.png (16-bit, metres x 256), NAME_depth.npy "
        "(float32 metres) or both.",
    )
    strict: bool = Field(False, description="Undecodable video frames are an error, not a warning.")
    model_file: ModelFile = None
    engine: Engine = AUTO
    precision: FixedPrecision = Precision.FP32.value
    device: Where = Device.AUTO
    random_weights: RandomWeights = False
    threads: Threads = None


class BenchOptions(CommandOptions):
    """``spdnnc bench``."""

    model: Annotated[tuple[str, ...], Cli(argument=True)]
    size: Annotated[tuple[int, int] | None, Cli(parse=parse_size)] = Field(
        None, description="Input HxW (default: the model's, e.g. 80x264)."
    )
    batches: Annotated[tuple[int, ...], Cli(flags=("--batch",), parse=parse_batches)] = Field(
        (1, 8), description="Batch sizes, comma-separated."
    )
    threads: Threads = None
    engine_names: Annotated[
        tuple[str, ...], OneOf((ALL, *CHOICES)), Cli(flags=("--engine",), multiple=True)
    ] = Field(
        (),
        description="Engines to time (repeatable; default all installed; torch: eager and folded).",
    )
    precisions: Annotated[
        tuple[str, ...],
        OneOf(FIXED_PRECISIONS),
        Cli(flags=("--precision",), parse=parse_precisions),
    ] = Field(
        (Precision.FP32.value,),
        description="fp32, bf16 or fp32,bf16 (bf16 only where the CPU has it).",
    )
    clock: Clock = Field(
        Clock.WALL,
        description="wall clock, or cpu: one thread timed by process CPU time (stable on a "
        "busy machine).",
    )
    device: Where = Device.AUTO
    train: bool = Field(False, description="Also time training steps (samples/s).")
    train_models: Annotated[int, Cli(flags=("--seeds",))] = Field(
        1,
        ge=1,
        le=64,
        description="With --train: K models stepped in turn, as train --seeds K (per model and "
        "in all).",
    )
    use_compile: Annotated[bool, Cli(flags=("--compile",))] = Field(
        False, description="Also time torch.compile."
    )
    repeats: int = Field(10, ge=1, le=10_000)
    model_file: ModelFile = None
    json_path: JsonFile = Field(
        None, description="Also write the run (meta, records, warnings) as JSON."
    )


class ExportOptions(CommandOptions):
    """``spdnnc export``."""

    checkpoint: Checkpoint
    output: Annotated[str, Cli(flags=("-o", "--output"), path=PathKind.FILE)] = Field(
        description="ONNX file to write (dynamic batch axis)."
    )
    model_file: ModelFile = None
    device: Where = Device.AUTO
