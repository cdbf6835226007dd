"""File I/O: atomic writes and PNG readers that name the bad file in their errors.

PNG conventions (KITTI): disparity and depth are 16-bit single-channel PNGs holding
``round(value * 256)``, with 0 meaning invalid; colour images are 8-bit RGB; labels 8-bit.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import stat
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image

from ...errors import DataError, Location, OutputError, printable
from ...fileio import read_bounded, special_kind, write_atomic

PNG16_SCALE = 256.0
PNG16_MAX = 65535
MAX_IMAGE_BYTES = 256 << 20  # KITTI's PNGs are ~1 MB
MAX_PIXELS = 1 << 26  # 67 megapixels: far above KITTI's 0.47, far below a decompression bomb
JPEG_MAGIC = b"\xff\xd8"
RADIANCE_MAGIC = (b"#?RADIANCE", b"#?RGBE")
EXR_MAGIC = b"\x76\x2f\x31\x01"
MAX_HEADER_BYTES = 1 << 16  # of a Radiance .hdr header
_RADIANCE_SIZE = re.compile(rb"^([-+])([XY]) ([0-9]{1,9}) ([-+])([XY]) ([0-9]{1,9})$")
_STDERR_LOCK = threading.Lock()
_LIBJPEG = ("Corrupt JPEG data", "Premature end of JPEG file", "Invalid JPEG file", "Warning:")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary name beside ``path``, then rename: never a truncated file."""
    try:
        write_atomic(path, data)
    except OutputError as exc:
        raise DataError(exc.message, exc.location) from None


def remove_stale_temporaries(root: Path, folders: tuple[str, ...]) -> int:
    """Delete the temporaries an interrupted run left in ``root/folder``.

    :func:`fileio.write_atomic` names them ``.NAME.RANDOM.tmp``; the pattern also matches the
    ``.NAME.tmpPID`` names older versions used.
    """
    removed = 0
    for folder in folders:
        for path in (Path(root) / folder).glob(".*.tmp*"):
            path.unlink(missing_ok=True)
            removed += 1
    return removed


def atomic_write_text(path: Path, text: str) -> None:
    """Atomic text write (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, obj: Any) -> None:
    """Atomic JSON write, keys sorted so that the bytes are deterministic."""
    atomic_write_text(path, json.dumps(obj, indent=1, sort_keys=True) + "\n")


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 (H,W) / (H,W,3 RGB) or uint16 (H,W) array; deterministic."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    # Fast settings (zlib level 1, RLE): synth writes six PNGs per sample. The "up" filter
    # suits the noisy 8-bit views (~30 % faster than adaptive for ~5 % more bytes); the smooth
    # 16-bit maps compress 3x better with the adaptive filters.
    params = [
        cv2.IMWRITE_PNG_COMPRESSION,
        1,
        cv2.IMWRITE_PNG_STRATEGY,
        cv2.IMWRITE_PNG_STRATEGY_RLE,
    ]
    if image.dtype == np.uint8:
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
    ok, buf = cv2.imencode(".png", image, params)
    if not ok:  # pragma: no cover - cv2 only fails on unsupported dtypes, which we never pass
        raise DataError("could not encode a PNG image")
    return buf.tobytes()


def write_png(path: Path, image: np.ndarray) -> None:
    """Atomically write ``image`` (see :func:`encode_png`) to ``path``."""
    atomic_write_bytes(path, encode_png(image))


def to_png16(values: np.ndarray) -> np.ndarray:
    """KITTI encoding of a float map: uint16 round(v·256), 0 where v <= 0 or not finite."""
    values = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(values) & (values > 0)
    out = np.zeros(values.shape, dtype=np.uint16)
    # A valid value never encodes to 0 (that would read back as invalid): clamp to 1..65535.
    out[ok] = np.clip(np.round(values[ok] * PNG16_SCALE), 1, PNG16_MAX).astype(np.uint16)
    return out


def from_png16(raw: np.ndarray) -> np.ndarray:
    """Decode a KITTI uint16 map to float32 values (0 = invalid)."""
    return raw.astype(np.float32) / np.float32(PNG16_SCALE)


def write_png16(path: Path, values: np.ndarray) -> None:
    """Atomically write a float disparity/depth map in the KITTI 16-bit encoding."""
    write_png(path, to_png16(values))


def _read_bytes(path: Path) -> np.ndarray:
    """The bytes of an image file; DataError naming it if missing, unreadable or too large."""
    path = Path(path)
    where = Location(str(path))
    try:
        info = os.stat(path)
    except FileNotFoundError:
        if path.is_symlink():
            raise DataError(
                "a dangling symlink: the file it points to does not exist",
                where,
                hint="check the link's target",
            ) from None
        raise DataError("file not found", where, hint="check the path") from None
    except OSError as exc:
        why = "a symlink loop" if exc.errno == errno.ELOOP else f"cannot read it ({exc.strerror})"
        raise DataError(f"not a readable image: {why}", where) from None
    if not stat.S_ISREG(info.st_mode):
        link = " (through a symlink)" if path.is_symlink() else ""
        raise DataError(f"not an image file: it is {special_kind(info.st_mode)}{link}", where)
    if info.st_size > MAX_IMAGE_BYTES:
        raise DataError(
            f"the file is {info.st_size:,} bytes, more than the {MAX_IMAGE_BYTES:,} an image may "
            "have",
            where,
        )
    # read_bounded opens without blocking and checks again: the file cannot be swapped meanwhile
    return np.frombuffer(read_bounded(path, MAX_IMAGE_BYTES, "the image"), dtype=np.uint8)


def _header(data: np.ndarray, path: Path) -> tuple[tuple[int, int], str]:
    """((H, W), PIL mode) from the image header alone; DataError if it is no image or its size
    is above ``MAX_PIXELS`` (a decompression bomb: a small file that decodes to gigabytes).

    A Radiance ``.hdr`` (which PIL does not read) has mode ``HDR`` (float RGB)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data.tobytes())) as image:
                (width, height), mode = image.size, image.mode
    except Image.DecompressionBombError:
        raise _too_large(path, "far more") from None
    except (OSError, ValueError, SyntaxError):
        head = data[:MAX_HEADER_BYTES].tobytes()
        if head.startswith(EXR_MAGIC):
            raise DataError(
                "an OpenEXR image, which this OpenCV build cannot decode",
                Location(str(path)),
                hint="convert it to a 16-bit PNG or a Radiance .hdr",
            ) from None
        size = radiance_size(head)
        if size is None:
            raise _undecodable(path) from None
        (height, width), mode = size, "HDR"
    check_pixels((height, width), path)
    return (height, width), mode


