"""The inference commands' shared options, each built from its value list's one declaration."""

from __future__ import annotations

from enum import StrEnum

import click

from ..model.config import Precision
from .engines import AUTO, CHOICES

FIXED_PRECISIONS = tuple(p.value for p in Precision if p is not Precision.AUTO)  # no auto here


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


def choice(values: type[StrEnum]) -> click.Choice:
    """A click choice of an enum's values (its one declaration)."""
    return click.Choice([v.value for v in values])


engine_option = click.option(
    "--engine",
    type=click.Choice(CHOICES),
    default=AUTO,
    show_default=True,
    help="Inference engine; auto: the fastest installed (openvino, onnxruntime, torch; "
    "torch on CUDA).",
)
precision_option = click.option(
    "--precision",
    type=click.Choice(FIXED_PRECISIONS),
    default=Precision.FP32.value,
    show_default=True,
    help="Inference precision; bf16 only on CPUs with AMX or AVX-512 BF16 (or bf16 GPUs).",
)


def parse_precisions(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    """``--precision fp32,bf16``."""
    found = tuple(v.strip() for v in value.split(",") if v.strip())
    if not found or any(v not in FIXED_PRECISIONS for v in found):
        raise click.BadParameter("expected fp32, bf16 or fp32,bf16", ctx, param)
    return found
