"""The seed-level statistics of the claims against statsmodels and scipy: the crossed
random-effects model (MixedLM's REML fit, Satterthwaite's df from the ANOVA table), the seed
sign-flip test, Holm's adjustment, the minimum detectable effect and the verdict rule."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
import scipy.stats
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm
from statsmodels.stats.multitest import multipletests

from spdnn_compiler.runtime.study.stats import (
    crossed_model,
    detectable,
    equivalence_p,
    holm,
    p_text,
    seed_sign_flip_p,
    t_p,
    verdict,
)


def _grid(seeds: int, images: int, sd_seed: float, sd_image: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.normal(0, sd_seed, (seeds, 1))
    b = rng.normal(0, sd_image, (1, images))
    return 0.4 + a + b + rng.normal(0, 0.3, (seeds, images))


def _frame(d: np.ndarray) -> pd.DataFrame:
    s, i = d.shape
    seeds, images = np.repeat(np.arange(s), i), np.tile(np.arange(i), s)
    return pd.DataFrame({"d": d.ravel(), "seed": seeds.astype(str), "image": images.astype(str)})


def test_crossed_model_matches_statsmodels_mixedlm() -> None:
    """On a balanced grid with every variance component positive, the ANOVA estimates are
    REML's: statsmodels' MixedLM (seeds and images as crossed variance components) gives the
    same components and the same standard error of the mean."""
    d = _grid(5, 12, 0.8, 0.5, seed=1)
    fit = crossed_model(d)
    frame = _frame(d).assign(g=1)  # one group: seeds and images crossed within it
    vc = {"seed": "0 + C(seed)", "image": "0 + C(image)"}
    model = smf.mixedlm("d ~ 1", frame, groups="g", re_formula="0", vc_formula=vc)
    ref = model.fit(reml=True)
    names = list(ref.model.exog_vc.names)
    components = dict(zip(names, ref.vcomp, strict=True))
    assert fit.seed_var == pytest.approx(components["seed"], rel=2e-3)
    assert fit.image_var == pytest.approx(components["image"], rel=2e-3)
    assert fit.residual_var == pytest.approx(ref.scale, rel=2e-3)
    assert fit.mean == pytest.approx(ref.fe_params["Intercept"], abs=1e-9)
    assert fit.se == pytest.approx(ref.bse_fe["Intercept"], rel=2e-3)


def test_satterthwaite_df_from_the_anova_table() -> None:
    """The df of SE^2 = (MS_seed + MS_image - MS_resid) / (S I) by Satterthwaite's formula, the
    mean squares taken from statsmodels' two-way ANOVA table; p from the t distribution."""
    d = _grid(4, 9, 0.6, 0.4, seed=2)
    s, i = d.shape
    table = anova_lm(smf.ols("d ~ C(seed) + C(image)", _frame(d)).fit())
    ms = table["mean_sq"].to_numpy()  # seed, image, residual
    df = table["df"].to_numpy()
    var = (ms[0] + ms[1] - ms[2]) / (s * i)
    satterthwaite = (ms[0] + ms[1] - ms[2]) ** 2 / (ms**2 / df).sum()
    fit = crossed_model(d)
    assert fit.se == pytest.approx(np.sqrt(var), rel=1e-9)
    assert fit.df == pytest.approx(satterthwaite, rel=1e-9)
    t = d.mean() / np.sqrt(var)
    assert t_p(fit) == pytest.approx(2 * scipy.stats.t.sf(abs(t), satterthwaite), rel=1e-9)


def test_one_image_is_the_seed_level_t_test_and_one_seed_is_no_test() -> None:
    """With one value per seed the model is scipy's one-sample t-test over the seeds; with one
    seed the seed variance is unknown: no p, no detectable effect."""
    values = np.array([[1.2], [0.3], [0.9], [-0.1], [0.7]])
    ref = scipy.stats.ttest_1samp(values[:, 0], 0.0)
    fit = crossed_model(values)
    assert t_p(fit) == pytest.approx(ref.pvalue, rel=1e-9) and fit.df == 4
    one = crossed_model(np.array([[0.5, 0.7, 0.9]]))
    assert t_p(one) is None and detectable(one) is None and equivalence_p(one, 0.5) is None


def test_seed_variance_widens_the_test() -> None:
    """The same image-level spread with seeds that disagree: the test no longer rejects."""
    agree = _grid(3, 30, 0.0, 0.3, seed=3)
    disagree = agree + np.array([[-1.5], [0.0], [1.8]])
    assert t_p(crossed_model(agree)) < 1e-4  # type: ignore[operator]
    assert t_p(crossed_model(disagree)) > 0.05  # type: ignore[operator]
    assert crossed_model(disagree).seed_share > 0.8


