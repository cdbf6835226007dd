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


def sign_flip_p(diff: np.ndarray, permutations: int = PERMUTATIONS, seed: int = 0) -> float:
    """Two-sided p-value of a paired sign-flip test on the per-image differences (each image's
    difference averaged over seeds): exact for up to EXACT_UP_TO images, else Monte Carlo
    with the (k + 1) / (n + 1) estimate."""
    d = np.asarray(diff, dtype=np.float64)
    per_image = d.mean(axis=0) if d.ndim == 2 else d  # (I,)
    n = per_image.size
    observed = abs(per_image.mean())
    tolerance = 1e-12 * max(1.0, float(np.abs(per_image).max(initial=0.0)))
    if n <= EXACT_UP_TO:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))  # (2**n, I)
        stats = np.abs(signs @ per_image) / n
        return float(np.mean(stats >= observed - tolerance))
    rng = np.random.default_rng(seed)
    hits = 0
    for start in range(0, permutations, 1024):
        k = min(1024, permutations - start)
        signs = rng.choice((-1.0, 1.0), size=(k, n))
        hits += int(np.sum(np.abs(signs @ per_image) / n >= observed - tolerance))
    return (hits + 1) / (permutations + 1)


def verdict(low: float, high: float, kind: str, margin: float = 0.0) -> Verdict:
    """The rule of docs/study.md. ``better``: held when the interval lies above 0,
    contradicted when below, else not established. ``comparable``: held when the interval
    lies inside [-margin, margin], contradicted when wholly outside it, else not established."""
    if kind == "better":
        if low > 0:
            return "held"
        return "contradicted" if high < 0 else "not established"
    if -margin <= low and high <= margin:
        return "held"
    if low > margin or high < -margin:
        return "contradicted"
    return "not established"
