"""Paired statistics for the claims, with the seed as the unit of replication.

A claim's differences form a (seeds, images) grid: every seed's model is scored on the same
test images, so seeds and images are *crossed* random factors. The analysis (docs/study.md):

- :func:`crossed_model`: the two-way random-effects model d = mu + seed + image + error, its
  variance components from the ANOVA mean squares (REML's estimates on this balanced grid),
  the standard error of the mean and its Satterthwaite degrees of freedom; the t-tests of a
  claim (:func:`t_p`) and its power (:func:`detectable`) follow from it.
- :func:`bootstrap_interval`: the hierarchical bootstrap, seeds first, then images.
- :func:`seed_sign_flip_p`: the exact sign-flip test over the seeds' mean differences.
- :func:`holm`: Holm's step-down adjustment within the pre-registered family.

numpy and scipy's t distribution only (statsmodels checks these in the tests). Everything is
seeded: the same inputs give the same interval and p-values.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.stats

from .results import NO_SEED, Method, Verdict

BOOTSTRAP = 4000  # resamples of the hierarchical bootstrap
PERMUTATIONS = 20000  # sign flips drawn when the exact enumeration is too large
EXACT_UP_TO = 16  # seeds: 2**16 sign patterns are enumerated exactly
LEVEL = 0.95
ALPHA = 0.05  # the family-wise level (Holm) of held and contradicted
POWER = 0.80  # the power of the minimum detectable effect
_CHUNK = 1 << 22  # elements of one bootstrap block


@dataclass(frozen=True)
class Paired:
    """Differences a - b on the seeds and images both have: shape (seeds, images)."""

    diff: np.ndarray  # (S, I) float64
    seeds: list[str]
    images: list[str]


def _table(m: Method, truth: str, metric: str) -> dict[str, dict[str, float | None]]:
    return {
        seed: {name: row.get(metric) for name, row in s.per_image.get(truth, {}).items()}  # type: ignore[call-overload]
        for seed, s in m.seeds.items()
    }


def paired(a: Method, b: Method, truth: str, metric: str, sign: float = 1.0) -> Paired:
    """``sign * (a - b)`` per (seed, image); a deterministic method pairs with every seed.

    An image is kept when the metric is defined for it in both methods at every seed.
    """
    ta, tb = _table(a, truth, metric), _table(b, truth, metric)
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
    common = set.intersection(*(set(ta[s]) & set(tb[s]) for s in seeds)) if seeds else set()
    images = [
        i
        for i in sorted(common)
        if all(ta[s][i] is not None and tb[s][i] is not None for s in seeds)
    ]
    diff = np.array(
        [[float(ta[s][i]) - float(tb[s][i]) for i in images] for s in seeds],  # type: ignore[arg-type]
        dtype=np.float64,
    ).reshape(len(seeds), len(images))
    return Paired(sign * diff, seeds, images)


def _seed_order(seed: str) -> tuple[int, str]:
    return (int(seed), "") if seed.isdigit() else (1 << 62, seed)


@dataclass(frozen=True)
class Crossed:
    """The crossed random-effects fit of a (seeds, images) grid of differences."""

    mean: float
    se: float  # standard error of the mean (seed, image and residual variance)
    df: float  # Satterthwaite degrees of freedom of se**2 (0: not estimable)
    seed_var: float  # variance components (truncated at 0)
    image_var: float
    residual_var: float
    seeds: int = 0

    @property
    def seed_share(self) -> float:
        """The share of the mean's variance that comes from the seeds (sigma_a^2 / S over
        SE^2)."""
        if not self.se or not math.isfinite(self.se) or self.seeds == 0:
            return 0.0
        return min(1.0, self.seed_var / self.seeds / self.se**2)


def crossed_model(diff: np.ndarray) -> Crossed:
    """The model d[s, i] = mu + a_s + b_i + e_si (seeds a, images b, both random).

    On the balanced grid the ANOVA estimates are sigma_a^2 = (MS_A - MS_E) / I, sigma_b^2 =
    (MS_B - MS_E) / S, sigma_e^2 = MS_E (a negative one is set to 0, as REML does), so
    Var(mean) = sigma_a^2 / S + sigma_b^2 / I + sigma_e^2 / (S I), a linear combination of
    mean squares whose degrees of freedom are Satterthwaite's. One seed: df 0 (the seed
    variance cannot be estimated).
    """
    d = np.asarray(diff, dtype=np.float64)
    s, i = d.shape
    grand = float(d.mean())
    if s < 2:
        return Crossed(grand, math.nan, 0.0, math.nan, math.nan, math.nan, s)
    rows, cols = d.mean(axis=1), d.mean(axis=0)
    ms_a = i * float(np.sum((rows - grand) ** 2)) / (s - 1)
    if i < 2:  # one image: the seed-level t-test
        var = ms_a / (s * i)
        return Crossed(grand, math.sqrt(var), float(s - 1), ms_a, 0.0, 0.0, s)
    ms_b = s * float(np.sum((cols - grand) ** 2)) / (i - 1)
    resid = d - rows[:, None] - cols[None, :] + grand
    df_e = (s - 1) * (i - 1)
    ms_e = float(np.sum(resid**2)) / df_e
    coef = {"a": 1.0, "b": 1.0, "e": -1.0}
    if ms_a < ms_e:
        coef["a"], coef["e"] = 0.0, coef["e"] + 1.0
    if ms_b < ms_e:
        coef["b"], coef["e"] = 0.0, coef["e"] + 1.0
    ms = {"a": ms_a, "b": ms_b, "e": ms_e}
    dfs = {"a": float(s - 1), "b": float(i - 1), "e": float(df_e)}
    terms = {k: coef[k] * ms[k] / (s * i) for k in ms}
    var = sum(terms.values())
    spread = sum(t * t / dfs[k] for k, t in terms.items() if t)
    df = var * var / spread if spread > 0 else math.inf
    return Crossed(
        mean=grand,
        se=math.sqrt(max(var, 0.0)),
        df=df,
        seed_var=max(0.0, (ms_a - ms_e) / i),
        image_var=max(0.0, (ms_b - ms_e) / s),
        residual_var=ms_e,
        seeds=s,
    )


def t_p(fit: Crossed, shift: float = 0.0, side: str = "two") -> float | None:
    """The t-test of "mean = shift" (two-sided), "mean > shift" (``greater``) or "mean <
    shift" (``less``) on the crossed model; None when the seed variance is not estimable."""
    if fit.df <= 0 or not math.isfinite(fit.se):
        return None
    if fit.se == 0:
        above = fit.mean > shift
        hit = {"two": fit.mean != shift, "greater": above, "less": fit.mean < shift}[side]
        return 0.0 if hit else 1.0
    t = (fit.mean - shift) / fit.se
    if side == "greater":
        return float(scipy.stats.t.sf(t, fit.df))
    if side == "less":
        return float(scipy.stats.t.cdf(t, fit.df))
    return float(min(1.0, 2 * scipy.stats.t.sf(abs(t), fit.df)))