def test_seed_sign_flip_is_exact_and_monte_carlo_beyond() -> None:
    """Up to 16 seeds every sign pattern of the seeds' means (scipy's exact permutation test);
    3 seeds can never go below 2/8; beyond 16 seeds a Monte Carlo p, shown as a bound."""
    d = _grid(6, 5, 0.5, 0.2, seed=4)
    means = (d.mean(axis=1),)
    ref = scipy.stats.permutation_test(
        means, np.mean, permutation_type="samples", n_resamples=np.inf
    )
    flip = seed_sign_flip_p(d)
    assert flip.value == pytest.approx(ref.pvalue, abs=1e-12) and flip.resamples is None
    three = np.array([[1.0], [2.0], [3.0]])
    extreme = sum(abs(np.dot(s, three[:, 0])) >= 6 for s in itertools.product((1, -1), repeat=3))
    assert seed_sign_flip_p(three).value == extreme / 8 == 0.25
    many = np.full((20, 2), 1.0)
    mc = seed_sign_flip_p(many, permutations=999)
    assert mc.resamples == 999 and mc.value == pytest.approx(1 / 1000)
    assert p_text(mc.value, mc.resamples) == "< 1/1000"
    assert p_text(0.0312) == "0.031" and p_text(None) == "-"


def test_holm_matches_statsmodels() -> None:
    p = [0.01, 0.04, 0.03, 0.2, 0.005, None, 0.5]
    ref = multipletests([x for x in p if x is not None], method="holm")[1]
    got = [x for x in holm(p) if x is not None]
    assert got == pytest.approx(list(ref), abs=1e-12)
    assert holm(p)[5] is None


def test_minimum_detectable_effect_has_80_percent_power() -> None:
    """At a true difference of the MDE the two-sided t-test at 0.05 rejects with about 80 %
    probability (noncentral t, scipy); the TOST margin likewise establishes a zero gap."""
    fit = crossed_model(_grid(3, 30, 0.6, 0.3, seed=5))
    mde = detectable(fit)
    assert mde is not None
    crit = scipy.stats.t.ppf(0.975, fit.df)
    nc = mde / fit.se
    power = scipy.stats.nct.sf(crit, fit.df, nc) + scipy.stats.nct.cdf(-crit, fit.df, nc)
    assert power == pytest.approx(0.80, abs=1e-6)
    margin = detectable(fit, "comparable")
    assert margin is not None
    q = scipy.stats.t.ppf(0.95, fit.df)  # TOST at a zero gap: both one-sided tests reject
    tost = 2 * scipy.stats.nct.sf(q, fit.df, margin / fit.se) - 1
    assert tost == pytest.approx(0.80, abs=1e-6)


@pytest.mark.parametrize(
    ("kind", "interval", "p", "mde", "expected"),
    [
        ("better", (0.1, 0.5), 0.01, 0.3, "held"),
        ("better", (0.1, 0.5), 0.2, 0.3, "not established"),  # the interval alone is not enough
        ("better", (0.1, 0.5), 0.2, 0.9, "underpowered"),  # MDE above the 0.5 dB of interest
        ("better", (0.1, 0.5), None, None, "underpowered"),  # one seed
        ("better", (-0.5, -0.1), 0.01, 0.3, "contradicted"),
        ("comparable", (-0.3, 0.4), 0.01, 0.3, "held"),
        ("comparable", (-0.3, 0.7), 0.01, 0.3, "not established"),
        ("comparable", (-4.5, -3.5), 0.01, 1.9, "contradicted"),
        ("comparable", (-0.3, 0.4), 0.3, 0.7, "underpowered"),
    ],
)
def test_verdict_rule(
    kind: str, interval: tuple[float, float], p: float | None, mde: float | None, expected: str
) -> None:
    assert verdict(kind, interval, p, mde, 0.5, 0.5) == expected


def test_the_model_interval_is_the_t_interval() -> None:
    """With one value per seed the model's interval is scipy's one-sample t interval; without
    a seed-level SE there is none."""
    from spdnn_compiler.runtime.study.stats import t_interval

    values = np.array([1.2, 0.3, 0.9, -0.1, 0.7])
    fit = crossed_model(values[:, None])
    ref = scipy.stats.ttest_1samp(values, 0.0).confidence_interval(0.95)
    assert t_interval(fit.mean, fit.se, fit.df) == pytest.approx((ref.low, ref.high), rel=1e-9)
    assert t_interval(0.5, None, None) is None
