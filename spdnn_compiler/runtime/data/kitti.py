"""Readers (and the calibration writer) for the real KITTI layouts.

Stereo 2015: ``training/image_2``, ``image_3``, ``disp_occ_0``, ``disp_noc_0`` (``000000_10.png``)
and ``calib_cam_to_cam/000000.txt`` (``P_rect_02``/``P_rect_03`` lines).
Stereo 2012: ``training/colored_0``/``colored_1`` (or gray ``image_0``/``image_1``), ``disp_occ``,
``disp_noc`` and ``calib/000000.txt`` (``P0``..``P3`` lines).
Depth: ``<drive>/proj_depth/groundtruth/image_02/0000000005.png`` with the raw image at
``<raw>/<date>/<drive>/image_02/data/0000000005.png``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import DataError, Location
from ...fileio import read_bounded
from . import layout as L
from .io import atomic_write_text, read_png16

MAX_CALIB_BYTES = 1 << 20
ROAD_HEIGHT_KEY, PITCH_KEY = "camera_height_m", "pitch_deg"  # synth rig pose lines


@dataclass(frozen=True)
class StereoCalib:
    """Focal length (px), baseline (m) and principal point of a rectified pair."""

    focal: float
    baseline: float
    cx: float
    cy: float


@dataclass(frozen=True)
class CalibFile:
    """A parsed KITTI ``key: v1 v2 ...`` calibration file, with the line of every key."""

    path: Path
    values: dict[str, np.ndarray]  # the keys whose values are all numbers
    lines: dict[str, tuple[int, str]]  # every key: (1-based line number, the line's text)

    def matrix(self, keys: tuple[str, ...], shape: tuple[int, int]) -> np.ndarray:
        """The first of ``keys`` present, as a finite float64 matrix of ``shape``; DataError at
        its ``file:line`` when it is not numbers, has another size or is not finite."""
        for key in keys:
            if key not in self.lines:
                continue
            number, text = self.lines[key]
            where = Location(str(self.path), number, text=text)
            count = shape[0] * shape[1]
            values = self.values.get(key)
            if values is None or values.size != count:
                raise DataError(f"{key} must be {count} numbers", where)
            if not np.isfinite(values).all():
                raise DataError(f"{key} must be finite numbers", where)
            return values.reshape(shape)
        raise DataError(f"calibration lacks {' or '.join(keys)}", Location(str(self.path)))


def read_calib(path: Path) -> CalibFile:
    """Parse a KITTI calibration file (bounded to ``MAX_CALIB_BYTES``); a line without ``:`` is a
    DataError at its ``file:line``; a key whose values are not numbers (``calib_time``) is kept
    in ``lines`` only."""
    path = Path(path)
    if not path.exists():  # a dangling symlink too
        raise DataError("calibration file not found", Location(str(path)))
    text = read_bounded(path, MAX_CALIB_BYTES, "the calibration file").decode(errors="replace")
    values: dict[str, np.ndarray] = {}
    lines: dict[str, tuple[int, str]] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        if ":" not in line:
            if line.strip():
                raise DataError(
                    "not a KITTI calibration line (expected 'key: values')",
                    Location(str(path), number, text=line),
                )
            continue
        key, _, value = line.partition(":")
        key = key.strip()
        lines[key] = (number, line)
        values.pop(key, None)
        try:
            values[key] = np.array([float(v) for v in value.split()], dtype=np.float64)
        except ValueError:
            continue  # calib_time and other text fields
    return CalibFile(path, values, lines)


def parse_calib(path: Path) -> dict[str, np.ndarray]:
    """Parse a KITTI ``key: v1 v2 ...`` calibration file; non-numeric values are skipped."""
    return read_calib(path).values


def _projection(values: dict[str, np.ndarray], keys: tuple[str, ...], path: Path) -> np.ndarray:
    """The first of ``keys`` present, as a 3x4 matrix; DataError naming the file otherwise."""
    for key in keys:
        if key in values:
            if values[key].size != 12:
                raise DataError(f"{key} must have 12 numbers", Location(str(path)))
            return values[key].reshape(3, 4)
    raise DataError(f"calibration lacks {' or '.join(keys)}", Location(str(path)))


def read_stereo_calib(path: Path, cameras: tuple[int, int] = (2, 3)) -> StereoCalib:
    """Focal = P_left[0,0]; baseline = (P_left[0,3] - P_right[0,3]) / focal (metres)."""
    values = parse_calib(Path(path))
    left = _projection(values, (f"P_rect_0{cameras[0]}", f"P{cameras[0]}"), Path(path))
    right = _projection(values, (f"P_rect_0{cameras[1]}", f"P{cameras[1]}"), Path(path))
    if not (np.isfinite(left).all() and np.isfinite(right).all()):
        raise DataError("the projection matrices must be finite numbers", Location(str(path)))
    focal = float(left[0, 0])
    if focal <= 0:
        raise DataError("focal length must be positive", Location(str(path)))
    baseline = float(left[0, 3] - right[0, 3]) / focal
    if baseline <= 0:
        raise DataError(
            f"the baseline must be positive, got {baseline:g} m (left and right swapped?)",
            Location(str(path)),
        )
    return StereoCalib(focal=focal, baseline=baseline, cx=float(left[0, 2]), cy=float(left[1, 2]))


def read_rig_pose(path: Path) -> tuple[float, float] | None:
    """(camera height m, pitch degrees) of a synth calibration file; None if it has neither
    (a real KITTI file). DataError for a malformed one."""
    values = parse_calib(Path(path))
    if ROAD_HEIGHT_KEY not in values and PITCH_KEY not in values:
        return None
    try:
        (height,) = values.get(ROAD_HEIGHT_KEY, np.array([np.nan]))
        (pitch,) = values.get(PITCH_KEY, np.array([0.0]))
    except ValueError:
        raise DataError(
            f"{ROAD_HEIGHT_KEY} and {PITCH_KEY} take one number each", Location(str(path))
        ) from None
    if not (np.isfinite(height) and height > 0 and np.isfinite(pitch) and abs(pitch) < 45):
        raise DataError(
            f"the camera height must be positive and |pitch| < 45 deg, got {height:g} m and "
            f"{pitch:g} deg",
            Location(str(path)),
        )
    return float(height), float(pitch)


def _p_line(key: str, focal: float, cx: float, cy: float, tx: float) -> str:
    """One ``P_rect_0X`` line in KITTI's number format."""
    numbers = [focal, 0.0, cx, tx, 0.0, focal, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return f"{key}: " + " ".join(f"{n:.6e}" for n in numbers)


def calib_text(
    focal: float,
    baseline: float,
    cx: float,
    cy: float,
    size: tuple[int, int],
    camera_height: float | None = None,
    pitch_deg: float | None = None,
) -> str:
    """A ``calib_cam_to_cam`` file (rectified part) for a rig with the left camera at the origin.

    ``camera_height`` (m above the road) and ``pitch_deg`` (+ = looking down), when given, are
    written as ``camera_height_m`` / ``pitch_deg`` lines (synth only; KITTI has none).
    """
    height, width = size
    lines = [
        "calib_time: synthetic",
        f"S_rect_02: {float(width):.6e} {float(height):.6e}",
        "R_rect_02: " + " ".join(f"{v:.6e}" for v in np.eye(3).ravel()),
        _p_line("P_rect_02", focal, cx, cy, 0.0),
        f"S_rect_03: {float(width):.6e} {float(height):.6e}",
        "R_rect_03: " + " ".join(f"{v:.6e}" for v in np.eye(3).ravel()),
        # P_rect_03[0,3] = -f·B: the right camera sits B metres to the right.
        _p_line("P_rect_03", focal, cx, cy, -focal * baseline),
    ]
    if camera_height is not None:
        lines.append(f"{ROAD_HEIGHT_KEY}: {camera_height:.6e}")
    if pitch_deg is not None:
        lines.append(f"{PITCH_KEY}: {pitch_deg:.6e}")
    return "\n".join(lines) + "\n"


def write_calib(path: Path, calib: StereoCalib, size: tuple[int, int]) -> None:
    """Atomically write a KITTI-2015-style ``calib_cam_to_cam`` file."""
    atomic_write_text(Path(path), calib_text(calib.focal, calib.baseline, calib.cx, calib.cy, size))


@dataclass(frozen=True)
class StereoSample:
    """One KITTI stereo frame: image paths, optional ground-truth paths and calibration path."""

    name: str
    left: Path
    right: Path
    disp_occ: Path | None
    disp_noc: Path | None
    calib: Path | None


class KittiStereo:
    """KITTI stereo 2012 or 2015 ``training``/``testing`` folder (or the folder holding it)."""

    def __init__(self, root: Path, version: int | None = None, frame: str = L.FRAME) -> None:
        root = Path(root)
        if (root / L.TRAINING).is_dir() and not has_stereo_images(root):
            root = root / L.TRAINING
        if not root.is_dir():
            raise DataError("KITTI stereo folder not found", Location(str(root)))
        self.root = root
        self.version = version or (2015 if (root / L.LEFT).is_dir() else 2012)
        if self.version == 2015:
            left, right, occ, noc = L.LEFT, L.RIGHT, L.DISP_OCC, L.DISP_NOC
            self.calib_dir, self.cameras = root / L.CALIB, (2, 3)
        elif self.version == 2012:
            colored = (root / L.LEFT_2012_COLOUR).is_dir()
            left, right = (
                (L.LEFT_2012_COLOUR, L.RIGHT_2012_COLOUR)
                if colored
                else (L.LEFT_2012_GRAY, L.RIGHT_2012_GRAY)
            )
            occ, noc = L.DISP_OCC_2012, L.DISP_NOC_2012
            self.calib_dir, self.cameras = root / L.CALIB_2012, ((2, 3) if colored else (0, 1))
        else:
            raise DataError(f"unknown KITTI stereo version {self.version}", Location(str(root)))
        self.left_folder, self.disp_folders = left, (occ, noc)
        if not (root / left).is_dir():
            raise DataError(
                f"no {left}/ folder: not a KITTI stereo {self.version} layout",
                Location(str(root)),
                hint="pass the folder that holds image_2/ (2015) or colored_0/ (2012)",
            )
        self.samples: list[StereoSample] = []
        for path in sorted((root / left).glob(f"*_{frame}.png")):
            name = path.stem
            occ_path, noc_path = root / occ / path.name, root / noc / path.name
            calib_path = self.calib_dir / L.calib_name(name)
            self.samples.append(
                StereoSample(
                    name=name,
                    left=path,
                    right=root / right / path.name,
                    disp_occ=occ_path if occ_path.exists() else None,
                    disp_noc=noc_path if noc_path.exists() else None,
                    calib=calib_path if calib_path.exists() else None,
                )
            )

    def __len__(self) -> int:
        return len(self.samples)

    def calib(self, sample: StereoSample) -> StereoCalib:
        """Focal and baseline of ``sample`` from its calibration file."""
        if sample.calib is None:
            raise DataError(
                "no calibration file for this frame", Location(str(self.calib_dir / sample.name))
            )
        return read_stereo_calib(sample.calib, self.cameras)

    def disparity(self, sample: StereoSample, occluded: bool = True) -> np.ndarray:
        """Ground-truth disparity (px, float32, 0 = invalid): ``disp_occ`` or ``disp_noc``."""
        path = sample.disp_occ if occluded else sample.disp_noc
        if path is None:
            kind = "disp_occ" if occluded else "disp_noc"
            raise DataError(f"no {kind} ground truth for this frame", Location(str(sample.left)))
        return read_png16(path)


def has_stereo_images(root: Path) -> bool:
    """True if ``root`` itself holds one of the KITTI image folders."""
    return any((root / name).is_dir() for name in L.LEFT_IMAGE_FOLDERS)


@dataclass(frozen=True)
class DepthSample:
    """One KITTI depth frame: ground-truth depth path and (if found) the raw image path."""

    drive: str
    camera: str
    frame: str
    depth: Path
    image: Path | None


class KittiDepth:
    """KITTI depth (``<drive>/proj_depth/groundtruth/image_0X/*.png``, metres·256, 0 = invalid)."""

    def __init__(self, root: Path, raw_root: Path | None = None) -> None:
        root = Path(root)
        if not root.is_dir():
            raise DataError("KITTI depth folder not found", Location(str(root)))
        self.root = root
        self.samples: list[DepthSample] = []
        for path in sorted(root.glob("**/proj_depth/groundtruth/image_0[0-3]/*.png")):
            camera = path.parent.name
            drive_dir = path.parents[3]
            drive = drive_dir.name
            candidates = [drive_dir / camera / "data" / path.name]
            if raw_root is not None:
                candidates.insert(
                    0, Path(raw_root) / drive[:10] / drive / camera / "data" / path.name
                )
            image = next((c for c in candidates if c.exists()), None)
            self.samples.append(DepthSample(drive, camera, path.stem, path, image))
        if not self.samples:
            raise DataError(
                "no proj_depth/groundtruth/image_0X/*.png files found",
                Location(str(root)),
                hint="pass the folder with the <drive>_sync/ folders (train/ or val/)",
            )

    def __len__(self) -> int:
        return len(self.samples)

    def depth(self, index: int) -> np.ndarray:
        """Ground-truth depth (m, float32, 0 = invalid) of sample ``index``."""
        return read_png16(self.samples[index].depth)
