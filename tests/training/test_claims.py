"""The claims' statistics against scipy and by hand, every verdict path, and the claims of a
hand-made study (per-image values chosen so that each verdict comes out)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.stats
from study_fixture import make_study

from spdnn_compiler.runtime.study.claims import study_claims
from spdnn_compiler.runtime.study.results import Method
from spdnn_compiler.runtime.study.resultsfile import read_results
from spdnn_compiler.runtime.study.stats import (
    beyond_p,
    bootstrap_interval,
    equivalence_p,
    one_sided_p,
    paired,
    sign_flip_p,
    verdict,
)


def test_sign_flip_matches_scipy_exactly() -> None:
    """Up to 16 images the sign-flip p-value is exact: scipy's permutation_test agrees."""
    rng = np.random.default_rng(3)
    for n, shift in ((6, 0.0), (10, 0.8), (12, -0.3)):
        d = rng.normal(shift, 1.0, n)
        ref = scipy.stats.permutation_test(
            (d,), np.mean, permutation_type="samples", alternative="two-sided", n_resamples=np.inf
        )
        assert sign_flip_p(d[None, :]) == pytest.approx(ref.pvalue, abs=1e-12)


def test_sign_flip_by_hand_and_monte_carlo() -> None:
    """Four images: p is the share of the 16 sign patterns at least as extreme; beyond 16
    images the Monte Carlo estimate is within its error of scipy's exact value."""
    d = np.array([[1.0, 2.0, 3.0, 4.0]])
    extreme = sum(abs(np.dot(s, d[0])) >= 10 for s in itertools.product((1, -1), repeat=4))
    assert sign_flip_p(d) == extreme / 16 == 2 / 16
    rng = np.random.default_rng(5)
    big = rng.normal(0.3, 1.0, 40)
    ref = scipy.stats.permutation_test((big,), np.mean, permutation_type="samples",
                                       n_resamples=200_000, random_state=1).pvalue  # fmt: skip
    assert sign_flip_p(big[None, :]) == pytest.approx(ref, abs=0.01)
    two_seeds = np.stack([big, big + 0.2])  # per image the seeds are averaged
    assert sign_flip_p(two_seeds) == sign_flip_p((big + 0.1)[None, :])


def test_bootstrap_over_images_and_seeds() -> None:
    """One seed: the interval is scipy's percentile bootstrap of the mean over images; with
    seeds that disagree the interval widens; a constant difference gives a point."""
    rng = np.random.default_rng(7)
    d = rng.normal(0.5, 1.0, (1, 60))
    low, high = bootstrap_interval(d, resamples=20_000)
    ref = scipy.stats.bootstrap((d[0],), np.mean, method="percentile", n_resamples=20_000,
                                random_state=2).confidence_interval  # fmt: skip
    assert low == pytest.approx(ref.low, abs=0.03) and high == pytest.approx(ref.high, abs=0.03)
    assert low < d.mean() < high
    seeds = np.stack([d[0] - 1.0, d[0], d[0] + 1.0])  # seeds far apart: more uncertainty
    wide = bootstrap_interval(seeds)
    assert wide[1] - wide[0] > 1.5 * (high - low)
    assert bootstrap_interval(np.full((3, 5), 0.25)) == pytest.approx((0.25, 0.25))
    assert bootstrap_interval(d) == bootstrap_interval(d)  # seeded


@pytest.mark.parametrize(
    ("low", "high", "kind", "p", "expected"),
    [
        (0.1, 0.5, "better", 0.01, "held"),
        (0.1, 0.5, "better", 0.125, "not established"),  # the interval alone is not enough
        (0.1, 0.5, "better", 0.05, "not established"),  # p must be below 0.05
        (-0.1, 0.5, "better", 0.01, "not established"),
        (-0.5, -0.1, "better", 0.01, "contradicted"),
        (-0.5, -0.1, "better", 0.25, "not established"),
    ],
)
def test_verdict_rule_better(low: float, high: float, kind: str, p: float, expected: str) -> None:
    """The rule of docs/study.md: the interval and the paired test must agree."""
    assert verdict(low, high, kind, 0.0, p) == expected


