"""``spdnnc data stats``: quality of the stereo targets against the ground-truth disparity.

The ground truth is the renderer's exact disparity and depth (synth) or KITTI's sparse LIDAR
``disp_occ_0`` with depth = f·B/d (sources.py). Per target (raw, post) over the pixels with valid
ground-truth disparity, pooled over the samples:

- coverage: % of valid pixels the target covers (target > 0);
- bad-2.0: % with |d - d_gt| > 2 px, on the covered pixels and on all (a hole counts as bad);
- D1 (KITTI): % with |d - d_gt| > 3 px and > 5 % of d_gt, covered / all (hole = outlier);
- Abs Rel: mean |z - z_gt| / z_gt of the depth z = f·B/d on covered pixels, z_gt in (1e-3, 80] m
  and z clamped to [1e-3, 80] m (the monodepth2 convention the evaluation uses); "common" is the
  Abs Rel over the pixels that all targets cover (like for like; raw's holes excluded for all).

The brightness shortcut, per split: the Pearson correlation between the ground-truth depth
(clipped to 80 m, the training target's range) and the gray left image over the pixels with
valid depth, pooled over the samples, and the partial correlation given the image row (the
correlation of what is left of each after a linear regression on the row index). A data set a
model cannot learn "bright = far" from has both near 0 (docs/data.md, "Randomisation").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from ...errors import DataError
from ..workers import imap_progress
from .camera import MAX_DEPTH, disparity_to_depth
from .io import read_gray, read_png16
from .kitti import StereoCalib
from .sources import DataSource, open_source

TARGETS = ("raw", "post")


@dataclass
class Moments:
    """Pooled count, means and co-moments (3,3) of (depth, brightness, row), merged exactly
    (Chan et al.): float64 throughout, no catastrophic cancellation on millions of pixels."""

    n: int = 0
    mean: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scatter: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def add(self, depth: np.ndarray, gray: np.ndarray, valid: np.ndarray) -> None:
        """Accumulate the ``valid`` pixels of (..., H, W) depth and brightness maps."""
        depth, gray, valid = np.asarray(depth), np.asarray(gray), np.asarray(valid, dtype=bool)
        if not depth.shape == gray.shape == valid.shape or depth.ndim < 2:
            raise ValueError(
                f"depth, gray and valid must be equal (..., H, W) arrays, got "
                f"{depth.shape}, {gray.shape}, {valid.shape}"
            )
        rows = np.broadcast_to(np.arange(depth.shape[-2])[:, None], depth.shape)
        x = np.stack([depth[valid], gray[valid], rows[valid]]).astype(np.float64)  # (3,N)
        if x.shape[1] == 0:
            return
        mean = x.mean(axis=1)
        centred = x - mean[:, None]
        self.merge(Moments(x.shape[1], mean, centred @ centred.T))

    def merge(self, other: Moments) -> None:
        """Pool ``other``'s pixels into these moments (exact, order-independent)."""
        if other.n == 0:
            return
        total = self.n + other.n
        delta = other.mean - self.mean
        self.scatter = (
            self.scatter + other.scatter + np.outer(delta, delta) * (self.n * other.n / total)
        )
        self.mean = self.mean + delta * (other.n / total)
        self.n = total

    def correlations(self) -> tuple[float, float]:
        """(Pearson of depth and brightness, partial correlation given the row); NaN where a
        variance is 0 or there are fewer than 3 pixels."""
        if self.n < 3:
            return float("nan"), float("nan")
        var = np.diag(self.scatter)
        if var[0] <= 0 or var[1] <= 0:
            return float("nan"), float("nan")
        r_xy = self.scatter[0, 1] / np.sqrt(var[0] * var[1])
        if var[2] <= 0:  # one row only: regressing on it only removes the mean
            return float(r_xy), float(r_xy)
        r_xz = self.scatter[0, 2] / np.sqrt(var[0] * var[2])
        r_yz = self.scatter[1, 2] / np.sqrt(var[1] * var[2])
        denom = np.sqrt(max(1 - r_xz**2, 0.0) * max(1 - r_yz**2, 0.0))
        partial = (r_xy - r_xz * r_yz) / denom if denom > 0 else float("nan")
        return float(r_xy), float(partial)


def depth_brightness_correlation(
    depth: np.ndarray, gray: np.ndarray, valid: np.ndarray
) -> tuple[float, float]:
    """(Pearson, partial given the image row) of ``depth`` and ``gray`` over ``valid`` pixels.

    All three are (H,W) or stacked (N,H,W) maps (the row is the second-to-last axis); pass a
    prediction as ``depth`` to see whether a model learned the brightness shortcut.
    """
    moments = Moments()
    moments.add(depth, gray, valid)
    return moments.correlations()


