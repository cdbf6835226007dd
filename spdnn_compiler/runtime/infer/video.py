"""Depth for a video (OpenCV): a colour-coded depth video, plus optional 16-bit depth frames.

``<name>_depth.mp4`` (MPEG-4 part 2, the input's frame rate, the colour map and its bar) and,
with ``--frames``, ``<name>_frames/<index:06d>_depth.png`` (metres x 256, what ``eval --pred``
reads). Frames are streamed through the engine (an async queue with OpenVINO).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import DataError, Location, OutputError
from ..data.inputs import to_unit
from ..data.io import write_png16
from .engines import finite
from .predict import DEPTH_SUFFIX, Predictor

MAX_FRAMES = 1_000_000
MAX_PIXELS = 64 * 1024 * 1024  # per frame
FOURCC = "mp4v"


def _open(path: Path) -> Any:
    import cv2

    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DataError(
            "cannot open the video (corrupt, or a codec OpenCV lacks)", Location(str(path))
        )
    width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
    height = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    if width * height > MAX_PIXELS:
        capture.release()
        raise DataError(f"video frames of {width}x{height} are too large", Location(str(path)))
    return capture


def frames(path: Path) -> Iterator[np.ndarray]:
    """The video's frames as float32 gray in [0, 1] (H,W), at most MAX_FRAMES."""
    import cv2

    capture = _open(path)
    try:
        for _ in range(MAX_FRAMES):
            ok, frame = capture.read()
            if not ok:
                return
            if frame.ndim == 3:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            yield to_unit(frame)
    finally:
        capture.release()


def frame_rate(path: Path) -> float:
    """Frames per second as the container says (25 when it says nothing usable)."""
    import cv2

    capture = _open(path)
    fps = float(capture.get(cv2.CAP_PROP_FPS))
    capture.release()
    return fps if np.isfinite(fps) and 0 < fps <= 1000 else 25.0


class _Writer:
    """The depth video, opened at the first frame (its size is known then)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = path, fps
        self.writer: Any = None

    def add(self, rgb: np.ndarray) -> None:
        import cv2

        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fourcc = cv2.VideoWriter.fourcc(*FOURCC)
            size = (rgb.shape[1], rgb.shape[0])
            self.writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, size)
            if not self.writer.isOpened():
                raise OutputError("cannot write the depth video", Location(str(self.path)))
        self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()


def predict_video(
    predictor: Predictor,
    path: Path,
    base: Path,
    keep_frames: bool,
    tick: Callable[[], None] | None = None,
) -> list[Path]:
    """Predict every frame of a video; returns the files written."""
    if predictor.channels != 1:
        raise DataError("a gray + segmentation model cannot take a video", Location(str(path)))
    video = base.with_name(base.name + "_depth.mp4")
    folder = base.with_name(base.name + "_frames")
    writer = _Writer(video, frame_rate(path))
    pending: dict[int, tuple[np.ndarray, Any, tuple[int, int]]] = {}

    def inputs() -> Iterator[tuple[int, np.ndarray]]:
        for i, gray in enumerate(frames(path)):
            x, geometry, fitted = predictor.prepare(gray, None, f"{path} frame {i}")
            pending[i] = (gray, geometry, fitted)
            yield i, x

    count = 0
    try:
        for i, output in predictor.engine.stream(inputs()):
            gray, geometry, fitted = pending.pop(i)
            depth = predictor.finish(finite(output, f"{path} frame {i}"), gray, geometry, fitted)
            writer.add(predictor.coloured(depth))
            if keep_frames:
                folder.mkdir(parents=True, exist_ok=True)
                write_png16(folder / f"{i:06d}{DEPTH_SUFFIX}", depth)
            count += 1
            if tick is not None:
                tick()
    finally:
        writer.close()
    if count == 0:
        raise DataError("the video has no frame OpenCV can read", Location(str(path)))
    return [video, folder] if keep_frames else [video]
