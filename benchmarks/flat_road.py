"""The flat-road check on real photos: a depth model's prediction on a patch of level road
against the depth the ground plane has there, from the camera's focal length, principal row
and height alone. It needs no depth sensor, so it scores a model on any street photo whose
camera is known; it says nothing of what stands on the road.

Usage: python benchmarks/flat_road.py PHOTOS.json [--model paper-gray ...] [--photos DIR]

PHOTOS.json lists the photos: ``[{"photo": "kitti_000043.png", "boxes": [[top, bottom, left,
right], ...]}, ...]``, boxes in the photo's own pixels (bottom and right exclusive) around road
only; each entry may set ``focal`` and ``cy`` (pixels) and ``height`` (metres), else KITTI's
left colour camera (721.5377, 172.854, 1.65) is taken. Photos are found in ``--photos``
(default: the JSON's folder). ``benchmarks/flat_road_kitti.json`` has boxes for two KITTI
object-benchmark training frames (000043, 006338, as in kujason/ip_basic's images/), which
are not in this repository.

The ground's depth at photo row v (pixel centre v + 0.5) is z = focal * height / (v + 0.5 -
cy), the distance along the optical axis that KITTI's LIDAR depth maps hold; rows where z
exceeds 80 m are left out. Printed per model and photo: Abs Rel raw and after median scaling,
and raw by distance band. Gray-input models only (a gray+seg model's labels are its own
matter: ``spdnnc predict`` runs the segmenter).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

import spdnn_compiler
from spdnn_compiler.errors import SpdnnError
from spdnn_compiler.fileio import parse_json, read_bounded
from spdnn_compiler.validation import problem

MAX_DEPTH = 80.0
MAX_FILE_BYTES = 1024 * 1024  # PHOTOS.json
BANDS = ((0.0, 20.0), (20.0, 40.0), (40.0, MAX_DEPTH))
Box = tuple[int, int, int, int]  # top, bottom, left, right


class Photo(BaseModel):
    """One photo, its road boxes and its camera."""

    model_config = ConfigDict(extra="forbid")

    photo: str = Field(max_length=1000)
    boxes: list[Box] = Field(min_length=1, max_length=16)
    focal: float = Field(721.5377, gt=0, le=100_000)
    cy: float = Field(172.854, ge=0, le=100_000)
    height: float = Field(1.65, gt=0, le=100)


def ground_depth(rows: np.ndarray, photo: Photo) -> np.ndarray:
    """The flat ground's depth (m) at each photo row; inf at and above the horizon."""
    below = rows + 0.5 - photo.cy
    return np.where(below > 0, photo.focal * photo.height / np.maximum(below, 1e-9), np.inf)


def scores(depth: np.ndarray, photo: Photo) -> dict[str, float]:
    """Abs Rel of ``depth`` (H, W) against the ground on the photo's boxes: raw, median-scaled,
    raw per band, and the number of pixels scored."""
    truths, preds = [], []
    for top, bottom, left, right in photo.boxes:
        rows = np.arange(top, bottom, dtype=np.float64)[:, None]
        truths.append(np.broadcast_to(ground_depth(rows, photo), (bottom - top, right - left)))
        preds.append(depth[top:bottom, left:right].astype(np.float64))
    truth = np.concatenate([t.ravel() for t in truths])
    pred = np.concatenate([q.ravel() for q in preds])
    keep = truth <= MAX_DEPTH
    truth, pred = truth[keep], pred[keep]
    if truth.size == 0:
        raise SpdnnError(f"{photo.photo}: the boxes hold no ground within {MAX_DEPTH:g} m")
    out = {"pixels": float(truth.size), "abs_rel": float(np.mean(np.abs(pred - truth) / truth))}
    scaled = pred * np.median(truth) / np.median(pred)
    out["abs_rel_scaled"] = float(np.mean(np.abs(scaled - truth) / truth))
    for low, high in BANDS:
        band = (truth >= low) & (truth < high)
        if band.any():
            out[f"{low:g}-{high:g} m"] = float(np.mean(np.abs(pred - truth)[band] / truth[band]))
    return out


def read_photos(path: Path) -> list[Photo]:
    """PHOTOS.json as typed entries (a SpdnnError naming the file for anything wrong)."""
    raw = parse_json(read_bounded(path, MAX_FILE_BYTES, "photos file"), "photos file", str(path))
    if not isinstance(raw, list) or not 0 < len(raw) <= 1000:
        raise SpdnnError(f"{path}: a list of 1 to 1000 photos is expected")
    try:
        return [Photo.model_validate(entry) for entry in raw]
    except ValidationError as exc:
        raise SpdnnError(f"{path}: {problem(exc)}") from None


def check(photo: Photo, depth: np.ndarray) -> None:
    """Each box must lie inside the photo and hold at least one pixel."""
    height, width = depth.shape
    for box in photo.boxes:
        top, bottom, left, right = box
        if not (0 <= top < bottom <= height and 0 <= left < right <= width):
            raise SpdnnError(f"{photo.photo}: box {box} is not inside the {width}x{height} photo")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("photos", type=Path, help="PHOTOS.json")
    parser.add_argument("--model", action="append", help="a shipped name or a checkpoint")
    parser.add_argument("--photos", dest="folder", type=Path, help="where the photos are")
    args = parser.parse_args()
    try:
        photos = read_photos(args.photos)
        folder = args.folder or args.photos.parent
        results: dict[str, dict[str, dict[str, float]]] = {}
        for name in args.model or ["paper-gray"]:
            model = spdnn_compiler.load(name)
            results[name] = {}
            for photo in photos:
                depth = spdnn_compiler.predict(model, folder / photo.photo)
                check(photo, depth)
                results[name][photo.photo] = scores(depth, photo)
    except SpdnnError as exc:
        print(f"flat_road: {exc}", file=sys.stderr)
        return 2
    for name, by_photo in results.items():
        for photo_name, s in by_photo.items():
            bands = ", ".join(f"{k} {v:.3f}" for k, v in s.items() if k.endswith(" m"))
            print(
                f"{name} {photo_name}: Abs Rel {s['abs_rel']:.3f}, median-scaled "
                f"{s['abs_rel_scaled']:.3f} ({s['pixels']:.0f} px; raw by band: {bands})"
            )
    print(json.dumps(results, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
