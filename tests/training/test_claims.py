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
from spdnn_compiler.runtime.study.results import Method, read_results
from spdnn_compiler.runtime.study.stats import bootstrap_interval, paired, sign_flip_p, verdict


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
    ("low", "high", "kind", "expected"),
    [
        (0.1, 0.5, "better", "held"),
        (-0.1, 0.5, "better", "not established"),
        (-0.5, -0.1, "better", "contradicted"),
        (-0.3, 0.4, "comparable", "held"),
        (-0.3, 0.7, "comparable", "not established"),
        (0.6, 0.9, "comparable", "contradicted"),
        (-4.5, -3.5, "comparable", "contradicted"),
    ],
)
def test_verdict_rule(low: float, high: float, kind: str, expected: str) -> None:
    """The rule of docs/study.md (comparable: within ± 0.5)."""
    assert verdict(low, high, kind, 0.5) == expected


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


def _with_psnr(study: Path, values: dict[str, tuple[float, float]]) -> None:
    """Set the exact-truth PSNR of each named run's two images (both seeds alike)."""
    results = json.loads((study / "results.json").read_text())
    for run, (first, second) in values.items():
        for seed in results["runs"][run]["seeds"].values():
            rows = seed["per_image"]["exact"]
            for name, value in zip(rows, (first, second), strict=True):
                rows[name]["psnr"] = value
    (study / "results.json").write_text(json.dumps(results))


def test_every_verdict_path_from_a_study(tmp_path: Path) -> None:
    """Hand-made per-image PSNR: exp1 vs exp2 held, exp3 vs exp4 contradicted, the best run
    against SGBM post not established, predicted labels skipped (no segmentation model)."""
    root = tmp_path / "study"
    root.mkdir()
    results: dict[str, Any] = make_study(root)
    results["runs"]["exp1"]["input"] = results["runs"]["exp3"]["input"] = "gray+seg"
    results["runs"]["exp3"]["target"] = results["runs"]["exp4"]["target"] = "raw"
    (root / "results.json").write_text(json.dumps(results))
    _with_psnr(root, {"exp1": (21.0, 21.2), "exp2": (20.0, 20.1), "exp3": (18.0, 18.0),
                      "exp4": (19.0, 19.5)})  # fmt: skip
    loaded = read_results(root)
    sgbm = loaded.baselines["sgbm_post"].seeds["none"].per_image["exact"]
    best = loaded.runs[loaded.best].seeds["0"].per_image["exact"]
    assert loaded.best == "exp2"
    for name in best:  # the best run within +-0.3 dB of stereo, one image each side
        sgbm[name]["psnr"] = best[name]["psnr"] + (0.3 if name == "000001_10" else -0.3)  # type: ignore[operator]
    claims = {c.id: c for c in study_claims(loaded)}
    assert claims["seg-exact-post"].verdict == "held"  # exp1 - exp2 = +1.05 dB on both images
    assert claims["seg-exact-post"].difference == pytest.approx(1.05)
    assert claims["seg-exact-raw"].verdict == "contradicted"  # exp3 - exp4 < 0 everywhere
    assert claims["post-vs-raw-gray"].verdict == "held"  # exp2 - exp4 = +0.8 dB
    assert claims["post-vs-raw-gray+seg"].verdict == "held"  # exp1 - exp3 = +3.1 dB
    stereo = claims["mono-vs-stereo"]
    assert stereo.kind == "comparable" and stereo.verdict == "held"
    assert stereo.low == pytest.approx(-0.3) and stereo.high == pytest.approx(0.3)
    assert claims["seg-predicted"].verdict == "skipped"
    assert "segmentation model" in claims["seg-predicted"].reason
    assert claims["merged-vs-voting"].verdict in ("held", "not established", "contradicted")
    _with_psnr(root, {"exp1": (21.0, 19.0), "exp2": (20.0, 20.0)})  # +1 and -1: includes 0
    claims = {c.id: c for c in study_claims(read_results(root))}
    assert claims["seg-exact-post"].verdict == "not established"
    assert claims["seg-exact-post"].p_value == pytest.approx(1.0)
    no_ablation = json.loads((root / "results.json").read_text())
    no_ablation["ablation"] = None
    (root / "results.json").write_text(json.dumps(no_ablation))
    claims = {c.id: c for c in study_claims(read_results(root))}
    assert claims["merged-vs-parts"].verdict == "skipped" and "--ablation" in claims[
        "merged-vs-parts"].reason  # fmt: skip
