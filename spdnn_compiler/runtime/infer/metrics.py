"""Depth metrics: the paper's eight on normalised depth and the KITTI ones on metric depth.

Definitions are in docs/metrics.md. Everything is computed per image in float64, then averaged
over images with :class:`MetricAccumulator`. SSIM and UQI use the Gaussian window statistics of
torchmetrics; with sparse ground truth the statistics are taken over valid pixels only
(normalised convolution), so an all-valid mask gives torchmetrics' dense values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

from ...errors import DataError, Location
from ..data.camera import MAX_DEPTH

PAPER_KEYS = ("psnr", "mse", "rmse", "snr", "mae", "ssim", "uqi", "pcc")
KITTI_KEYS = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "a1", "a2", "a3")
METRIC_KEYS = PAPER_KEYS + KITTI_KEYS
HIGHER_IS_BETTER: dict[str, bool] = {
    **dict.fromkeys(("psnr", "snr", "ssim", "uqi", "pcc", "a1", "a2", "a3"), True),
    **dict.fromkeys(("mse", "rmse", "mae", "abs_rel", "sq_rel", "rmse_m", "rmse_log"), False),
}
LABELS = {
    "psnr": "PSNR (dB)",
    "mse": "MSE",
    "rmse": "RMSE",
    "snr": "SNR (dB)",
    "mae": "MAE",
    "ssim": "SSIM",
    "uqi": "UQI",
    "pcc": "PCC",
    "abs_rel": "Abs Rel",
    "sq_rel": "Sq Rel",
    "rmse_m": "RMSE",
    "rmse_log": "RMSE log",
    "a1": "d<1.25",
    "a2": "d<1.25^2",
    "a3": "d<1.25^3",
}
MAX_DB = 100.0  # PSNR and SNR are capped here: a perfect prediction scores 100 dB, not inf
MIN_DEPTH = 1e-3  # metres: the KITTI lower bound of valid ground truth and of predictions
WINDOW, SIGMA, K1, K2 = 11, 1.5, 0.01, 0.03  # torchmetrics' SSIM/UQI defaults (data_range 1)
_TINY_VAR = 1e-12  # window variances below this are rounding noise of a flat window: zero

Metrics = dict[str, float | None]


def _as_batch(x: Any, what: str) -> torch.Tensor:
    """An image or batch as an (N, 1, H, W) tensor; numpy input is copied to a CPU tensor."""
    t = x.detach() if isinstance(x, torch.Tensor) else torch.from_numpy(np.asarray(x))
    if t.ndim == 2:
        t = t[None, None]
    elif t.ndim == 3:
        t = t[:, None]
    if t.ndim != 4 or t.shape[1] != 1 or t.shape[2] == 0 or t.shape[3] == 0:
        shape = tuple(t.shape)
        raise DataError(f"the {what} must be a depth map (H,W) or a batch (N,1,H,W), not {shape}")
    return t


def gaussian_1d(size: int = WINDOW, sigma: float = SIGMA, **kw: Any) -> torch.Tensor:
    """The normalised 1-D Gaussian of torchmetrics; the 2-D window is its outer product."""
    dist = torch.arange((1 - size) / 2, (1 + size) / 2, 1.0, **kw)
    g = torch.exp(-((dist / sigma) ** 2) / 2)
    return g / g.sum()


def _window_stats(x: torch.Tensor, y: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Weighted window means, variances and covariance of x and y over the mask m (float)."""
    pad = WINDOW // 2
    stack = torch.cat([m, m * x, m * y, m * x * x, m * y * y, m * x * y], dim=1)
    if stack.shape[2] > pad and stack.shape[3] > pad:
        stack = F.pad(stack, (pad, pad, pad, pad), mode="reflect")
    else:  # too small to reflect: pixels outside the image are simply invalid
        stack = F.pad(stack, (pad, pad, pad, pad))
    g = gaussian_1d(dtype=x.dtype, device=x.device)
    if stack.device.type == "cpu":  # scipy's C loop: ~20x faster than a float64 grouped conv
        out = torch.from_numpy(_valid_filter(stack.detach().numpy(), g.numpy()))
    else:
        out = F.conv2d(stack, g.view(1, 1, -1, 1).expand(6, 1, WINDOW, 1), groups=6)
        out = F.conv2d(out, g.view(1, 1, 1, -1).expand(6, 1, 1, WINDOW), groups=6)  # separable
    weight = out[:, :1]
    mean = torch.where(weight > 0, out[:, 1:] / weight.clamp_min(1e-300), 0.0)
    mu_x, mu_y, xx, yy, xy = mean.split(1, dim=1)
    var_x = (xx - mu_x * mu_x).clamp_min(0.0)
    var_y = (yy - mu_y * mu_y).clamp_min(0.0)
    var_x = torch.where(var_x < _TINY_VAR, 0.0, var_x)
    var_y = torch.where(var_y < _TINY_VAR, 0.0, var_y)
    cov = torch.where((var_x == 0) | (var_y == 0), 0.0, xy - mu_x * mu_y)
    return mu_x, mu_y, var_x, var_y, cov