def check_pixels(
    shape: tuple[int, int], path: Path | str, what: str | None = None, hint: str | None = None
) -> None:
    """DataError when an image of ``shape`` (H, W) would have more than ``MAX_PIXELS``; called
    before anything of that size is allocated (headers, padding). ``what`` says what would make
    it (default: the file's header)."""
    height, width = shape
    if height * width <= MAX_PIXELS:
        return
    if what is None:
        raise _too_large(Path(path), f"{width}x{height} pixels, more")
    raise DataError(
        f"{what} {width}x{height} pixels, more than the {MAX_PIXELS:,} allowed",
        Location(str(path)),
        hint=hint,
    )


def radiance_size(head: bytes) -> tuple[int, int] | None:
    """(H, W) of a Radiance RGBE (``.hdr``) file from its text header; None if it is none."""
    if not head.startswith(RADIANCE_MAGIC):
        return None
    lines = head.split(b"\n")
    for i, line in enumerate(lines[:-1]):
        if line.strip() == b"":  # the header ends with an empty line; the size line follows
            match = _RADIANCE_SIZE.match(lines[i + 1].strip())
            if match is None:
                return None
            first, second = int(match.group(3)), int(match.group(6))
            return (first, second) if match.group(2) == b"Y" else (second, first)
    return None


def _too_large(path: Path, what: str) -> DataError:
    """The error for a header that declares an absurd size (a corrupt or hostile file)."""
    return DataError(
        f"the image header declares {what} than the {MAX_PIXELS:,} pixels allowed "
        "(a corrupt or hostile file?)",
        Location(str(path)),
    )


def _undecodable(path: Path) -> DataError:
    """The error for a file that is no decodable image."""
    return DataError(
        "cannot decode the image (corrupt or truncated file)",
        Location(str(path)),
        hint="delete the file and re-run the command that wrote it",
    )


def image_size(path: Path) -> tuple[int, int]:
    """(H, W) of an image file, from its header; DataError as for the readers."""
    return _header(_read_bytes(path), Path(path))[0]


def _read_raw(path: Path, flags: int) -> np.ndarray:
    """Read an image with cv2; DataError naming the file when it is missing or not decodable."""
    image, _ = read_checked(path, flags)
    return image


