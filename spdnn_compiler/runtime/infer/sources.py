"""What ``spdnnc predict`` reads: image files, folders (``--recursive``), globs and videos.

Each source gets an output *name*: the file's stem, or its path below the folder that was named
(without the suffix) for files found in a folder, so ``predict photos/ -o out --recursive``
writes ``out/trip1/img_depth.png`` for ``photos/trip1/img.jpg``. Videos are recognised by their
suffix. Two sources with the same output name are refused before anything runs.

predict never reads what it writes: folders and globs skip files named as its outputs
(``*_depth.png``, ``*_color.png``, ``*_depth.npy``, ``*_depth.mp4``) and the output folder
when it lies inside a folder being read, so ``predict m photos -o photos`` run twice predicts the
same photos. :func:`check_outputs` then refuses, before anything runs, an output that would
replace an input, that cannot be written (a folder, a FIFO, a device, a link loop: the one gate
:func:`fileio.output_target`), or whose name is longer than the file system allows.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from ...errors import DataError, Location, OutputError, clip, printable
from ...fileio import output_target, resolved
from ..data.inputs import MAX_UPSCALE
from ..data.io import read_labels
from ..data.walk import glob_paths, walk_files
from .engines import SMALL_WORK, by_work
from .engines.base import finite
from .predict import Geometry, PredictOptions, Predictor, is_own_output, read_image
from .video import check_video_outputs, frame_count, predict_video, video_outputs

IMAGE_SUFFIXES = frozenset(
    ".png .jpg .jpeg .bmp .tif .tiff .webp .pgm .ppm .pbm .pnm .jp2 .exr .hdr".split()
)
VIDEO_SUFFIXES = frozenset(".mp4 .avi .mov .mkv .webm .m4v .mpg .mpeg .wmv .flv".split())
MAX_SOURCES = 1_000_000
__all__ = [  # SMALL_WORK is the registry's (.engines), named here beside engine_for_work
    "SMALL_WORK",
    "Source",
    "Work",
    "check_outputs",
    "engine_for_work",
    "expand",
    "job_images",
    "job_work",
    "predict_all",
    "predict_images",
]
GLOB_CHARS = frozenset("*?[")


@dataclass(frozen=True)
class Source:
    """One input: an image or a video, and the name its outputs take."""

    path: Path
    name: str  # relative, without suffix, "/"-separated
    video: bool


def _kind(path: Path) -> bool | None:
    """True for a video, False for an image, None for neither (by suffix)."""
    suffix = path.suffix.lower()
    if suffix in VIDEO_SUFFIXES:
        return True
    return False if suffix in IMAGE_SUFFIXES else None


def _skipped(path: Path, out: Path | None) -> bool:
    """A file predict wrote (by its name), or one inside the output folder ``out``."""
    return is_own_output(path) or (out is not None and resolved(path).is_relative_to(out))


def _folder(root: Path, recursive: bool, out: Path | None = None) -> list[Source]:
    found = walk_files(root, recursive)  # links followed, each real folder once, bounded
    # the output folder is skipped when it is inside the folder read, not when it is that folder
    inner = out if out is not None and out != resolved(root) else None
    sources = []
    for path in found:
        kind = _kind(path)
        if kind is not None and path.is_file() and not _skipped(path, inner):
            relative = path.relative_to(root).with_suffix("")
            sources.append(Source(path, relative.as_posix(), kind))
    if not sources:
        how = " (recursively)" if recursive else " (add --recursive for subfolders)"
        hint = _own_hint(sum(_kind(p) is not None and _skipped(p, inner) for p in found))
        raise DataError(f"no images or videos in the folder{how}", Location(str(root)), hint=hint)
    return sources


def _own_hint(skipped: int) -> str | None:
    """Why files that are there were not read (None when none were skipped)."""
    if not skipped:
        return None
    return (
        f"{skipped} file(s) named as predict's own outputs (*_depth.png, *_color.png, "
        "*_depth.npy, *_depth.mp4) or inside the -o folder are never read as inputs"
    )


def _pattern(pattern: str, recursive: bool) -> list[Source]:
    matches = glob_paths(pattern, recursive)  # glob.glob with a visited set and caps
    files = [Path(m) for m in matches if Path(m).is_file() and not is_own_output(Path(m))]
    if not files:
        hint = _own_hint(sum(is_own_output(Path(m)) for m in matches))
        raise DataError("no file matches the pattern", Location(pattern), hint=hint)
    return [Source(p, p.stem, bool(_kind(p))) for p in files]


def expand(
    arguments: Sequence[str], recursive: bool = False, out: Path | None = None
) -> list[Source]:
    """The sources named by files, folders and glob patterns, in order; duplicates refused;
    predict's own outputs (and the output folder ``out``) skipped in folders and globs."""
    sources: list[Source] = []
    inner = resolved(out) if out is not None else None
    for argument in arguments:
        path = Path(argument)
        if path.is_dir():
            sources += _folder(path, recursive, inner)
        elif not path.exists() and GLOB_CHARS & set(argument):
            sources += _pattern(argument, recursive)
        elif path.exists() and not path.is_file():
            raise DataError("not a regular file (a device, FIFO or socket?)", Location(argument))
        elif not path.exists():
            raise DataError("file not found", Location(argument))
        else:
            sources.append(Source(path, path.stem, bool(_kind(path))))
        if len(sources) > MAX_SOURCES:
            raise DataError(f"more than {MAX_SOURCES:,} inputs", Location(argument))
    seen: dict[str, Path] = {}
    unique: dict[Path, Source] = {}
    for source in sources:  # the same file named twice (a folder and a glob) runs once
        unique.setdefault(source.path.resolve(), source)
    sources = list(unique.values())
    for source in sources:
        key = source.name.lower()
        if key in seen:
            raise DataError(
                f"two inputs would write the same output name {source.name!r}: "
                f"{seen[key]} and {source.path}",
                Location(str(source.path)),
                hint="rename one, or predict them into different -o folders",
            )
        seen[key] = source.path
    return sources


