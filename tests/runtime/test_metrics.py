"""Depth metrics: hand-computed cases, independent references, edge cases and the tables."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.stats
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchmetrics.functional import mean_absolute_error, mean_squared_error, pearson_corrcoef
from torchmetrics.functional.image import peak_signal_noise_ratio

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.infer.metrics import (
    HIGHER_IS_BETTER,
    MAX_DB,
    METRIC_KEYS,
    MetricAccumulator,
    batch_metrics,
    format_kitti_table,
    format_table,
    image_metrics,
)


def _scene(seed: int, shape: tuple[int, int] = (40, 64), density: float = 1.0) -> tuple:
    """A depth-like ground truth (0 = invalid) and a noisy prediction, in metres."""
    rng = np.random.default_rng(seed)
    rows = np.linspace(5, 95, shape[0])[:, None] * (1 + 0.2 * rng.random(shape))
    gt = np.where(rng.random(shape) < density, rows, 0.0)
    pred = np.clip(rows * rng.lognormal(0, 0.15, shape), 0, 120)
    return pred, gt


def test_keys_and_directions() -> None:
    assert METRIC_KEYS == tuple(
        "psnr mse rmse snr mae ssim uqi pcc abs_rel sq_rel rmse_m rmse_log a1 a2 a3".split()
    )
    assert set(HIGHER_IS_BETTER) == set(METRIC_KEYS)
    higher = {k for k, v in HIGHER_IS_BETTER.items() if v}
    assert higher == {"psnr", "snr", "ssim", "uqi", "pcc", "a1", "a2", "a3"}


def test_hand_computed_two_by_two_constant_truth() -> None:
    gt = np.full((2, 2), 40.0)  # normalised 0.5 everywhere
    pred = np.array([[40.0, 40.0], [40.0, 48.0]])  # one pixel at 0.6
    r = image_metrics(pred, gt)
    assert list(r) == list(METRIC_KEYS)
    assert r["mse"] == pytest.approx(0.01 / 4)
    assert r["rmse"] == pytest.approx(0.05)
    assert r["mae"] == pytest.approx(0.025)
    assert r["psnr"] == pytest.approx(10 * math.log10(400))
    assert r["snr"] == pytest.approx(20.0)  # 10 log10(4 * 0.25 / 0.01)
    assert r["pcc"] is None  # constant truth
    assert r["uqi"] is None  # no pixel left once the 5-pixel border is dropped
    assert r["abs_rel"] == pytest.approx(0.05)  # (8 / 40) / 4
    assert r["sq_rel"] == pytest.approx(0.4)  # (64 / 40) / 4
    assert r["rmse_m"] == pytest.approx(4.0)
    assert r["rmse_log"] == pytest.approx(math.log(1.2) / 2)
    assert (r["a1"], r["a2"], r["a3"]) == (1.0, 1.0, 1.0)


def test_hand_computed_two_by_two_with_a_hole() -> None:
    gt = np.array([[10.0, 20.0], [0.0, 40.0]])  # the 0 is invalid
    pred = np.array([[20.0, 20.0], [99.0, 30.0]])
    r = image_metrics(pred, gt)
    # normalised: gt 0.125 0.25 0.5, pred 0.25 0.25 0.375
    assert r["mse"] == pytest.approx(2 * 0.125**2 / 3)
    assert r["mae"] == pytest.approx(0.25 / 3)
    assert r["snr"] == pytest.approx(10 * math.log10((0.125**2 + 0.25**2 + 0.5**2) / 0.03125))
    assert r["pcc"] == pytest.approx(15 / math.sqrt(42 * 6))  # centred: [-4,-1,5], [-1,-1,2]
    assert r["abs_rel"] == pytest.approx(1.25 / 3)
    assert r["sq_rel"] == pytest.approx(12.5 / 3)
    assert r["rmse_m"] == pytest.approx(math.sqrt(200 / 3))
    assert r["rmse_log"] == pytest.approx(math.sqrt((math.log(2) ** 2 + math.log(4 / 3) ** 2) / 3))
    assert (r["a1"], r["a2"], r["a3"]) == pytest.approx((1 / 3, 2 / 3, 2 / 3))  # thresh 2, 1, 4/3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dense_elementwise_metrics_equal_torchmetrics(seed: int) -> None:
    pred, gt = _scene(seed)
    r = image_metrics(pred, gt)
    p = torch.from_numpy(np.clip(pred / 80, 0, 1))
    g = torch.from_numpy(np.clip(gt / 80, 0, 1))
    assert r["mse"] == pytest.approx(float(mean_squared_error(p, g)), rel=1e-9)
    assert r["mae"] == pytest.approx(float(mean_absolute_error(p, g)), rel=1e-9)
    assert r["psnr"] == pytest.approx(float(peak_signal_noise_ratio(p, g, data_range=1.0)))
    assert r["pcc"] == pytest.approx(float(pearson_corrcoef(p.flatten(), g.flatten())), abs=1e-9)
    assert r["rmse"] == pytest.approx(math.sqrt(r["mse"]))  # type: ignore[arg-type]


@pytest.mark.parametrize("density", [1.0, 0.3, 0.05])
def test_sparse_pcc_and_snr_against_numpy_and_scipy(density: float) -> None:
    pred, gt = _scene(3, density=density)
    r = image_metrics(pred, gt)
    m = gt > 0
    p, g = np.clip(pred[m] / 80, 0, 1), np.clip(gt[m] / 80, 0, 1)
    assert r["pcc"] == pytest.approx(scipy.stats.pearsonr(p, g).statistic, abs=1e-9)
    assert r["snr"] == pytest.approx(10 * np.log10((g**2).sum() / ((g - p) ** 2).sum()))
    assert r["mse"] == pytest.approx(((p - g) ** 2).mean())


def compute_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """monodepth2's compute_errors (evaluate_depth.py), transcribed."""
    thresh = np.maximum((gt / pred), (pred / gt))
    a1 = (thresh < 1.25).mean()
    a2 = (thresh < 1.25**2).mean()
    a3 = (thresh < 1.25**3).mean()
    rmse = np.sqrt(((gt - pred) ** 2).mean())
    rmse_log = np.sqrt(((np.log(gt) - np.log(pred)) ** 2).mean())
    abs_rel = np.mean(np.abs(gt - pred) / gt)
    sq_rel = np.mean(((gt - pred) ** 2) / gt)
    return dict(abs_rel=abs_rel, sq_rel=sq_rel, rmse_m=rmse, rmse_log=rmse_log, a1=a1, a2=a2, a3=a3)