def _valid_filter(stack: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The separable window ``g`` over the last two axes, 'valid' part only (as an unpadded
    conv2d): (N,C,H,W) -> (N,C,H-10,W-10)."""
    from scipy.ndimage import correlate1d  # late: ~0.3 s, undeclared (via skimage)

    p = WINDOW // 2
    rows = correlate1d(stack, g, axis=2, mode="constant")[:, :, p:-p]
    return np.asarray(correlate1d(rows, g, axis=3, mode="constant")[..., p:-p])


def _masked_mean(values: torch.Tensor, m: torch.Tensor) -> list[float | None]:
    """Per-image mean of values over the mask; None where the mask is empty."""
    total = (values * m).sum(dim=(1, 2, 3))
    count = m.sum(dim=(1, 2, 3))
    return [float(t / c) if c > 0 else None for t, c in zip(total, count, strict=True)]


def ssim_uqi(
    pred: Any, gt: Any, valid: Any = None
) -> tuple[list[float | None], list[float | None]]:
    """Per-image SSIM and UQI of maps in [0, 1] (data_range 1) over the valid pixels.

    SSIM averages its map over all valid pixels; UQI, as torchmetrics, first drops the map's
    5-pixel border (None when no valid pixel is left).
    """
    x, y = _as_batch(pred, "prediction").double(), _as_batch(gt, "ground truth").double()
    m = torch.ones_like(y) if valid is None else _as_batch(valid, "mask").to(y)
    x, y = torch.where(m > 0, x, 0.0), torch.where(m > 0, y, 0.0)  # NaN at invalid pixels too
    mu_x, mu_y, var_x, var_y, cov = _window_stats(x, y, m)
    c1, c2 = K1**2, K2**2
    num = (2 * mu_x * mu_y + c1) * (2 * cov + c2)
    ssim_map = num / ((mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2))
    eps = torch.finfo(torch.float64).eps
    uqi_map = (2 * mu_x * mu_y) * (2 * cov) / ((mu_x**2 + mu_y**2) * (var_x + var_y) + eps)
    p = WINDOW // 2
    return _masked_mean(ssim_map, m), _masked_mean(uqi_map[..., p:-p, p:-p], m[..., p:-p, p:-p])


def ssim(pred: Any, gt: Any, valid: Any = None) -> list[float | None]:
    """Per-image SSIM of maps in [0, 1] (see :func:`ssim_uqi`)."""
    return ssim_uqi(pred, gt, valid)[0]


def uqi(pred: Any, gt: Any, valid: Any = None) -> list[float | None]:
    """Per-image UQI of maps in [0, 1] (see :func:`ssim_uqi`)."""
    return ssim_uqi(pred, gt, valid)[1]


def _db(signal: float, noise: float) -> float:
    """10·log10(signal / noise), capped to [-MAX_DB, MAX_DB] (a zero noise gives MAX_DB)."""
    if noise <= 0:
        return MAX_DB
    if signal <= 0:
        return -MAX_DB
    return min(max(10 * math.log10(signal / noise), -MAX_DB), MAX_DB)


def _pearson(x: torch.Tensor, y: torch.Tensor) -> float | None:
    """Pearson's r of two 1-D tensors; None when either is constant (r is undefined)."""
    if x.numel() < 2 or bool(x.max() == x.min()) or bool(y.max() == y.min()):
        return None
    xc, yc = x - x.mean(), y - y.mean()
    r = float((xc * yc).sum() / torch.sqrt((xc * xc).sum() * (yc * yc).sum()))
    return min(max(r, -1.0), 1.0)


def kitti_errors(pred_m: torch.Tensor, gt_m: torch.Tensor, max_depth: float = MAX_DEPTH) -> Metrics:
    """monodepth2's ``compute_errors`` on 1-D metric depths (gt already valid, pred clamped)."""
    pred_m = pred_m.clamp(MIN_DEPTH, max_depth)
    thresh = torch.maximum(gt_m / pred_m, pred_m / gt_m)
    diff = gt_m - pred_m
    return {
        "abs_rel": float((diff.abs() / gt_m).mean()),
        "sq_rel": float((diff**2 / gt_m).mean()),
        "rmse_m": float(torch.sqrt((diff**2).mean())),
        "rmse_log": float(torch.sqrt(((gt_m.log() - pred_m.log()) ** 2).mean())),
        "a1": float((thresh < 1.25).double().mean()),
        "a2": float((thresh < 1.25**2).double().mean()),
        "a3": float((thresh < 1.25**3).double().mean()),
    }


def batch_metrics(
    pred_depth_m: Any,
    gt_depth_m: Any,
    valid: Any = None,
    *,
    names: Sequence[str] | None = None,
    median_scaling: bool = False,
    max_depth: float = MAX_DEPTH,
) -> list[Metrics]:
    """All METRIC_KEYS for each image of a batch of metric depth maps (0 in gt = invalid)."""
    pred = _as_batch(pred_depth_m, "prediction").double()
    gt = _as_batch(gt_depth_m, "ground truth").double().to(pred.device)
    if pred.shape != gt.shape:
        shapes = f"{tuple(pred.shape)} and {tuple(gt.shape)}"
        raise DataError(f"the prediction and the ground truth differ in shape: {shapes}")
    m = torch.isfinite(gt) & (gt > 0)
    if valid is not None:
        mask = _as_batch(valid, "mask").to(pred.device)
        if mask.shape != gt.shape:
            raise DataError(f"the mask has shape {tuple(mask.shape)}, not {tuple(gt.shape)}")
        m &= mask.bool()
    for i in range(gt.shape[0]):
        where = Location(names[i]) if names is not None else None
        if not bool(m[i].any()):
            raise DataError("the ground truth has no valid pixel (all 0 or masked out)", where)
        bad = int((~torch.isfinite(pred[i]) & m[i]).sum())
        if bad:
            raise DataError(f"the prediction is not finite at {bad} valid pixel(s)", where)
    pred = torch.where(m, pred, 0.0)
    gt = torch.where(m, gt, 0.0)
    p, g, mf = (pred / max_depth).clamp(0, 1), (gt / max_depth).clamp(0, 1), m.double()
    ssims, uqis = ssim_uqi(p, g, mf)
    rows: list[Metrics] = []
    for i in range(gt.shape[0]):
        pv, gv = p[i][m[i]], g[i][m[i]]
        mse = float(((pv - gv) ** 2).mean())
        row: Metrics = {
            "psnr": _db(1.0, mse),
            "mse": mse,
            "rmse": math.sqrt(mse),
            "snr": _db(float((gv**2).sum()), float(((gv - pv) ** 2).sum())),
            "mae": float((pv - gv).abs().mean()),
            "ssim": ssims[i],
            "uqi": uqis[i],
            "pcc": _pearson(pv, gv),
        }
        kv = m[i] & (gt[i] > MIN_DEPTH) & (gt[i] <= max_depth)
        gk, pk = gt[i][kv], pred[i][kv]
        if median_scaling and gk.numel():
            median = float(torch.quantile(pk, 0.5))  # as numpy.median: mean of the middle two
            if median > 0:
                pk = pk * float(torch.quantile(gk, 0.5)) / median
            else:  # no scale to apply: the KITTI metrics are undefined
                gk = gk[:0]
        row.update(kitti_errors(pk, gk, max_depth) if gk.numel() else dict.fromkeys(KITTI_KEYS))
        rows.append(row)
    return rows


def image_metrics(
    pred_depth_m: Any,
    gt_depth_m: Any,
    valid: Any = None,
    *,
    name: str | None = None,
    median_scaling: bool = False,
    max_depth: float = MAX_DEPTH,
) -> Metrics:
    """All METRIC_KEYS for one predicted and one ground-truth depth map in metres.

    ``name`` (a file name, say) prefixes the messages of the errors raised for this image.
    """
    where = Location(name) if name is not None else None
    if _as_batch(gt_depth_m, "ground truth").shape[0] != 1:
        raise DataError("image_metrics takes one image; use batch_metrics for a batch", where)
    names = None if name is None else [name]
    return batch_metrics(
        pred_depth_m,
        gt_depth_m,
        valid,
        names=names,
        median_scaling=median_scaling,
        max_depth=max_depth,
    )[0]


class MetricAccumulator:
    """Averages per-image metric dicts; an undefined (None) value is left out of its mean."""

    def __init__(self) -> None:
        self.images = 0
        self.sums = dict.fromkeys(METRIC_KEYS, 0.0)
        self.counts = dict.fromkeys(METRIC_KEYS, 0)

    def add(self, metrics: Mapping[str, float | None]) -> None:
        """Add one image's metrics (keys outside METRIC_KEYS are a programming error)."""
        unknown = set(metrics) - set(METRIC_KEYS)
        if unknown:
            raise ValueError(f"unknown metric keys: {sorted(unknown)}")
        self.images += 1
        for key, value in metrics.items():
            if value is not None:
                self.sums[key] += float(value)
                self.counts[key] += 1

    def merge(self, other: MetricAccumulator) -> None:
        """Add another accumulator's images (for example from another process)."""
        self.images += other.images
        for key in METRIC_KEYS:
            self.sums[key] += other.sums[key]
            self.counts[key] += other.counts[key]

    def mean(self) -> Metrics:
        """The mean of each metric over the images where it is defined (None if none)."""
        return {k: self.sums[k] / self.counts[k] if self.counts[k] else None for k in METRIC_KEYS}


def format_value(key: str, value: float | None) -> str:
    """A metric value as the tables print it ("-" when undefined)."""
    if value is None:
        return "-"
    digits = {"psnr": 2, "snr": 2, "mse": 5}.get(key, 4 if key in PAPER_KEYS else 3)
    return f"{value:.{digits}f}"


_fmt = format_value  # the old private name, still imported elsewhere


def _best(rows: Mapping[str, Mapping[str, float | None]], key: str) -> set[str]:
    """The methods with the best value of ``key`` (empty unless two or more are compared)."""
    values = {name: v for name, row in rows.items() if (v := row.get(key)) is not None}
    if len(rows) < 2 or not values:
        return set()
    best = (max if HIGHER_IS_BETTER[key] else min)(values.values())
    return {name for name, v in values.items() if v == best}


def _grid(cells: list[list[str]], markdown: bool) -> str:
    """Align a table whose first row is the header and first column the row names."""
    widths = [max(len(row[j]) for row in cells) for j in range(len(cells[0]))]
    lines = []
    for i, row in enumerate(cells):
        parts = [
            c.rjust(w) if j else c.ljust(w)
            for j, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append(("| " + " | ".join(parts) + " |") if markdown else "  ".join(parts))
        if i == 0:
            rule = ["-" * w for w in widths]
            if markdown:  # right-align the value columns
                rule = [r if j == 0 else r[:-1] + ":" for j, r in enumerate(rule)]
            lines.append(("| " + " | ".join(rule) + " |") if markdown else "  ".join(rule))
    return "\n".join(lines)


def _cell(rows: Mapping[str, Mapping[str, float | None]], name: str, key: str, md: bool) -> str:
    """One value, marked as the best of its metric (bold in markdown, * in text)."""
    text = format_value(key, rows[name].get(key))
    if name in _best(rows, key):
        text = f"**{text}**" if md else f"{text}*"
    return text


def format_table(rows: Mapping[str, Mapping[str, float | None]], *, markdown: bool = False) -> str:
    """The paper's Table 2: one row per metric (PSNR ... PCC), one column per method."""
    cells = [["Metric", *rows]]
    cells += [[LABELS[k], *(_cell(rows, n, k, markdown) for n in rows)] for k in PAPER_KEYS]
    return _grid(cells, markdown)


def format_kitti_table(
    rows: Mapping[str, Mapping[str, float | None]], *, markdown: bool = False
) -> str:
    """The paper's Table 5: one row per method, one column per KITTI metric."""
    cells = [["Method", *(LABELS[k] for k in KITTI_KEYS)]]
    cells += [[n, *(_cell(rows, n, k, markdown) for k in KITTI_KEYS)] for n in rows]
    return _grid(cells, markdown)