def job_images(sources: Sequence[Source]) -> int | None:
    """The images a job runs through the engine: the sources' count, or None with a video
    (its frames are many)."""
    return None if any(s.video for s in sources) else len(sources)


class Work(NamedTuple):
    """A predict job's engine (:func:`engine_for_work`) and its images (:func:`job_images`)."""

    engine: str
    images: int | None


def job_work(engine: str, sources: Sequence[Source], exported: bool = False) -> Work:
    """The engine predict's sources run on and their images, counted once: the engine is
    :func:`.engines.by_work` of :func:`job_images`."""
    images = job_images(sources)
    return Work(by_work(engine, images, exported), images)


def engine_for_work(engine: str, sources: Sequence[Source], exported: bool = False) -> str:
    """:func:`.engines.by_work` of predict's sources (:func:`job_work`'s engine): ``auto`` is
    torch for at most :data:`SMALL_WORK` images (:data:`CACHED_WORK` when the model's export is
    cached) and no video; a named engine is kept."""
    return job_work(engine, sources, exported).engine


Prepared = tuple[np.ndarray, Geometry, tuple[int, int], np.ndarray]


def predict_images(
    predictor: Predictor,
    sources: Sequence[Source],
    segs: Sequence[Path | None],
    out: Path,
    done: Callable[[Source, list[Path]], None],
) -> None:
    """Predict image sources as one stream (reading and writing overlap an async engine); a
    single image goes the latency path (:meth:`Predictor.depth`)."""
    if len(sources) == 1:
        labels = read_labels(segs[0]) if segs[0] is not None else None
        gray = read_image(sources[0].path)
        depth = predictor.depth(gray, labels, str(sources[0].path))
        done(sources[0], predictor.write(depth, out / sources[0].name))
        return

    def inputs() -> Iterator[tuple[int, np.ndarray]]:
        for i, (source, seg) in enumerate(zip(sources, segs, strict=True)):
            gray = read_image(source.path)
            labels = read_labels(seg) if seg is not None else None
            x, geometry, fitted = predictor.prepare(gray, labels, str(source.path))
            pending[i] = (x, geometry, fitted, gray)
            yield i, x

    pending: dict[int, Prepared] = {}
    for i, output in predictor.engine.stream(inputs()):
        _, geometry, fitted, gray = pending.pop(i)
        depth = predictor.finish(finite(output, str(sources[i].path)), gray, geometry, fitted)
        done(sources[i], predictor.write(depth, out / sources[i].name))


