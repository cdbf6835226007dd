"""Target quality figures on hand-made maps, and on the synthetic data set."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import stats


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
    assert figures["post"]["abs_rel_common"] < figures["raw"]["abs_rel_common"]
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