def t_interval(
    mean: float, se: float | None, df: float | None, level: float = LEVEL
) -> tuple[float, float] | None:
    """The crossed model's ``level`` interval mean +- t_{df} x SE (None without a seed-level
    SE): the seed-aware interval beside the bootstrap's."""
    if se is None or df is None or df <= 0:
        return None
    half = float(scipy.stats.t.ppf((1 + level) / 2, df)) * se
    return mean - half, mean + half


def equivalence_p(fit: Crossed, margin: float) -> float | None:
    """TOST of "the mean lies within +- margin": the larger of the one-sided t-tests' p."""
    low, high = t_p(fit, -margin, "greater"), t_p(fit, margin, "less")
    return None if low is None or high is None else max(low, high)


def beyond_p(fit: Crossed, margin: float) -> float | None:
    """The test of "the mean lies outside +- margin" (either side): twice the smaller of the
    one-sided p of "above +margin" and "below -margin", at most 1."""
    up, down = t_p(fit, margin, "greater"), t_p(fit, -margin, "less")
    return None if up is None or down is None else min(1.0, 2 * min(up, down))


def _power(nc: float, df: float, crit: float, kind: str) -> float:
    """The power at noncentrality ``nc`` (effect / SE): of the two-sided t-test, or for
    ``comparable`` of the TOST at a true gap of 0 with a margin of ``nc`` SEs."""
    above = float(np.nan_to_num(scipy.stats.nct.sf(crit, df, nc)))
    if kind == "comparable":
        return 2 * above - 1
    return above + float(np.nan_to_num(scipy.stats.nct.sf(crit, df, -nc)))  # + the far side


def detectable(
    fit: Crossed, kind: str = "better", alpha: float = ALPHA, power: float = POWER
) -> float | None:
    """The minimum detectable effect at ``power`` from the observed variance (the noncentral t
    solved for the effect): for ``better`` that of the two-sided test at ``alpha``; for
    ``comparable`` the smallest margin the TOST (each side at ``alpha``) establishes with that
    power at a true gap of 0. None when the seed variance is not estimable."""
    if fit.df <= 0 or not math.isfinite(fit.se):
        return None
    df = min(fit.df, 1e6)
    crit = scipy.stats.t.ppf(1 - alpha / 2 if kind == "better" else 1 - alpha, df)
    upper = 1.0
    while _power(upper, df, crit, kind) < power:
        upper *= 2
    nc = scipy.optimize.brentq(lambda x: _power(x, df, crit, kind) - power, 0.0, upper)
    return float(nc * fit.se)


