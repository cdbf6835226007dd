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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from ...errors import DataError
from ..workers import imap_progress
from .camera import MAX_DEPTH, disparity_to_depth
from .io import read_png16
from .kitti import StereoCalib
from .sources import DataSource, open_source

TARGETS = ("raw", "post")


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
    report = Report()
    loaded = imap_progress(partial(_load, source, skip_bad), names, 1, desc, len(names))
    for name, sample in zip(names, loaded, strict=True):
        if sample is None:
            report.skipped.append(name)
            continue
        gt, depth, calib, maps = sample
        fb = calib.focal * calib.baseline
        both = np.logical_and.reduce([d > 0 for d in maps.values()])
        for target, disp in maps.items():
            report.quality[target].add(disp, gt, depth, fb)
            report.common[target].add(np.where(both, disp, 0.0), gt, depth, fb)
        report.samples += 1
    return report


Sample = tuple[np.ndarray, np.ndarray, StereoCalib, dict[str, np.ndarray]]


def _load(source: DataSource, skip_bad: bool, name: str) -> Sample | None:
    """Ground-truth disparity and depth, calibration and target maps of ``name``; None if a
    file is bad and ``skip_bad`` (else its DataError, with a hint when targets are missing)."""
    try:
        gt = read_png16(source.disparity_path(name))
        depth = source.depth(name, "exact")
        calib = source.calib(name)
        maps = {t: read_png16(source.map_path(name, t)) for t in TARGETS}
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
    return gt, depth, calib, maps


def report_figures(report: Report) -> dict[str, dict[str, float]]:
    """target -> figures (plus ``abs_rel_common``), as ``data stats --json`` writes them."""
    out = {}
    for target, quality in report.quality.items():
        figures = quality.figures()
        figures["abs_rel_common"] = report.common[target].figures()["abs_rel"]
        out[target] = figures
    return out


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
    return "\n".join(lines)