@dataclass
class Quality:
    """Pooled pixel counts and error sums of one target."""

    valid: int = 0
    covered: int = 0
    bad2: int = 0
    d1: int = 0
    absrel_sum: float = 0.0
    absrel_n: int = 0

    def add(self, disp: np.ndarray, gt: np.ndarray, gt_depth: np.ndarray, fb: float) -> None:
        """Accumulate one image: target and exact disparity (px), exact depth (m), f·B."""
        valid = gt > 0
        cov = valid & (disp > 0)
        err = np.abs(disp - gt)
        self.valid += int(valid.sum())
        self.covered += int(cov.sum())
        self.bad2 += int((cov & (err > 2.0)).sum())
        self.d1 += int((cov & (err > 3.0) & (err > 0.05 * gt)).sum())
        ok = cov & (gt_depth > 1e-3) & (gt_depth <= MAX_DEPTH)
        # Depth of the target, clamped to [1e-3, 80] m as the KITTI/Eigen metrics do
        # (docs/data.md, "Quality of the targets"; the model metrics: docs/metrics.md).
        z = np.clip(disparity_to_depth(disp[ok], fb, 1.0), 1e-3, MAX_DEPTH)
        self.absrel_sum += float(np.sum(np.abs(z - gt_depth[ok]) / gt_depth[ok]))
        self.absrel_n += int(ok.sum())

    def figures(self) -> dict[str, float]:
        """Percentages (and Abs Rel) as printed and documented."""
        v, c = max(self.valid, 1), max(self.covered, 1)
        holes = self.valid - self.covered
        return {
            "coverage_pct": 100.0 * self.covered / v,
            "bad2_covered_pct": 100.0 * self.bad2 / c,
            "bad2_all_pct": 100.0 * (self.bad2 + holes) / v,
            "d1_covered_pct": 100.0 * self.d1 / c,
            "d1_all_pct": 100.0 * (self.d1 + holes) / v,
            "abs_rel": self.absrel_sum / max(self.absrel_n, 1),
        }


@dataclass
class Report:
    """Quality per target plus the samples used and skipped."""

    quality: dict[str, Quality] = field(default_factory=lambda: {t: Quality() for t in TARGETS})
    # The same figures restricted to the pixels every target covers (a like-for-like Abs Rel).
    common: dict[str, Quality] = field(default_factory=lambda: {t: Quality() for t in TARGETS})
    samples: int = 0
    skipped: list[str] = field(default_factory=list)
    # Depth-brightness moments per split (the shortcut a model may learn).
    shortcut: dict[str, Moments] = field(default_factory=dict)


def dataset_quality(
    root: Path | DataSource,
    split: str | None = None,
    skip_bad: bool = False,
    desc: str | None = None,
) -> Report:
    """Compare ``disp_raw``/``disp_post`` with the ground truth over the samples (sources.py).

    ``root`` is a folder or a source already opened; ``desc`` labels a progress bar.
    """
    source = open_source(root)
    names = source.names(split)
    split_of = _split_of(source)
    report = Report()
    loaded = imap_progress(partial(_load, source, skip_bad), names, 1, desc, len(names))
    for name, sample in zip(names, loaded, strict=True):
        if sample is None:
            report.skipped.append(name)
            continue
        gt, depth, calib, maps, gray = sample
        add_shortcut(report.shortcut, split_of.get(name, "all"), depth, gray)
        fb = calib.focal * calib.baseline
        both = np.logical_and.reduce([d > 0 for d in maps.values()])
        for target, disp in maps.items():
            report.quality[target].add(disp, gt, depth, fb)
            report.common[target].add(np.where(both, disp, 0.0), gt, depth, fb)
        report.samples += 1
    return report


def _split_of(source: DataSource) -> dict[str, str]:
    """Sample name -> the split it is in."""
    return {name: part for part, names in source.split.items() for name in names}


def add_shortcut(
    moments: dict[str, Moments], split: str, depth: np.ndarray, gray: np.ndarray
) -> None:
    """Pool one sample's exact depth (clipped to 80 m) and gray image into ``moments[split]``."""
    moments.setdefault(split, Moments()).add(np.minimum(depth, MAX_DEPTH), gray, depth > 0)


def brightness_shortcut(
    root: Path | DataSource, split: str | None = None, desc: str | None = None
) -> dict[str, Moments]:
    """Depth-brightness moments per split from the images and ground truth alone (no targets
    needed); ``moments[s].correlations()`` gives (Pearson, partial given the row)."""
    source = open_source(root)
    names = source.names(split)
    split_of = _split_of(source)
    moments: dict[str, Moments] = {}
    loaded = imap_progress(partial(_load_gray, source), names, 1, desc, len(names))
    for name, (depth, gray) in zip(names, loaded, strict=True):
        add_shortcut(moments, split_of.get(name, "all"), depth, gray)
    return moments


