"""``spdnnc data lidar ROOT -o OUT``: KITTI Velodyne scans to the depth benchmark's sparse PNGs.

Two layouts are read (:func:`find_frames`):

- **raw**: ``<date>/<drive>_sync/velodyne_points/data/NNNNNNNNNN.bin`` with the date folder's
  ``calib_cam_to_cam.txt`` (``P_rect_02``, ``R_rect_00``, ``S_rect_02``) and
  ``calib_velo_to_cam.txt`` (``R``, ``T``); the image is ``<drive>_sync/image_02/data/`` (PNG
  or JPEG). ROOT may be the folder holding the date folders, a date folder or a drive.
- **object**: ``training/velodyne/NNNNNN.bin`` with ``training/calib/NNNNNN.txt`` (``P2``,
  ``R0_rect``, ``Tr_velo_to_cam``) and the image ``training/image_2/NNNNNN.png``; ROOT may be
  the folder holding ``training/`` or ``training/`` itself. A ``data synth --velodyne`` folder
  is one (``velodyne/``, ``calib/`` and ``image_2/`` named by the sample, ``000000_10``).

Each frame's map is written at ``OUT/<the image's path below ROOT>.png`` (16-bit, metres x 256,
0 = no point; :mod:`.velodyne` has the projection), at the image's size: read from the image's
header, or ``S_rect_02`` when the image is absent (raw layout only).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ...errors import DataError, Location
from ...fileio import refuse_aliases
from ..workers import imap_progress
from .io import image_size, write_png16
from .velodyne import VeloCalib, project, read_object_calib, read_raw_calib, read_scan
from .walk import Budget, walk_dirs

RAW_CALIB = ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt")
RAW_SCANS = ("velodyne_points", "data")
RAW_IMAGE = ("image_02", "data")
OBJECT_SCANS, OBJECT_CALIB, OBJECT_IMAGE = "velodyne", "calib", "image_2"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
MAX_FRAMES = 1_000_000
LAYOUT_HINT = (
    "expected the KITTI raw layout (<date>/<drive>_sync/velodyne_points/data/*.bin beside "
    "<date>/calib_cam_to_cam.txt and calib_velo_to_cam.txt) or the object layout "
    "(training/velodyne/*.bin, training/calib/*.txt, training/image_2/)"
)


@dataclass(frozen=True)
class ScanFrame:
    """One scan to project: its calibration files, its camera image and the output's name."""

    layout: Literal["raw", "object"]
    scan: Path
    calib: tuple[Path, ...]  # raw: (cam_to_cam, velo_to_cam); object: (the frame's file,)
    image: Path  # the camera image (it may be absent)
    key: str  # the image's path below ROOT without suffix, "/"-separated

    def calibration(self) -> VeloCalib:
        """The frame's Velodyne-to-image calibration (DataError at the file:line of a bad one)."""
        if self.layout == "raw":
            return read_raw_calib(self.calib[0], self.calib[1])
        return read_object_calib(self.calib[0])

    def size(self, calib: VeloCalib) -> tuple[int, int]:
        """(H, W) of the camera image: its header, else the calib's ``S_rect_02``."""
        if self.image.exists():
            size = image_size(self.image)
            if calib.image_size is not None and calib.image_size != size:
                raise DataError(
                    f"the image is {size[1]}x{size[0]} but the calibration's S_rect_02 says "
                    f"{calib.image_size[1]}x{calib.image_size[0]}: its projection matrix is for "
                    "the original size",
                    Location(str(self.image)),
                    hint="keep the images at their original size",
                )
            return size
        if calib.image_size is None:
            raise DataError(
                "the camera image is missing and the calibration gives no image size",
                Location(str(self.image)),
                hint="put the frame's image_2 PNG beside the scan",
            )
        return calib.image_size


def _image(folder: Path, stem: str) -> Path:
    """The image ``folder/stem`` with the first suffix that exists (PNG if none does)."""
    for suffix in IMAGE_SUFFIXES:
        if (folder / f"{stem}{suffix}").exists():
            return folder / f"{stem}{suffix}"
    return folder / f"{stem}.png"