def bootstrap_interval(
    diff: np.ndarray, resamples: int = BOOTSTRAP, level: float = LEVEL, seed: int = 0
) -> tuple[float, float]:
    """Percentile interval of the mean of ``diff`` (seeds, images) from the hierarchical
    bootstrap: each resample draws S seeds with replacement, then I images with replacement
    within them (one draw for all the drawn seeds: every seed is scored on the same images,
    so an image's effect is shared), and averages that grid."""
    d = np.asarray(diff, dtype=np.float64)
    s, i = d.shape
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    step = max(1, _CHUNK // max(1, s * i))
    for start in range(0, resamples, step):
        n = min(step, resamples - start)
        rows = rng.integers(0, s, (n, s))  # (n, S) seeds drawn
        cols = rng.integers(0, i, (n, i))  # (n, I) images drawn within them
        grid = d[rows[:, :, None], cols[:, None, :]]  # (n, S, I)
        means[start : start + n] = grid.mean(axis=(1, 2))
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


@dataclass(frozen=True)
class FlipP:
    """A sign-flip p-value: exact (``resamples`` None) or Monte Carlo over ``resamples``."""

    value: float
    resamples: int | None = None


def seed_sign_flip_p(diff: np.ndarray, permutations: int = PERMUTATIONS, seed: int = 0) -> FlipP:
    """Two-sided sign-flip test of the seeds' mean differences (each seed's difference averaged
    over the images): exact for up to EXACT_UP_TO seeds (its floor is 2 / 2**S), else Monte
    Carlo with the (k + 1) / (B + 1) estimate."""
    per_seed = np.asarray(diff, dtype=np.float64).mean(axis=1)
    n = per_seed.size
    observed = abs(per_seed.mean()) if n else 0.0
    tolerance = 1e-12 * max(1.0, float(np.abs(per_seed).max(initial=0.0)))
    if n <= EXACT_UP_TO:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))  # (2**n, S)
        stats = signs @ per_seed / max(n, 1)
        return FlipP(float(np.mean(np.abs(stats) >= observed - tolerance)))
    rng = np.random.default_rng(seed)
    hits = 0
    for start in range(0, permutations, 1024):
        k = min(1024, permutations - start)
        stats = rng.choice((-1.0, 1.0), size=(k, n)) @ per_seed / n
        hits += int(np.sum(np.abs(stats) >= observed - tolerance))
    return FlipP((hits + 1) / (permutations + 1), permutations)


def p_text(value: float | None, resamples: int | None = None) -> str:
    """A p-value as shown: a Monte Carlo p at its floor as "< 1/(B+1)", never as a value."""
    if value is None:
        return "-"
    if resamples is not None and value <= 1 / (resamples + 1) + 1e-15:
        return f"< 1/{resamples + 1}"
    return f"{value:.2g}" if value >= 1e-4 else f"{value:.1e}"


def holm(p_values: list[float | None]) -> list[float | None]:
    """Holm's step-down adjusted p-values (None stays None and is not counted in the family):
    the k-th smallest of m is multiplied by m - k + 1, made monotone, capped at 1."""
    ranked = sorted((p, i) for i, p in enumerate(p_values) if p is not None)
    m = len(ranked)
    out: list[float | None] = [None] * len(p_values)
    running = 0.0
    for k, (p, i) in enumerate(ranked):
        running = max(running, min(1.0, (m - k) * p))
        out[i] = running
    return out


def verdict(
    kind: str,
    interval: tuple[float, float],
    p_adjusted: float | None,
    mde: float | None,
    effect: float,
    margin: float = 0.0,
) -> Verdict:
    """The rule of docs/study.md: the interval and the Holm-adjusted test must agree.

    ``better``: held when the interval lies above 0 and ``p_adjusted`` (the two-sided test,
    Holm-adjusted in the family) is below ALPHA; contradicted when the interval lies below 0
    and p < ALPHA. ``comparable``: held when the interval lies inside [-margin, margin] and
    the adjusted equivalence p < ALPHA; contradicted when it lies wholly outside the band and
    the adjusted p of the gap beyond it is below ALPHA (``p_adjusted`` is the test its
    interval points to). Else underpowered when the minimum detectable effect (or margin)
    exceeds ``effect`` (or is unknown), not established otherwise."""
    low, high = interval
    significant = p_adjusted is not None and p_adjusted < ALPHA
    if kind == "better":
        if significant and low > 0:
            return "held"
        if significant and high < 0:
            return "contradicted"
    else:
        if significant and -margin <= low and high <= margin:
            return "held"
        if significant and (low > margin or high < -margin):
            return "contradicted"
    return "underpowered" if mde is None or mde > effect else "not established"