@pytest.mark.parametrize(
    ("low", "high", "within", "beyond", "expected"),
    [
        (-0.3, 0.4, 0.01, 1.0, "held"),
        (-0.3, 0.4, 0.2, 1.0, "not established"),  # inside the band, but the test disagrees
        (-0.3, 0.7, 0.01, 1.0, "not established"),
        (0.6, 0.9, 1.0, 0.01, "contradicted"),
        (-4.5, -3.5, 1.0, 0.01, "contradicted"),
        (-4.5, -3.5, 1.0, 0.5, "not established"),
    ],
)
def test_verdict_rule_comparable(low: float, high: float, within: float, beyond: float,
                                 expected: str) -> None:  # fmt: skip
    """'comparable' (within ± 0.5): the interval and the band's tests must agree."""
    assert verdict(low, high, "comparable", 0.5, 1.0, within, beyond) == expected


def test_one_sided_and_band_tests_by_hand() -> None:
    """Four images, all differences 1..4 above a shift of 0.5: of the 16 sign patterns of
    (0.5, 1.5, 2.5, 3.5) only the all-plus one reaches the observed mean, so p = 1/16; the band
    tests follow from the one-sided ones."""
    d = np.array([[1.0, 2.0, 3.0, 4.0]])
    assert one_sided_p(d, 0.5, True) == pytest.approx(1 / 16)
    assert one_sided_p(d, 0.5, False) == pytest.approx(1.0)
    centred = d[0] - 0.5  # independent count: patterns whose mean is >= the observed one
    count = sum(np.dot(s, centred) >= centred.sum() - 1e-12
                for s in itertools.product((1, -1), repeat=4))  # fmt: skip
    assert count == 1
    near = np.array([[0.1, -0.1, 0.05, 0.0, 0.1, -0.05, 0.02, 0.08]])  # within ± 0.5
    ref_low = scipy.stats.permutation_test(
        (near[0] + 0.5,),
        np.mean,
        permutation_type="samples",
        alternative="greater",
        n_resamples=np.inf,
    ).pvalue
    ref_high = scipy.stats.permutation_test(
        (near[0] - 0.5,),
        np.mean,
        permutation_type="samples",
        alternative="less",
        n_resamples=np.inf,
    ).pvalue
    assert equivalence_p(near, 0.5) == pytest.approx(max(ref_low, ref_high), abs=1e-12)
    assert equivalence_p(near, 0.5) < 0.05 and beyond_p(near, 0.5) == pytest.approx(1.0)
    far = near + 4.0
    assert beyond_p(far, 0.5) == pytest.approx(2 / 256) and equivalence_p(far, 0.5) == 1.0


def _method(per_image: dict[str, list[float]], label: str = "m") -> Method:
    """A method whose seeds have the given per-image PSNR (exact truth)."""
    seeds = {}
    for seed, values in per_image.items():
        rows = {f"img{i}": {"psnr": v} for i, v in enumerate(values)}
        seeds[seed] = {"eval": {"exact": {"psnr": float(np.mean(values))}},
                       "per_image": {"exact": rows}}  # fmt: skip
    return Method.model_validate({"label": label, "kind": "scratch", "seeds": seeds})


def test_pairing_uses_common_seeds_and_images_and_broadcasts_a_baseline() -> None:
    a = _method({"0": [1.0, 2.0, 3.0], "1": [2.0, 3.0, 4.0], "2": [0.0, 0.0, 0.0]})
    b = _method({"0": [0.5, 1.0, 1.0], "1": [1.0, 1.0, 1.0]})
    p = paired(a, b, "exact", "psnr")
    assert p.seeds == ["0", "1"] and p.images == ["img0", "img1", "img2"]
    assert p.diff.tolist() == [[0.5, 1.0, 2.0], [1.0, 2.0, 3.0]]
    base = _method({"none": [1.0, 1.0]})
    q = paired(a, base, "exact", "psnr")
    assert q.seeds == ["0", "1", "2"] and q.images == ["img0", "img1"]
    assert q.diff.tolist() == [[0.0, 1.0], [1.0, 2.0], [-1.0, -1.0]]


IMAGES = [f"img{i}" for i in range(8)]  # 8 images: the smallest exact p is 2 / 2**8


def _widen(value: Any) -> None:
    """Every method's exact-truth per-image rows become the 8 IMAGES (the first row's values)."""
    if isinstance(value, dict):
        rows = value.get("per_image", {}).get("exact")
        if isinstance(rows, dict) and rows:
            first = next(iter(rows.values()))
            value["per_image"]["exact"] = {name: dict(first) for name in IMAGES}
        for item in value.values():
            _widen(item)


def _with_psnr(study: Path, values: dict[str, list[float]]) -> None:
    """Set the exact-truth PSNR of each named run's images (every seed alike)."""
    results = json.loads((study / "results.json").read_text())
    for run, psnr in values.items():
        for seed in results["runs"][run]["seeds"].values():
            rows = seed["per_image"]["exact"]
            for name, value in zip(rows, psnr, strict=True):
                rows[name]["psnr"] = value
    (study / "results.json").write_text(json.dumps(results))


