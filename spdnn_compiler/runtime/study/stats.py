"""Paired statistics for the claims: differences per (seed, image), a bootstrap interval over
images and seeds, a sign-flip permutation test, and the verdict rule of docs/study.md.

numpy only (scipy checks these in the tests). Everything is seeded: the same inputs give the
same interval and p-value.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .results import NO_SEED, Method, Verdict

BOOTSTRAP = 4000  # resamples
PERMUTATIONS = 20000  # sign flips drawn when the exact enumeration is too large
EXACT_UP_TO = 16  # images: 2**16 sign patterns are enumerated exactly
LEVEL = 0.95
ALPHA = 0.05  # the paired test's level (held and contradicted need p below it)
_CHUNK = 1 << 22  # elements of one bootstrap block


@dataclass(frozen=True)
class Paired:
    """Differences a - b on the seeds and images both have: shape (seeds, images)."""

    diff: np.ndarray  # (S, I) float64
    seeds: list[str]
    images: list[str]


def paired(a: Method, b: Method, truth: str, metric: str, sign: float = 1.0) -> Paired:
    """``sign * (a - b)`` per (seed, image); a deterministic method pairs with every seed.

    An image is kept when the metric is defined for it in both methods at every seed.
    """

    def table(m: Method) -> dict[str, dict[str, float | None]]:
        return {
            seed: {name: row.get(metric) for name, row in s.per_image.get(truth, {}).items()}  # type: ignore[call-overload]
            for seed, s in m.seeds.items()
        }

    ta, tb = table(a), table(b)
    if set(ta) == {NO_SEED} and set(tb) == {NO_SEED}:
        seeds = [NO_SEED]
    elif set(ta) == {NO_SEED}:
        seeds = sorted(tb, key=_seed_order)
        ta = dict.fromkeys(seeds, ta[NO_SEED])
    elif set(tb) == {NO_SEED}:
        seeds = sorted(ta, key=_seed_order)
        tb = dict.fromkeys(seeds, tb[NO_SEED])
    else:
        seeds = sorted(set(ta) & set(tb), key=_seed_order)
    images = sorted(set.intersection(*(set(ta[s]) & set(tb[s]) for s in seeds)) if seeds else set())
    images = [
        i for i in images if all(ta[s][i] is not None and tb[s][i] is not None for s in seeds)
    ]
    diff = np.array(
        [[float(ta[s][i]) - float(tb[s][i]) for i in images] for s in seeds],  # type: ignore[arg-type]
        dtype=np.float64,
    ).reshape(len(seeds), len(images))
    return Paired(sign * diff, seeds, images)


def _seed_order(seed: str) -> tuple[int, str]:
    return (int(seed), "") if seed.isdigit() else (1 << 62, seed)


def bootstrap_interval(
    diff: np.ndarray, resamples: int = BOOTSTRAP, level: float = LEVEL, seed: int = 0
) -> tuple[float, float]:
    """Percentile interval of the mean of ``diff`` (seeds, images), resampling both with
    replacement: each resample draws S seeds and I images and averages their grid."""
    d = np.asarray(diff, dtype=np.float64)
    s, i = d.shape
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    step = max(1, _CHUNK // max(1, s * i))
    for start in range(0, resamples, step):
        n = min(step, resamples - start)
        rows = rng.integers(0, s, (n, s))  # (n, S) seeds drawn
        cols = rng.integers(0, i, (n, i))  # (n, I) images drawn
        grid = d[rows[:, :, None], cols[:, None, :]]  # (n, S, I)
        means[start : start + n] = grid.mean(axis=(1, 2))
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


def _flip_stats(per_image: np.ndarray, permutations: int, seed: int) -> tuple[np.ndarray, bool]:
    """The mean of ``per_image`` under every sign pattern (exact up to EXACT_UP_TO images) or
    under ``permutations`` random ones; True when exact."""
    n = per_image.size
    if n <= EXACT_UP_TO:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))  # (2**n, I)
        return signs @ per_image / n, True
    rng = np.random.default_rng(seed)
    out = np.empty(permutations)
    for start in range(0, permutations, 1024):
        k = min(1024, permutations - start)
        out[start : start + k] = rng.choice((-1.0, 1.0), size=(k, n)) @ per_image / n
    return out, False


def _per_image(diff: np.ndarray) -> np.ndarray:
    d = np.asarray(diff, dtype=np.float64)
    return d.mean(axis=0) if d.ndim == 2 else d  # (I,): each image averaged over the seeds


def _p(hits: int, total: int, exact: bool) -> float:
    return hits / total if exact else (hits + 1) / (total + 1)


def sign_flip_p(diff: np.ndarray, permutations: int = PERMUTATIONS, seed: int = 0) -> float:
    """Two-sided p-value of a paired sign-flip test on the per-image differences (each image's
    difference averaged over seeds): exact for up to EXACT_UP_TO images, else Monte Carlo
    with the (k + 1) / (n + 1) estimate."""
    per_image = _per_image(diff)
    observed = abs(per_image.mean()) if per_image.size else 0.0
    tolerance = 1e-12 * max(1.0, float(np.abs(per_image).max(initial=0.0)))
    stats, exact = _flip_stats(per_image, permutations, seed)
    return _p(int(np.sum(np.abs(stats) >= observed - tolerance)), stats.size, exact)


def one_sided_p(diff: np.ndarray, shift: float, above: bool, permutations: int = PERMUTATIONS,
                seed: int = 0) -> float:  # fmt: skip
    """p-value of the sign-flip test of "the mean difference is above ``shift``" (``above``)
    or below it: the per-image differences minus ``shift`` are sign-flipped (the null: they
    are symmetric about ``shift``) and the share of patterns at least as far on that side is
    the p-value."""
    centred = _per_image(diff) - shift
    sign = 1.0 if above else -1.0
    observed = sign * centred.mean() if centred.size else 0.0
    tolerance = 1e-12 * max(1.0, float(np.abs(centred).max(initial=0.0)))
    stats, exact = _flip_stats(centred, permutations, seed)
    return _p(int(np.sum(sign * stats >= observed - tolerance)), stats.size, exact)


def equivalence_p(diff: np.ndarray, margin: float) -> float:
    """Two one-sided sign-flip tests (TOST) of "the mean difference lies within ± ``margin``":
    the larger of the p-values of "above -margin" and "below +margin"."""
    return max(one_sided_p(diff, -margin, True), one_sided_p(diff, margin, False))


def beyond_p(diff: np.ndarray, margin: float) -> float:
    """The test of "the mean difference lies outside ± ``margin``" (either side): twice the
    smaller of the one-sided p-values of "above +margin" and "below -margin", at most 1."""
    return min(1.0, 2 * min(one_sided_p(diff, margin, True), one_sided_p(diff, -margin, False)))


def verdict(low: float, high: float, kind: str, margin: float = 0.0, p: float = 0.0,
            p_within: float = 1.0, p_beyond: float = 1.0) -> Verdict:  # fmt: skip
    """The rule of docs/study.md: an interval and a test must agree.

    ``better``: held when the 95 % interval lies above 0 and the paired test's two-sided ``p``
    is below ALPHA; contradicted when the interval lies below 0 and p < ALPHA; else not
    established. ``comparable``: held when the interval lies inside [-margin, margin] and the
    equivalence test's ``p_within`` < ALPHA; contradicted when the interval lies wholly outside
    the band and ``p_beyond`` < ALPHA; else not established."""
    if kind == "better":
        if low > 0 and p < ALPHA:
            return "held"
        return "contradicted" if high < 0 and p < ALPHA else "not established"
    if -margin <= low and high <= margin and p_within < ALPHA:
        return "held"
    if (low > margin or high < -margin) and p_beyond < ALPHA:
        return "contradicted"
    return "not established"