def _key(image: Path, top: Path) -> str:
    """The output name of an image: its path below ``top`` without suffix."""
    return image.relative_to(top).with_suffix("").as_posix()


def _scans(folder: Path) -> list[Path]:
    """The ``*.bin`` files of a scan folder, sorted; DataError past ``MAX_FRAMES``."""
    scans = sorted(p for p in folder.glob("*.bin") if not p.name.startswith("."))
    if len(scans) > MAX_FRAMES:
        raise DataError(f"more than {MAX_FRAMES:,} scans", Location(str(folder)))
    return scans


def _object_frames(root: Path, top: Path) -> list[ScanFrame]:
    """The object layout below ``top`` (``velodyne/``, ``calib/``, ``image_2/``)."""
    frames = []
    for scan in _scans(top / OBJECT_SCANS):
        image = _image(top / OBJECT_IMAGE, scan.stem)
        key = _key(image, root)
        calib = (top / OBJECT_CALIB / f"{scan.stem}.txt",)
        frames.append(ScanFrame("object", scan, calib, image, key))
    return frames


def _raw_frames(root: Path) -> list[ScanFrame]:
    """Every ``<drive>/velodyne_points/data`` folder below ``root`` (links followed, each real
    folder once), each with its date folder's calibration."""
    frames = []
    for folder in walk_dirs(root, Budget(str(root)), hidden=False):
        if (folder.parent.name, folder.name) != RAW_SCANS:
            continue
        drive = folder.parent.parent
        date = drive.parent
        for scan in _scans(folder):
            image = _image(drive.joinpath(*RAW_IMAGE), scan.stem)
            key = _key(image, root if image.is_relative_to(root) else date)
            calib = tuple(date / name for name in RAW_CALIB)
            frames.append(ScanFrame("raw", scan, calib, image, key))
        if len(frames) > MAX_FRAMES:
            raise DataError(f"more than {MAX_FRAMES:,} scans", Location(str(root)))
    return frames


def find_frames(root: Path) -> list[ScanFrame]:
    """The scans of a KITTI raw or object folder (see the module's docstring); DataError when
    ``root`` is neither or holds no scan."""
    root = Path(root)
    if not root.is_dir():
        raise DataError("folder not found", Location(str(root)), hint=LAYOUT_HINT)
    for top in (root, root / "training"):
        if (top / OBJECT_SCANS).is_dir():
            frames = _object_frames(root, top)
            break
    else:
        frames = _raw_frames(root)
    if not frames:
        raise DataError("no Velodyne scan (*.bin) found", Location(str(root)), hint=LAYOUT_HINT)
    return frames


def frame_depth(frame: ScanFrame) -> np.ndarray:
    """The sparse depth map (H,W) float32 of one frame at its camera image's size."""
    calib = frame.calibration()
    return project(read_scan(frame.scan), calib.matrix(), frame.size(calib))


def write_frame(job: tuple[ScanFrame, Path]) -> int:
    """Project one frame and write its PNG under ``out``; returns its pixels with a point."""
    frame, out = job
    depth = frame_depth(frame)
    path = out / f"{frame.key}.png"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"cannot create the folder ({exc.strerror})", Location(str(path))) from None
    write_png16(path, depth)
    return int((depth > 0).sum())


def write_ground_truth(
    root: Path, out: Path, jobs: int = 1, desc: str | None = None
) -> tuple[int, int]:
    """Write every frame's map of ``root`` under ``out``; (frames, pixels with a point)."""
    root, out = Path(root), Path(out)
    frames = find_frames(root)
    refuse_aliases(out, [root], "output folder")  # never over, or into, the data read
    jobs_list = [(frame, out) for frame in frames]
    pixels = sum(imap_progress(write_frame, jobs_list, jobs, desc, len(frames), unit="scan"))
    return len(frames), pixels
