"""Depth for a video (OpenCV): a colour-coded depth video, plus optional 16-bit depth frames.

``<name>_depth.mp4`` (MPEG-4 part 2, the input's frame rate, the colour map and its bar) and,
with ``--frames``, ``<name>_frames/<index:06d>_depth.png`` (metres x 256, what ``eval --pred``
reads). Frames are streamed through the engine (an async queue with OpenVINO).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ...errors import DataError, Location, OutputError
from ...fileio import output_target
from ..data.inputs import to_unit
from ..data.io import write_png16
from .engines.base import finite
from .predict import DEPTH_SUFFIX, Predictor

MAX_FRAMES = 1_000_000
MAX_PIXELS = 64 * 1024 * 1024  # per frame
MAX_SKIPPED = 1000  # undecodable frames in a row before the rest of a video is given up
FOURCC = "mp4v"


def _open(path: Path) -> Any:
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


class Frames:
    """The video's frames as float32 gray in [0, 1] (H,W), at most MAX_FRAMES.

    A frame that cannot be decoded (a corrupt stretch) is skipped while the container promises
    more frames (``declared``), up to :data:`MAX_SKIPPED` in a row; :meth:`lost` says how many
    of the promised frames were never read."""

    def __init__(self, path: Path) -> None:
        self.path, self.read, self.declared = path, 0, 0

    def __iter__(self) -> Iterator[np.ndarray]:
        capture = _open(self.path)
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        self.declared = int(count) if np.isfinite(count) and 0 < count <= MAX_FRAMES else 0
        failed = 0  # failed reads in a row
        try:
            for index in range(MAX_FRAMES):
                ok, frame = capture.read()
                if not ok:
                    failed += 1
                    if index + 1 >= self.declared or failed > MAX_SKIPPED:
                        return
                    continue
                failed = 0
                if frame.ndim == 3:
                    frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
                self.read += 1
                yield to_unit(frame)
        finally:
            capture.release()

    def lost(self) -> int:
        """How many of the frames the container promises were never decoded."""
        return max(0, self.declared - self.read)


def frames(path: Path) -> Iterator[np.ndarray]:
    """The video's frames (see :class:`Frames`)."""
    return iter(Frames(path))


def frame_count(path: Path) -> int | None:
    """How many frames the container declares (None when it says nothing usable)."""
    capture = _open(path)
    count = float(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    capture.release()
    return int(count) if np.isfinite(count) and 0 < count <= MAX_FRAMES else None


def frame_rate(path: Path) -> float:
    """Frames per second as the container says (25 when it says nothing usable)."""
    capture = _open(path)
    fps = float(capture.get(cv2.CAP_PROP_FPS))
    capture.release()
    return fps if np.isfinite(fps) and 0 < fps <= 1000 else 25.0


def video_outputs(base: Path, keep_frames: bool) -> list[Path]:
    """The files a video at ``base`` writes: ``NAME_depth.mp4`` (and the ``NAME_frames`` folder)."""
    video = base.with_name(base.name + "_depth.mp4")
    return [video, base.with_name(base.name + "_frames")] if keep_frames else [video]


def check_video_outputs(base: Path, keep_frames: bool) -> None:
    """OutputError, before any frame is read, unless the video's outputs can be written: the
    video through :func:`fileio.output_target` (a FIFO or a device there is refused, never
    opened) and the frames folder a folder or nothing yet."""
    paths = video_outputs(base, keep_frames)
    output_target(paths[0])
    if keep_frames and (paths[1].exists() or paths[1].is_symlink()) and not paths[1].is_dir():
        raise OutputError(
            "cannot write the depth frames here: it exists and is not a folder",
            Location(str(paths[1])),
            hint="move the file away, or drop --frames",
        )


class _Writer:
    """The depth video, opened at the first frame (its size is known then), written to a
    temporary name beside the target and renamed over it only when complete."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = output_target(path), fps
        self.writer: Any = None
        self.tmp: Path | None = None

    def add(self, rgb: np.ndarray) -> None:
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            prefix = f".{self.path.name[:40]}."
            fd, name = tempfile.mkstemp(prefix=prefix, suffix=".tmp.mp4", dir=self.path.parent)
            os.close(fd)
            self.tmp = Path(name)
            fourcc = cv2.VideoWriter.fourcc(*FOURCC)
            size = (rgb.shape[1], rgb.shape[0])
            self.writer = cv2.VideoWriter(name, fourcc, self.fps, size)
            if not self.writer.isOpened():
                raise OutputError("cannot write the depth video", Location(str(self.path)))
        self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def close(self, keep: bool) -> None:
        """Finish the file; rename it into place when ``keep``, else remove it."""
        if self.writer is not None:
            self.writer.release()
        if self.tmp is None:
            return
        try:
            if keep:
                os.chmod(self.tmp, 0o666 & ~_umask())
                os.replace(self.tmp, self.path)
        except OSError as exc:
            raise OutputError(f"cannot write: {exc.strerror}", Location(str(self.path))) from None
        finally:
            self.tmp.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def predict_video(
    predictor: Predictor,
    path: Path,
    base: Path,
    keep_frames: bool,
    tick: Callable[[], None] | None = None,
) -> tuple[list[Path], str | None]:
    """Predict every frame of a video; returns the files written and how many frames of the
    container's count could not be decoded (skipped; with ``--strict`` an error)."""
    if predictor.channels != 1:
        raise DataError("a gray + segmentation model cannot take a video", Location(str(path)))
    check_video_outputs(base, keep_frames)
    outputs = video_outputs(base, keep_frames)
    writer = _Writer(outputs[0], frame_rate(path))
    pending: dict[int, tuple[np.ndarray, Any, tuple[int, int]]] = {}
    source = Frames(path)

    def inputs() -> Iterator[tuple[int, np.ndarray]]:
        for i, gray in enumerate(source):
            x, geometry, fitted = predictor.prepare(gray, None, f"{path} frame {i}")
            pending[i] = (gray, geometry, fitted)
            yield i, x

    count, complete = 0, False
    try:
        for i, output in predictor.engine.stream(inputs()):
            gray, geometry, fitted = pending.pop(i)
            depth = predictor.finish(finite(output, f"{path} frame {i}"), gray, geometry, fitted)
            writer.add(predictor.coloured(depth))
            if keep_frames:
                write_png16(outputs[1] / f"{i:06d}{DEPTH_SUFFIX}", depth)
            count += 1
            if tick is not None:
                tick()
        complete = count > 0 and not (predictor.options.strict and source.lost())
    finally:
        writer.close(keep=complete)
    if count == 0:
        raise DataError("the video has no frame OpenCV can read", Location(str(path)))
    if not complete:  # --strict: a video with undecodable frames is an error, nothing kept
        hint = "drop --strict to predict the frames that decode"
        raise DataError(lost_frames(source), Location(str(path)), hint=hint)
    return outputs, lost_frames(source) if source.lost() else None


def lost_frames(source: Frames) -> str:
    """The frames a video lost, in words."""
    lost, declared = source.lost(), source.declared
    return (
        f"{lost} of the {declared} frames the container declares could not be decoded "
        "(a corrupt stretch?) and were skipped"
    )