def _study(root: Path) -> None:
    """The hand-made study with exp1, exp3 gray+seg and exp3, exp4 raw."""
    root.mkdir()
    results: dict[str, Any] = make_study(root)
    results["runs"]["exp1"]["input"] = results["runs"]["exp3"]["input"] = "gray+seg"
    results["runs"]["exp3"]["target"] = results["runs"]["exp4"]["target"] = "raw"
    (root / "results.json").write_text(json.dumps(results))


def test_two_images_establish_nothing(tmp_path: Path) -> None:
    """Two test images, +1.05 dB on both: the interval excludes 0, but of the 4 sign patterns
    2 are as extreme (p = 0.5), so the claim is not established."""
    _study(tmp_path / "study")
    _with_psnr(tmp_path / "study", {"exp1": [21.0, 21.2], "exp2": [20.0, 20.1]})
    claim = {c.id: c for c in study_claims(read_results(tmp_path / "study"))}["seg-exact-post"]
    assert claim.low > 0 and claim.p_value == pytest.approx(0.5)  # type: ignore[operator]
    assert claim.verdict == "not established" and claim.images == 2


def test_every_verdict_path_from_a_study(tmp_path: Path) -> None:
    """Hand-made per-image PSNR on 8 images: exp1 vs exp2 held, exp3 vs exp4 contradicted, the
    best run within 0.3 dB of SGBM post (comparable: held), predicted labels skipped."""
    root = tmp_path / "study"
    _study(root)
    results = json.loads((root / "results.json").read_text())
    _widen(results)
    (root / "results.json").write_text(json.dumps(results))
    _with_psnr(root, {"exp1": [21.0 + 0.02 * i for i in range(8)],
                      "exp2": [20.0 + 0.01 * i for i in range(8)], "exp3": [18.0] * 8,
                      "exp4": [19.0 + 0.05 * i for i in range(8)]})  # fmt: skip
    loaded = read_results(root)
    sgbm = loaded.baselines["sgbm_post"].seeds["none"].per_image["exact"]
    best = loaded.runs[loaded.best].seeds["0"].per_image["exact"]
    assert loaded.best == "exp2"
    for i, name in enumerate(best):  # the best run within +-0.3 dB of stereo, alternating
        sgbm[name]["psnr"] = best[name]["psnr"] + (0.3 if i % 2 else -0.3)  # type: ignore[operator]
    claims = {c.id: c for c in study_claims(loaded)}
    held = claims["seg-exact-post"]  # exp1 - exp2 = 1 + 0.01 i on image i
    assert held.verdict == "held" and held.difference == pytest.approx(1.035)
    assert held.p_value == pytest.approx(2 / 256) and held.images == 8
    assert claims["seg-exact-raw"].verdict == "contradicted"  # exp3 - exp4 < 0 everywhere
    assert claims["post-vs-raw-gray"].verdict == "held"  # exp2 - exp4 = 1 - 0.04 i > 0
    assert claims["post-vs-raw-gray+seg"].verdict == "held"  # exp1 - exp3 >= 3 dB
    stereo = claims["mono-vs-stereo"]
    assert stereo.kind == "comparable" and stereo.verdict == "held"
    assert stereo.low >= -0.3 and stereo.high <= 0.3  # type: ignore[operator]
    assert stereo.p_within == pytest.approx(1 / 256) and stereo.p_beyond == pytest.approx(1.0)
    assert claims["seg-predicted"].verdict == "skipped"
    assert "seg: predicted" in claims["seg-predicted"].reason
    assert claims["merged-vs-voting"].verdict in ("held", "not established", "contradicted")
    _with_psnr(root, {"exp1": [21.0, 19.0] * 4, "exp2": [20.0] * 8})  # +1 and -1: includes 0
    claims = {c.id: c for c in study_claims(read_results(root))}
    assert claims["seg-exact-post"].verdict == "not established"
    assert claims["seg-exact-post"].p_value == pytest.approx(1.0)
    no_ablation = json.loads((root / "results.json").read_text())
    no_ablation["ablation"] = None
    (root / "results.json").write_text(json.dumps(no_ablation))
    claims = {c.id: c for c in study_claims(read_results(root))}
    assert claims["merged-vs-parts"].verdict == "skipped" and "--ablation" in claims[
        "merged-vs-parts"].reason  # fmt: skip
