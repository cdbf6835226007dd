"""``spdnnc predict``: depth for any image, at the image's own size.

The image (8- or 16-bit, gray or colour, any size) is brought to the model's input size, the
predicted depth is brought back to the image's size by joint bilateral upsampling guided by the
image (``bilinear`` for plain interpolation), and two PNGs are written per image: the 16-bit
depth (metres x 256, the KITTI encoding) and a colour-coded map (red near, blue far, one fixed
0-80 m scale for every image) with a colour bar.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ...errors import DataError, Location
from ..data.camera import MAX_DEPTH
from ..data.classes import NUM_CLASSES
from ..data.io import write_png, write_png16

BAR_WIDTH = 48  # pixels of the colour bar beside each colour map


def read_image(path: Path) -> np.ndarray:
    """Any 8- or 16-bit image as float32 gray in [0, 1] (H,W)."""
    import cv2

    from ..data.io import _read_raw

    image = _read_raw(path, cv2.IMREAD_UNCHANGED)
    if image.dtype not in (np.uint8, np.uint16):
        raise DataError(
            f"unsupported image type {image.dtype} (expected 8- or 16-bit)", Location(str(path))
        )
    scale = 255.0 if image.dtype == np.uint8 else 65535.0
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return image.astype(np.float32) / np.float32(scale)


def model_input(gray: np.ndarray, seg: np.ndarray | None, size: tuple[int, int]) -> torch.Tensor:
    """(1, C, H, W) at the model's size: area-averaged gray, nearest-neighbour class ids."""
    import cv2

    h, w = size
    channels = [cv2.resize(gray, (w, h), interpolation=cv2.INTER_AREA)]
    if seg is not None:
        small = cv2.resize(seg, (w, h), interpolation=cv2.INTER_NEAREST)
        channels.append(small.astype(np.float32) / (NUM_CLASSES - 1))
    return torch.from_numpy(np.stack(channels)[None])


def upsample(depth: np.ndarray, guide: np.ndarray, method: str) -> np.ndarray:
    """Depth (h,w) brought to the guide image's (H,W): bilinear, or joint bilateral."""
    import cv2

    height, width = guide.shape
    up = cv2.resize(depth, (width, height), interpolation=cv2.INTER_LINEAR)
    if method == "bilinear" or up.shape == depth.shape:
        return up
    # Edges of the depth follow the image's edges: filter the bilinear depth with range weights
    # from the full-resolution image (Kopf et al.'s joint bilateral upsampling, one pass).
    scale = max(height / depth.shape[0], width / depth.shape[1])
    diameter = int(2 * round(scale) + 1)
    return cv2.ximgproc.jointBilateralFilter(
        guide.astype(np.float32), up.astype(np.float32), diameter, 0.1, max(scale, 1.0)
    )


def colour_map(depth: np.ndarray, max_depth: float = MAX_DEPTH) -> np.ndarray:
    """Red near, blue far on a fixed [0, max_depth] scale, plus a labelled colour bar (RGB)."""
    import cv2

    nearness = 1.0 - np.clip(depth / max_depth, 0, 1)  # jet: low = blue, high = red
    coloured = cv2.applyColorMap((nearness * 255).astype(np.uint8), cv2.COLORMAP_JET)
    height = depth.shape[0]
    ramp = np.linspace(1.0, 0.0, height)[:, None].repeat(BAR_WIDTH // 2, axis=1)
    bar = np.full((height, BAR_WIDTH, 3), 255, np.uint8)
    bar[:, : BAR_WIDTH // 2] = cv2.applyColorMap((ramp * 255).astype(np.uint8), cv2.COLORMAP_JET)
    font = cv2.FONT_HERSHEY_PLAIN
    for metres in (0, max_depth / 2, max_depth):
        y = int(np.clip(metres / max_depth * (height - 1), 8, height - 2))
        cv2.putText(bar, f"{metres:g}", (BAR_WIDTH // 2 + 1, y), font, 0.7, (0, 0, 0), 1)
    rgb = np.concatenate([coloured, bar], axis=1)
    return cv2.cvtColor(rgb, cv2.COLOR_BGR2RGB)


def predict_image(
    model: torch.nn.Module,
    image: Path,
    seg: Path | None,
    size: tuple[int, int],
    out: Path,
    method: str,
) -> tuple[Path, Path]:
    """Predict one image and write ``<stem>_depth.png`` and ``<stem>_color.png`` into ``out``."""
    from ..data.io import read_labels

    gray = read_image(image)
    labels = read_labels(seg) if seg is not None else None
    with torch.inference_mode():
        pred = model(model_input(gray, labels, size))[0, 0].float().clamp(0, 1).numpy()
    depth = upsample(pred * MAX_DEPTH, gray, method)  # metres at the image's size
    depth = np.clip(depth, 1.0 / 256, MAX_DEPTH)  # a prediction is never "invalid" (0)
    depth_path, colour_path = out / f"{image.stem}_depth.png", out / f"{image.stem}_color.png"
    write_png16(depth_path, depth)
    write_png(colour_path, colour_map(depth))
    return depth_path, colour_path
