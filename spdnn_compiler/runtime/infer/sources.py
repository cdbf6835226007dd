"""What ``spdnnc predict`` reads: image files, folders (``--recursive``), globs and videos.

Each source gets an output *name*: the file's stem, or its path below the folder that was named
(without the suffix) for files found in a folder, so ``predict photos/ -o out --recursive``
writes ``out/trip1/img_depth.png`` for ``photos/trip1/img.jpg``. Videos are recognised by their
suffix. Two sources with the same output name are refused before anything runs.
"""

from __future__ import annotations

import glob
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import DataError, Location
from .predict import Geometry, Predictor, read_image

IMAGE_SUFFIXES = frozenset(
    ".png .jpg .jpeg .bmp .tif .tiff .webp .pgm .ppm .pbm .pnm .jp2 .exr .hdr".split()
)
VIDEO_SUFFIXES = frozenset(".mp4 .avi .mov .mkv .webm .m4v .mpg .mpeg .wmv .flv".split())
MAX_SOURCES = 1_000_000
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


def _folder(root: Path, recursive: bool) -> list[Source]:
    found = sorted(root.rglob("*") if recursive else root.iterdir())
    sources = []
    for path in found:
        kind = _kind(path)
        if kind is not None and path.is_file():
            relative = path.relative_to(root).with_suffix("")
            sources.append(Source(path, relative.as_posix(), kind))
    if not sources:
        how = " (recursively)" if recursive else " (add --recursive for subfolders)"
        raise DataError(f"no images or videos in the folder{how}", Location(str(root)))
    return sources


def _pattern(pattern: str, recursive: bool) -> list[Source]:
    matches = sorted(glob.glob(pattern, recursive=recursive))
    files = [Path(m) for m in matches if Path(m).is_file()]
    if not files:
        raise DataError("no file matches the pattern", Location(pattern))
    return [Source(p, p.stem, bool(_kind(p))) for p in files]


def expand(arguments: Sequence[str], recursive: bool = False) -> list[Source]:
    """The sources named by files, folders and glob patterns, in order; duplicates refused."""
    sources: list[Source] = []
    for argument in arguments:
        path = Path(argument)
        if path.is_dir():
            sources += _folder(path, recursive)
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
    from ..data.io import read_labels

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
    from .engines import finite

    for i, output in predictor.engine.stream(inputs()):
        _, geometry, fitted, gray = pending.pop(i)
        depth = predictor.finish(finite(output, str(sources[i].path)), gray, geometry, fitted)
        done(sources[i], predictor.write(depth, out / sources[i].name))