def _load_gray(source: DataSource, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Exact depth (m) and gray left image of ``name``."""
    return source.depth(name, "exact"), read_gray(source.samples[name].left)


Sample = tuple[np.ndarray, np.ndarray, StereoCalib, dict[str, np.ndarray], np.ndarray]


def _load(source: DataSource, skip_bad: bool, name: str) -> Sample | None:
    """Ground-truth disparity and depth, calibration and target maps of ``name``; None if a
    file is bad and ``skip_bad`` (else its DataError, with a hint when targets are missing)."""
    try:
        gt = read_png16(source.disparity_path(name))
        depth = source.depth(name, "exact")
        calib = source.calib(name)
        maps = {t: read_png16(source.map_path(name, t)) for t in TARGETS}
        gray = read_gray(source.samples[name].left)
    except DataError as exc:
        if skip_bad:
            return None
        if (
            "not found" in exc.message
            and exc.location
            and any(source.maps[t].folder in exc.location.file for t in TARGETS)
        ):
            exc.hint = "run 'spdnnc data targets DIR' first"
        raise
    return gt, depth, calib, maps, gray


def report_figures(report: Report) -> dict[str, dict[str, float]]:
    """target -> figures (plus ``abs_rel_common``), as ``data stats --json`` writes them."""
    out = {}
    for target, quality in report.quality.items():
        figures = quality.figures()
        figures["abs_rel_common"] = report.common[target].figures()["abs_rel"]
        out[target] = figures
    return out


def shortcut_figures(moments: dict[str, Moments]) -> dict[str, dict[str, float | int | None]]:
    """split -> pixels, pearson, partial_given_row (None where undefined), as JSON holds them;
    with more than one split also "all" (every pixel pooled)."""
    out: dict[str, dict[str, float | int | None]] = {}
    parts = {split: moments[split] for split in sorted(moments, key=_split_order)}
    if len(parts) > 1:
        pooled = Moments()
        for m in parts.values():
            pooled.merge(m)
        parts["all"] = pooled
    for split, m in parts.items():
        pearson, partial = m.correlations()
        out[split] = {
            "pixels": m.n,
            "pearson": None if np.isnan(pearson) else pearson,
            "partial_given_row": None if np.isnan(partial) else partial,
        }
    return out


def _split_order(split: str) -> tuple[int, str]:
    """train, val, test first, then anything else alphabetically."""
    order = {"train": 0, "val": 1, "test": 2}
    return order.get(split, 3), split


def format_shortcut(moments: dict[str, Moments]) -> str:
    """The depth-brightness lines of ``spdnnc data stats``."""
    lines = ["depth vs brightness (true depth clipped to 80 m vs gray, valid pixels):"]
    lines.append(f"{'split':<7}{'pixels':>12}{'Pearson':>10}{'partial|row':>13}")
    for split, f in shortcut_figures(moments).items():
        r, p = f["pearson"], f["partial_given_row"]
        rs = "n/a" if r is None else f"{r:+.4f}"
        ps = "n/a" if p is None else f"{p:+.4f}"
        lines.append(f"{split:<7}{f['pixels']:>12,}{rs:>10}{ps:>13}")
    return "\n".join(lines)


def format_report(report: Report) -> str:
    """The table ``spdnnc data stats`` prints."""
    head = (
        f"{'target':<7}{'coverage %':>11}{'bad-2.0 % (cov/all)':>22}"
        f"{'D1 % (cov/all)':>18}{'Abs Rel':>9}{'Abs Rel common':>16}"
    )
    lines = [f"{report.samples} samples ({len(report.skipped)} skipped)", head]
    if report.skipped:  # name them: a count alone sends the user hunting
        shown = ", ".join(report.skipped[:10]) + (", …" if len(report.skipped) > 10 else "")
        lines.insert(1, f"skipped as bad input: {shown}")
    for target, quality in report.quality.items():
        f = quality.figures()
        lines.append(
            f"{target:<7}{f['coverage_pct']:>11.2f}"
            f"{f['bad2_covered_pct']:>12.2f} /{f['bad2_all_pct']:>7.2f}"
            f"{f['d1_covered_pct']:>10.2f} /{f['d1_all_pct']:>6.2f}{f['abs_rel']:>9.4f}"
            f"{report.common[target].figures()['abs_rel']:>16.4f}"
        )
    if report.shortcut:
        lines.append(format_shortcut(report.shortcut))
    return "\n".join(lines)
