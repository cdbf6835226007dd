"""The numbers the paper reports (on real KITTI and its own hardware), for orientation only.

They are printed beside our results, marked as the paper's: they were measured on other data
(KITTI with LIDAR ground truth, SegNet segmentation) and are not comparable with a synthetic run.
"""

from __future__ import annotations

from dataclasses import dataclass

PAPER_MODEL_SECONDS_PER_MP = 1.23  # 38 fps at 80x264 on a 4-core i7-2600 desktop CPU

# Table 1: seconds per megapixel of the most accurate stereo methods (Middlebury 3.0).
STEREO_SECONDS_PER_MP: dict[str, float] = {
    "PMSC": 453,
    "MeshStereoExt": 121,
    "APAP-Stereo": 97.2,
    "NTDE": 114,
    "MC-CNN-acrt": 112,
    "MC-CNN+RBS": 140,
    "SNP-RSM": 258,
    "MCCNN_Layout": 262,
    "MC-CNN-fst": 1.26,
    "LPU": 3523,
    "MDP": 58.5,
    "MeshStereo": 54,
    "SOU4P-net": 678,
    "INTS": 127,
    "GCSVR": 4731,
    "JMR": 11.1,
    "LCU": 9572,
    "TMAP": 1796,
    "SPS": 49.4,
    "IDR": 0.36,
}


def _columns(
    names: tuple[str, ...], rows: dict[str, tuple[float, ...]]
) -> dict[str, dict[str, float]]:
    """Transpose a metric-per-row table into {column: {metric: value}}."""
    return {name: {key: values[i] for key, values in rows.items()} for i, name in enumerate(names)}


_EXPS = ("Exp. 1", "Exp. 2", "Exp. 3", "Exp. 4")

# Table 2: the four experiments against KITTI's LIDAR ground truth.
TABLE2 = _columns(
    _EXPS,
    {
        "psnr": (14.3424, 13.7677, 13.8333, 13.8179),
        "mse": (0.0382, 0.0436, 0.0435, 0.0439),
        "rmse": (0.1937, 0.2069, 0.206, 0.2066),
        "snr": (4.4026, 3.8279, 6.1952, 6.1798),
        "mae": (0.1107, 0.1212, 0.1236, 0.1234),
        "ssim": (0.9959, 0.9955, 0.9955, 0.9955),
        "uqi": (0.9234, 0.9252, 0.9053, 0.9064),
        "pcc": (0.7687, 0.8485, 0.7702, 0.7729),
    },
)

# Table 3: the four experiments against the post-processed stereo depth.
TABLE3 = _columns(
    _EXPS,
    {
        "psnr": (15.0418, 14.1895, 13.3819, 14.0491),
        "mse": (0.0378, 0.0447, 0.0535, 0.0441),
        "rmse": (0.1854, 0.203, 0.2223, 0.2039),
        "snr": (8.822, 7.9696, 5.4271, 6.0943),
        "mae": (0.1442, 0.1581, 0.1673, 0.153),
        "ssim": (0.9952, 0.9943, 0.994, 0.9951),
        "uqi": (0.8401, 0.8369, 0.7951, 0.8178),
        "pcc": (0.8082, 0.795, 0.704, 0.6919),
    },
)

# Table 4: stereo matching against the best mono model, both against the LIDAR ground truth.
TABLE4 = _columns(
    ("Stereo Matching", "Mono Camera DNN"),
    {
        "psnr": (14.8234, 14.3424),
        "mse": (0.0351, 0.0382),
        "rmse": (0.1845, 0.1937),
        "snr": (4.8836, 4.4026),
        "mae": (0.1017, 0.1107),
        "ssim": (0.9966, 0.9959),
        "uqi": (0.9353, 0.9234),
        "pcc": (0.823, 0.7687),
    },
)

# Table 5: KITTI 2015 stereo 200 training set; the paper's row ("Ours") and the rows it cites.
_KITTI = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "a1", "a2", "a3")
TABLE5: dict[str, dict[str, float]] = {
    name: dict(zip(_KITTI, values, strict=True))
    for name, values in {
        "Eigen et al. Coarse": (0.361, 4.826, 8.102, 0.377, 0.638, 0.804, 0.894),
        "Eigen et al. Fine": (0.203, 1.548, 6.307, 0.282, 0.702, 0.890, 0.958),
        "Liu et al. DCNF-FCSP FT": (0.201, 1.584, 6.471, 0.273, 0.68, 0.898, 0.967),
        "Garg et al. L12 Aug 8x cap 50m": (0.169, 1.080, 5.104, 0.273, 0.740, 0.904, 0.962),
        "Godard et al.": (0.148, 1.344, 5.927, 0.247, 0.803, 0.922, 0.964),
        "SPDNN (paper)": (0.288, 1.065, 4.071, 0.401, 0.51, 0.77, 0.893),
    }.items()
}


def _gap(table: dict[str, dict[str, float]], a: str, b: str) -> str:
    """The paper's PSNR difference a - b of one of its tables, as text."""
    return f"{table[a]['psnr'] - table[b]['psnr']:+.2f} dB"


_ONE_RUN = "the paper: one run on real KITTI scored against LIDAR, no interval"
_NO_NUMBER = "no figure in the paper (the claim is in words)"


@dataclass(frozen=True)
class ClaimFigure:
    """The paper's figure for a claim and one line on why ours may differ (a claim's
    ``paper_figure`` and ``why_differs``)."""

    paper_figure: str
    why_differs: str


def claim_figure(claim_id: str) -> ClaimFigure:
    """The paper's figure for a claim (its own tables' PSNR difference, LIDAR truth) and one
    line on why ours may differ: ``paper_figure`` and ``why_differs`` of a claim."""
    here = "here: synthetic scenes, the exact truth, several seeds"
    if claim_id.startswith("post-vs-raw-gray+seg"):
        figure = f"{_gap(TABLE2, 'Exp. 1', 'Exp. 3')} (Table 2, Exp. 1 − Exp. 3)"
        why = f"{_ONE_RUN}; {here}, stereo targets from SGBM on rendered pairs"
    elif claim_id.startswith("post-vs-raw-gray"):
        figure = f"{_gap(TABLE2, 'Exp. 2', 'Exp. 4')} (Table 2, Exp. 2 − Exp. 4)"
        why = f"{_ONE_RUN}; {here}, stereo targets from SGBM on rendered pairs"
    elif claim_id.startswith("seg-") and claim_id.endswith("-raw"):
        figure = f"{_gap(TABLE2, 'Exp. 3', 'Exp. 4')} (Table 2, Exp. 3 − Exp. 4)"
        why = f"{_ONE_RUN}, SegNet's labels; {here}, our segmenter's or the renderer's labels"
    elif claim_id.startswith("seg-"):
        figure = f"{_gap(TABLE2, 'Exp. 1', 'Exp. 2')} (Table 2, Exp. 1 − Exp. 2)"
        why = f"{_ONE_RUN}, SegNet's labels; {here}, our segmenter's or the renderer's labels"
    elif claim_id == "mono-vs-stereo":
        gap = _gap(TABLE4, "Mono Camera DNN", "Stereo Matching")
        figure = f"{gap} (Table 4, mono − stereo)"
        why = (
            "SGBM on noise-free rendered pairs is near exact, unlike on KITTI; our mono "
            "models learn from a few hundred scenes"
        )
    else:  # merged, voting, warm start
        figure, why = _NO_NUMBER, "the paper gives no number to compare with"
    return ClaimFigure(paper_figure=figure, why_differs=why)