def read_checked(path: Path, flags: int) -> tuple[np.ndarray, str]:
    """The decoded image (cv2 ``flags``) and its PIL mode (``L``, ``RGB``, ``I;16`` ...), read
    bounded and checked against decompression bombs; DataError naming the file otherwise."""
    data = _read_bytes(path)
    if not data.size:
        raise _undecodable(Path(path))
    _, mode = _header(data, Path(path))
    if data[:2].tobytes() == JPEG_MAGIC:
        with _stderr_lines() as lines:  # libjpeg prints its warnings on the C stderr
            image = cv2.imdecode(data, flags)
        _report_decoder(lines, Path(path))
    else:
        image = cv2.imdecode(data, flags)
    if image is None:
        raise _undecodable(Path(path))
    return image, mode


@contextmanager
def _stderr_lines() -> Iterator[list[str]]:
    """Collect what C code writes on file descriptor 2 meanwhile (lines, in the list given).
    One thread at a time: descriptor 2 is the process's."""
    lines: list[str] = []
    if sys.stderr is not None:
        sys.stderr.flush()
    with _STDERR_LOCK, tempfile.TemporaryFile() as sink:
        try:
            saved = os.dup(2)
        except OSError:  # no descriptor 2 (a daemon): nothing to protect
            yield lines
            return
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines += sink.read(MAX_HEADER_BYTES).decode(errors="replace").splitlines()


def _report_decoder(lines: list[str], path: Path) -> None:
    """One warning line of ours for libjpeg's warnings on ``path``; anything else written on
    stderr meanwhile (another thread's) goes back to stderr as it was."""
    jpeg = [line for line in lines if line.startswith(_LIBJPEG)]
    others = "".join(f"{line}\n" for line in lines if line not in jpeg)
    if jpeg:
        more = f" and {len(jpeg) - 1} more" if len(jpeg) > 1 else ""
        first = jpeg[0].strip()[:120]
        text = f"warning: {path}: damaged JPEG, decoded as far as it goes (libjpeg: {first}{more})"
        others += printable(text) + "\n"
    if others and sys.stderr is not None:
        sys.stderr.write(others)  # one write: lines of threads do not interleave


def check_photo(mode: str, path: Path) -> None:
    """DataError for a 16-bit single-channel image read as a photo: a depth or disparity map."""
    if mode in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
        raise DataError(
            f"{Path(path).name} is a 16-bit single-channel image, which looks like a depth or "
            "disparity map, not a photo",
            Location(str(path)),
            hint="pass the 8-bit colour or gray views (KITTI: image_2/ and image_3/)",
        )


def read_png16_raw(path: Path) -> np.ndarray:
    """Read a 16-bit single-channel PNG as uint16 (H,W); DataError on any other bit depth."""
    image = _read_raw(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint16 or image.ndim != 2:
        channels = 1 if image.ndim == 2 else image.shape[2]
        bits = image.dtype.itemsize * 8
        raise DataError(
            f"expected a 16-bit single-channel PNG (value·256), got {bits}-bit with "
            f"{channels} channel(s)",
            Location(str(path)),
            hint="KITTI disparity and depth maps are 16-bit PNGs; 8-bit maps lose the precision",
        )
    return image


def read_png16(path: Path) -> np.ndarray:
    """Read a KITTI 16-bit disparity/depth PNG as float32 (H,W), 0 = invalid."""
    return from_png16(read_png16_raw(path))


def read_rgb(path: Path) -> np.ndarray:
    """Read a colour (or gray) photo as uint8 RGB (H,W,3); DataError for a 16-bit map."""
    return read_photo(path)[0]


def read_photo(path: Path) -> tuple[np.ndarray, str]:
    """:func:`read_rgb` plus the file's PIL mode (``L`` = 8-bit gray, ``P`` = palette ...)."""
    image, mode = read_checked(path, cv2.IMREAD_COLOR)
    check_photo(mode, path)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB), mode


def read_gray(path: Path) -> np.ndarray:
    """Read a photo as uint8 gray (H,W); DataError for a 16-bit map."""
    image, mode = read_checked(path, cv2.IMREAD_GRAYSCALE)
    check_photo(mode, path)
    return image


def read_labels(path: Path) -> np.ndarray:
    """Read an 8-bit label PNG as uint8 (H,W); DataError if it is not single-channel 8-bit."""
    image = _read_raw(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint8 or image.ndim != 2:
        raise DataError(
            "expected an 8-bit single-channel label PNG", Location(str(path)), hint=None
        )
    return image