def _monodepth2(pred: np.ndarray, gt: np.ndarray, median_scaling: bool) -> dict[str, float]:
    """monodepth2's evaluation of one image, with our (1e-3, 80] ground-truth range."""
    mask = (gt > 1e-3) & (gt <= 80)
    p, g = pred[mask], gt[mask]
    if median_scaling:
        p = p * np.median(g) / np.median(p)
    return compute_errors(g, np.clip(p, 1e-3, 80))


@pytest.mark.parametrize("median_scaling", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_kitti_metrics_equal_monodepth2(seed: int, median_scaling: bool) -> None:
    rng = np.random.default_rng(seed)
    pred, gt = _scene(seed, density=0.4)
    gt[0, :5] = [1e-4, 1e-3, 80.0, 80.5, 200.0]  # outside, on and beyond the range
    pred[1, :3] = [-3.0, 0.0, 500.0]  # clamped to [1e-3, 80]
    pred *= 1 + 2 * median_scaling * rng.random()
    r = image_metrics(pred, gt, median_scaling=median_scaling)
    ref = _monodepth2(pred, gt, median_scaling)
    for key, value in ref.items():
        assert r[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_median_scaling_removes_a_global_scale() -> None:
    _, gt = _scene(4)
    gt = np.clip(gt, 1, 80)
    plain = image_metrics(gt * 0.5, gt)
    scaled = image_metrics(gt * 0.5, gt, median_scaling=True)
    assert plain["abs_rel"] == pytest.approx(0.5)
    assert scaled["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    assert scaled["a1"] == 1.0
    assert scaled["psnr"] == plain["psnr"]  # median scaling only touches the KITTI metrics


def test_perfect_prediction() -> None:
    _, gt = _scene(5, density=0.6)
    r = image_metrics(gt.copy(), gt)
    assert r["mse"] == 0.0 and r["rmse"] == 0.0 and r["mae"] == 0.0
    assert r["psnr"] == MAX_DB and r["snr"] == MAX_DB
    assert r["ssim"] == pytest.approx(1.0, abs=1e-12)
    assert r["pcc"] == pytest.approx(1.0, abs=1e-12)
    assert r["abs_rel"] == 0.0 and r["sq_rel"] == 0.0 and r["rmse_log"] == 0.0
    assert (r["a1"], r["a2"], r["a3"]) == (1.0, 1.0, 1.0)
    json.dumps(r, allow_nan=False)  # strict JSON: no inf, no NaN


def test_constant_maps_give_null_pcc_and_no_crash() -> None:
    _, gt = _scene(6)
    flat = image_metrics(np.full_like(gt, 30.0), gt)
    assert flat["pcc"] is None
    assert flat["ssim"] is not None and flat["ssim"] < 0.5
    both = image_metrics(np.full((20, 20), 30.0), np.full((20, 20), 30.0))
    assert both["pcc"] is None and both["psnr"] == MAX_DB
    assert both["ssim"] == pytest.approx(1.0)
    assert both["uqi"] == 0.0  # 0/0 in every window: torchmetrics' eps makes it 0
    json.dumps(both, allow_nan=False)


def test_all_invalid_truth_is_a_clear_error() -> None:
    with pytest.raises(DataError, match="no valid pixel"):
        image_metrics(np.ones((8, 8)), np.zeros((8, 8)))
    with pytest.raises(DataError, match="no valid pixel"):
        image_metrics(np.ones((8, 8)), np.ones((8, 8)), np.zeros((8, 8), dtype=bool))
    with pytest.raises(DataError, match="no valid pixel") as info:
        gt = np.ones((2, 1, 8, 8))
        gt[1] = np.nan
        batch_metrics(np.ones((2, 1, 8, 8)), gt, names=["a.png", "b.png"])
    assert str(info.value).startswith("b.png: ")


def test_bad_inputs_are_clear_errors() -> None:
    with pytest.raises(DataError, match="differ in shape"):
        image_metrics(np.ones((8, 9)), np.ones((8, 8)))
    with pytest.raises(DataError, match="mask has shape"):
        image_metrics(np.ones((8, 8)), np.ones((8, 8)), np.ones((4, 4), dtype=bool))
    with pytest.raises(DataError, match="depth map"):
        image_metrics(np.ones((2, 3, 8, 8)), np.ones((2, 3, 8, 8)))
    with pytest.raises(DataError, match="one image"):
        image_metrics(np.ones((2, 8, 8)), np.ones((2, 8, 8)))
    pred = np.ones((8, 8))
    pred[3, 3] = np.nan
    with pytest.raises(DataError, match="not finite at 1 valid pixel") as info:
        image_metrics(pred, np.ones((8, 8)), name="pred/000001_10.png")
    assert str(info.value).startswith("pred/000001_10.png: the prediction")


def test_only_the_kitti_range_empty_gives_null_kitti_metrics() -> None:
    gt = np.full((12, 12), 90.0)  # valid for the paper's metrics (clipped to 1), beyond 80 m
    r = image_metrics(gt, gt)
    assert r["mse"] == 0.0
    assert all(r[k] is None for k in ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "a1", "a2", "a3"))


def test_batch_equals_images_and_torch_equals_numpy() -> None:
    scenes = [_scene(s, density=d) for s, d in ((7, 1.0), (8, 0.2), (9, 0.7))]
    pred = np.stack([p for p, _ in scenes])[:, None]
    gt = np.stack([g for _, g in scenes])[:, None]
    rows = batch_metrics(torch.from_numpy(pred).float(), torch.from_numpy(gt).float())
    for row, (p, g) in zip(rows, scenes, strict=True):
        single = image_metrics(p.astype(np.float32), g.astype(np.float32))
        assert row == pytest.approx(single, rel=1e-9)


def test_accumulator_averages_defined_values_and_counts_them() -> None:
    acc = MetricAccumulator()
    a = dict.fromkeys(METRIC_KEYS, 1.0)
    b = {**dict.fromkeys(METRIC_KEYS, 3.0), "pcc": None}
    acc.add(a)
    acc.add(b)
    mean = acc.mean()
    assert acc.images == 2
    assert mean["mse"] == 2.0 and mean["pcc"] == 1.0
    assert acc.counts["mse"] == 2 and acc.counts["pcc"] == 1
    assert MetricAccumulator().mean() == dict.fromkeys(METRIC_KEYS)
    other = MetricAccumulator()
    other.add({**dict.fromkeys(METRIC_KEYS, 5.0)})
    acc.merge(other)
    assert acc.images == 3 and acc.mean()["mse"] == 3.0 and acc.mean()["pcc"] == 3.0
    with pytest.raises(ValueError, match="unknown metric"):
        acc.add({"psnr_db": 1.0})


@settings(max_examples=50, deadline=None)
@given(st.lists(st.one_of(st.none(), st.floats(-1e6, 1e6)), min_size=1, max_size=20))
def test_accumulator_mean_is_numpy_mean_of_defined_values(values: list[float | None]) -> None:
    acc = MetricAccumulator()
    for v in values:
        acc.add({"ssim": v})
    defined = [v for v in values if v is not None]
    assert acc.counts["ssim"] == len(defined)
    if defined:
        assert acc.mean()["ssim"] == pytest.approx(float(np.mean(defined)), abs=1e-6)
    else:
        assert acc.mean()["ssim"] is None


def _rows() -> dict[str, dict[str, float | None]]:
    """Two methods: 'model' wins everything but PCC, which the constant baseline lacks."""
    model = image_metrics(*_scene(10))
    base_pred = np.full((40, 64), 40.0)
    base = image_metrics(base_pred, _scene(10)[1])
    return {"model": model, "mean depth": base}


def test_paper_table_layout() -> None:
    rows = _rows()
    lines = format_table(rows).splitlines()
    assert lines[0].split() == ["Metric", "model", "mean", "depth"]
    assert set(lines[1]) == {"-", " "}
    labels = [line.split("  ")[0].strip() for line in lines[2:]]
    assert labels == ["PSNR (dB)", "MSE", "RMSE", "SNR (dB)", "MAE", "SSIM", "UQI", "PCC"]
    psnr = lines[2].split()
    assert (
        psnr[-2] == f"{rows['model']['psnr']:.2f}*"
        and psnr[-1] == f"{rows['mean depth']['psnr']:.2f}"
    )
    mse = lines[3].split()
    assert mse[-2].endswith("*") and not mse[-1].endswith("*")  # lower is better
    assert lines[-1].split()[-1] == "-"  # undefined PCC of a constant map
    assert lines[-1].split()[-2].endswith("*")


def test_tables_mark_nothing_with_one_method_and_bold_in_markdown() -> None:
    rows = _rows()
    assert "*" not in format_table({"model": rows["model"]})
    md = format_table(rows, markdown=True).splitlines()
    assert md[0].startswith("| Metric") and set(md[1]) <= set("|-: ")
    assert f"**{rows['model']['ssim']:.4f}**" in md[7]


def test_kitti_table_layout() -> None:
    rows = _rows()
    lines = format_kitti_table(rows).splitlines()
    header = "Method  Abs Rel  Sq Rel  RMSE  RMSE log  d<1.25  d<1.25^2  d<1.25^3"
    assert " ".join(lines[0].split()) == " ".join(header.split())
    assert lines[2].split()[0] == "model" and lines[3].startswith("mean depth")
    assert lines[2].split()[1] == f"{rows['model']['abs_rel']:.3f}*"
    assert len(lines) == 4
