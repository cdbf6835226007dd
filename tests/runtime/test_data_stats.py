"""Target quality figures on hand-made maps, and on the synthetic data set; the
depth-brightness correlation against scipy and a partial correlation by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import io, layout, stats


def test_quality_by_hand() -> None:
    gt = np.array([[10.0, 10.0, 10.0, 100.0, 0.0]])  # last pixel invalid (sky)
    disp = np.array([[10.0, 0.0, 12.5, 104.0, 7.0]])  # a hole, a 2.5 px error, a 4 px error
    fb = 100.0  # depth = 100 / d: gt 10 m, 10 m, 10 m, 1 m
    depth = np.where(gt > 0, fb / np.maximum(gt, 1e-9), 0.0)
    q = stats.Quality()
    q.add(disp, gt, depth, fb)
    f = q.figures()
    assert f["coverage_pct"] == pytest.approx(75.0)
    assert f["bad2_covered_pct"] == pytest.approx(200 / 3)  # 2.5 and 4 px out of 3 covered
    assert f["bad2_all_pct"] == pytest.approx(75.0)  # + the hole
    # D1: > 3 px and > 5 %: 2.5 px fails the first test, 4 px of 100 fails the second.
    assert f["d1_covered_pct"] == 0.0 and f["d1_all_pct"] == pytest.approx(25.0)
    # Abs Rel: |8 - 10|/10 = 0.2, |100/104 - 1|/1 = 0.03846..., exact pixel 0.
    assert f["abs_rel"] == pytest.approx((0.2 + (1 - 100 / 104)) / 3)


def test_dataset_report_post_beats_raw(synth_dir: Path) -> None:
    report = stats.dataset_quality(synth_dir)
    assert report.samples == 4 and report.skipped == []
    raw, post = (report.quality[t].figures() for t in ("raw", "post"))
    assert post["coverage_pct"] > 99.9
    assert raw["coverage_pct"] < post["coverage_pct"]
    assert post["bad2_all_pct"] < raw["bad2_all_pct"]
    assert post["d1_all_pct"] < raw["d1_all_pct"]
    figures = stats.report_figures(report)
    # Where both cover a pixel, post is about as accurate as raw: over 40 scenes at this size
    # post is 0-7 % lower (seed 7: 0.122 against 0.123, seed 8: 0.133 against 0.143; version 4),
    # but on 4 scenes the order flips with the seed (0.135 against 0.111 here), so this only
    # bounds a broken post-processing: not 30 % worse.
    assert figures["post"]["abs_rel_common"] < 1.3 * figures["raw"]["abs_rel_common"]
    assert figures["raw"]["abs_rel_common"] == pytest.approx(figures["raw"]["abs_rel"], rel=0.2)
    text = stats.format_report(report)
    assert "raw" in text and "post" in text and "Abs Rel" in text


def test_missing_targets_get_a_hint(synth_copy: Path) -> None:
    (synth_copy / "disp_post" / "000002_10.png").unlink()
    with pytest.raises(DataError) as info:
        stats.dataset_quality(synth_copy)
    assert "000002_10.png" in str(info.value) and "data targets" in str(info.value)
    report = stats.dataset_quality(synth_copy, skip_bad=True)
    assert report.skipped == ["000002_10"] and report.samples == 3


def _residual(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """What is left of y after a least-squares line on x."""
    slope, intercept = np.polyfit(x, y, 1)
    return y - (slope * x + intercept)


def test_depth_brightness_correlation_against_scipy_and_by_hand() -> None:
    rng = np.random.default_rng(5)
    h, w = 30, 40
    rows = np.arange(h)[:, None] + np.zeros((1, w))
    # Depth and brightness both follow the row, plus a little shared noise.
    shared = rng.normal(size=(h, w))
    depth = 80 - 2.0 * rows + 3 * shared + rng.normal(size=(h, w))
    gray = 50 + 4.0 * rows + 2 * shared + rng.normal(size=(h, w)) * 5
    valid = rng.random((h, w)) < 0.7
    pearson, partial = stats.depth_brightness_correlation(depth, gray, valid)
    x, y, z = depth[valid], gray[valid], rows[valid]
    assert pearson == pytest.approx(scipy.stats.pearsonr(x, y).statistic, abs=1e-10)
    expected = scipy.stats.pearsonr(_residual(x, z), _residual(y, z)).statistic
    assert partial == pytest.approx(expected, abs=1e-10)
    assert pearson < -0.5 and partial > 0.2  # the row drives the raw correlation, not the noise
    # Stacked maps pool like one image; pooling in two parts merges exactly.
    both = stats.depth_brightness_correlation(
        np.stack([depth, depth[::-1]]), np.stack([gray, gray]), np.stack([valid, valid])
    )
    m = stats.Moments()
    m.add(depth, gray, valid)
    m.add(depth[::-1], gray, valid)
    assert m.correlations() == pytest.approx(both, abs=1e-12)
    x2 = np.concatenate([x, depth[::-1][valid]])
    assert both[0] == pytest.approx(scipy.stats.pearsonr(x2, np.tile(y, 2)).statistic, abs=1e-10)


def test_depth_brightness_correlation_degenerate_cases() -> None:
    flat = np.ones((4, 5))
    r, p = stats.depth_brightness_correlation(flat, np.arange(20.0).reshape(4, 5), flat > 0)
    assert np.isnan(r) and np.isnan(p)  # constant depth
    r, p = stats.depth_brightness_correlation(flat, flat, flat < 0)
    assert np.isnan(r) and np.isnan(p)  # no valid pixel
    one_row = np.zeros((4, 5), dtype=bool)
    one_row[2] = True
    d, g = np.arange(20.0).reshape(4, 5), np.arange(20.0).reshape(4, 5) ** 2
    r, p = stats.depth_brightness_correlation(d, g, one_row)
    assert r == pytest.approx(p) and r > 0.9  # nothing to regress on: partial = Pearson
    with pytest.raises(ValueError, match="equal"):
        stats.depth_brightness_correlation(d, g[:2], one_row)


def test_dataset_shortcut_per_split(synth_dir: Path) -> None:
    moments = stats.brightness_shortcut(synth_dir)
    manifest = layout.read_manifest(synth_dir)
    parts = {k for k, v in manifest.split.items() if v}
    assert set(moments) == parts
    for split, m in moments.items():
        n = sum(
            int((io.read_png16(synth_dir / "depth" / f"{name}.png") > 0).sum())
            for name in manifest.split[split]
        )
        assert m.n == n
        r, p = m.correlations()
        assert -1 <= r <= 1 and -1 <= p <= 1
    report = stats.dataset_quality(synth_dir)
    assert report.shortcut.keys() == moments.keys()
    for split in moments:
        assert report.shortcut[split].correlations() == pytest.approx(moments[split].correlations())
    text = stats.format_report(report)
    assert "partial|row" in text and "Pearson" in text
    figures = stats.shortcut_figures(report.shortcut)
    assert list(figures) == [s for s in ("train", "val", "test") if s in parts] + ["all"]
    pooled = stats.Moments()
    for name in sorted(n for names in manifest.split.values() for n in names):
        depth = io.read_png16(synth_dir / "depth" / f"{name}.png")
        gray = io.read_gray(synth_dir / "image_2" / f"{name}.png")
        pooled.add(np.minimum(depth, 80.0), gray, depth > 0)
    assert figures["all"]["pixels"] == pooled.n
    assert figures["all"]["pearson"] == pytest.approx(pooled.correlations()[0], abs=1e-12)