def check_outputs(
    sources: Sequence[Source],
    segs: Sequence[str],
    out: Path,
    options: PredictOptions,
    keep_frames: bool,
) -> None:
    """Refuse, before anything runs, an output that is one of the inputs (links followed), that
    cannot be written, or whose name the file system cannot hold."""
    inputs = {resolved(s.path): s.path for s in sources}
    inputs.update({resolved(seg): Path(seg) for seg in segs})
    limit = _name_max(out)
    for source in sources:
        base = out / source.name
        paths = video_outputs(base, keep_frames) if source.video else options.names(base)
        for path in paths:
            if len(path.name.encode("utf-8", "surrogateescape")) > limit:
                raise OutputError(
                    f"the output name is longer than the file system allows ({limit} bytes)",
                    Location(clip(str(path), 200)),
                    hint=f"rename the input {clip(str(source.path), 120)}",
                )
            if resolved(path) in inputs:
                raise OutputError(
                    f"the output would replace the input {clip(str(inputs[resolved(path)]), 200)}",
                    Location(str(path)),
                    hint="predict into another -o folder",
                )
        if source.video:
            check_video_outputs(base, keep_frames)
        else:
            for path in paths:
                output_target(path)


def _name_max(folder: Path) -> int:
    """The longest file name (bytes) the file system of ``folder`` (or its nearest existing
    parent) takes; 255 when it does not say."""
    probe = resolved(folder)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    try:
        return int(os.pathconf(probe, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def _shown(source: Source, paths: Sequence[Path]) -> str:
    """``input: output, output`` with control characters in the names escaped."""
    return printable(f"{source.path}: {', '.join(str(p) for p in paths)}")


def predict_all(
    predictor: Predictor,
    sources: Sequence[Source],
    segs: Sequence[str],
    out: Path,
    keep_frames: bool,
    echo: Callable[[str], None],
) -> int:
    """Predict every source (images as one stream, then each video) with progress bars, naming
    each input and its outputs; returns the files written. A video's undecodable frames are
    a warning with their count (``--strict``: an error)."""
    images = [s for s in sources if not s.video]
    written = 0
    with tqdm(total=len(images), unit="image", disable=None, leave=False) as bar:

        def done(source: Source, paths: list[Path]) -> None:
            nonlocal written
            written += len(paths)
            bar.update(1)
            echo(_shown(source, paths))

        seg_paths = [Path(s) for s in segs] if segs else [None] * len(images)
        predict_images(predictor, images, seg_paths, out, done)
    for source in (s for s in sources if s.video):
        total = frame_count(source.path)  # the bar's total: the frames the container declares
        with tqdm(
            total=total, unit="frame", desc=source.path.name, disable=None, leave=False
        ) as bar:
            paths, lost = predict_video(
                predictor, source.path, out / source.name, keep_frames, lambda: bar.update(1)
            )
        written += len(paths)
        echo(_shown(source, paths))
        if lost:
            echo(printable(f"warning: {source.path}: {lost}"))
    if predictor.stretched:
        first = printable(predictor.stretched[0])
        size = predictor.size
        echo(
            f"warning: {len(predictor.stretched)} input(s) (first: {first}) differ from the "
            f"model's aspect ratio {size[1] / size[0]:.2f} by more than 10 % and "
            "were stretched; --fit crop or --fit pad keeps their geometry"
        )
    if predictor.upscaled:
        first = printable(predictor.upscaled[0])
        echo(
            f"warning: {len(predictor.upscaled)} input(s) (first: {first}) are smaller than a "
            f"quarter of the model's input {predictor.size[1]}x{predictor.size[0]} and were "
            f"enlarged more than {MAX_UPSCALE:g}x: their depth rests on few pixels"
        )
    return written
