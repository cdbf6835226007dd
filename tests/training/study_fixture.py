"""A hand-written study folder (results.json in the v2 format, examples, graph) whose every number
is known in advance: two seeds, four runs, five baselines, an ablation and four claims.

Each method's per-image metrics follow from an RMSE (better RMSE, better every metric); the two
test images sit 0.01 either side of the method's RMSE, so the mean over images is known.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from spdnn_compiler.runtime.infer.metrics import METRIC_KEYS

SCRIPT = "<script>alert(1)</script>"
ATTR = '"><img src=x onerror=alert(1)>'
EXAMPLE = "x<img src=y onerror=alert(2)>"  # a folder name too (no slash)
RUNS = ("exp1", "exp2", "exp3", "exp4")
MATH = r"Exp. 4 $\frac{$"  # malformed mathtext: matplotlib raises unless it is escaped
LABELS = {"exp1": "Exp. 1", "exp2": "Exp. 2", "exp3": f"Exp. 3 {ATTR}", "exp4": MATH}
# Exact-truth RMSE of each run's two seeds: exp2 is best (mean 0.21).
RMSE = {"exp1": (0.23, 0.25), "exp2": (0.20, 0.22), "exp3": (0.27, 0.29), "exp4": (0.24, 0.24)}
IMAGES = ("000001_10", EXAMPLE)
H, W = 16, 48


def metrics(rmse: float) -> dict[str, float | None]:
    """A full metrics dict whose values all follow from the RMSE (better RMSE, better all)."""
    m: dict[str, float | None] = {
        "psnr": 20 - 10 * rmse, "mse": rmse**2, "rmse": rmse, "snr": 10 - 10 * rmse,
        "mae": rmse * 0.8, "ssim": 0.9 - rmse, "uqi": 0.8 - rmse, "pcc": 0.7 - rmse,
        "abs_rel": rmse, "sq_rel": 2 * rmse, "rmse_m": 20 * rmse, "rmse_log": rmse,
        "a1": 1 - rmse, "a2": 1 - rmse / 2, "a3": 1 - rmse / 4,
    }  # fmt: skip
    assert set(m) == set(METRIC_KEYS)
    return m


def mean_of(rows: list[dict[str, float | None]]) -> dict[str, float | None]:
    """Per-key mean of rows (every value present)."""
    return {k: statistics.fmean(float(r[k]) for r in rows) for k in METRIC_KEYS}  # type: ignore[arg-type]


def seed_result(rmse: float, training: dict[str, Any] | None = None) -> dict[str, Any]:
    """One seed: two images at rmse -/+ 0.01, against each truth (lidar 0.01 worse)."""
    out: dict[str, Any] = {"eval": {}, "per_image": {}}
    for truth, shift in (("exact", 0.0), ("lidar", 0.01), ("stereo", 0.0)):
        rows = {
            img: metrics(rmse + shift + d) for img, d in zip(IMAGES, (-0.01, 0.01), strict=True)
        }
        out["per_image"][truth] = rows
        out["eval"][truth] = mean_of(list(rows.values()))
    if training is not None:
        out["training"] = training
    return out


def history(scale: float) -> list[dict[str, Any]]:
    """Three epochs of decreasing losses."""
    return [
        {"epoch": e, "step": 4 * e, "train_loss": scale / e, "val_loss": scale * 1.2 / e,
         "val_psnr": 10.0 + e, "val_rmse": 0.3, "lr": 0.01, "seconds": 1.0, "samples_per_s": 8.0}
        for e in (1, 2, 3)
    ]  # fmt: skip


def training(folder: str, scale: float, seconds: float = 10.0) -> dict[str, Any]:
    """A training record: three epochs of three, converged at the last."""
    return {"dir": folder, "history": history(scale), "train_seconds": seconds,
            "samples_per_s": 8.0, "converged": True, "best_epoch": 3, "epochs": 3, "samples": 8,
            "stamp": {"settings": "{}", "data": "d", "model": "m"}}  # fmt: skip


def method(label: str, kind: str, rmses: tuple[float, ...], folder: str | None, **extra: Any
           ) -> dict[str, Any]:  # fmt: skip
    """A method with one seed per RMSE (trained in ``folder``/seed<k> when a folder is given)."""
    seeds = {
        str(s): seed_result(r, training(f"{folder}/seed{s}", r + s / 10, 10.0 + s) if folder
                            else None)
        for s, r in enumerate(rmses)
    }  # fmt: skip
    return {"label": label, "kind": kind, "seeds": seeds, **extra}


def baseline(label: str, kind: str, rmse: float, **extra: Any) -> dict[str, Any]:
    """A deterministic baseline (its one seed is "none")."""
    return {"label": label, "kind": kind, "seeds": {"none": seed_result(rmse)}, **extra}


def write_png16(path: Path, depth_m: np.ndarray, root: Path) -> str:
    """A KITTI 16-bit depth PNG; returns its name relative to the study folder ``root``."""
    assert cv2.imwrite(str(path), np.round(depth_m * 256).astype(np.uint16))
    return path.relative_to(root).as_posix()


def examples(root: Path) -> list[dict[str, Any]]:
    """Two example folders: input, truth (two invalid rows), stereo and a map per run."""
    out = []
    rng = np.random.default_rng(0)
    for name in IMAGES:
        folder = root / "examples" / name
        folder.mkdir(parents=True)
        assert cv2.imwrite(str(folder / "input.png"), rng.integers(0, 255, (H, W), np.uint8))
        depth = np.linspace(2.0, 79.0, H * W).reshape(H, W)
        truth = depth.copy()
        truth[:2] = 0.0  # invalid rows: drawn gray
        out.append({
            "name": name, "input": f"examples/{name}/input.png",
            "truth": write_png16(folder / "truth.png", truth, root),
            "stereo": write_png16(folder / "stereo.png", depth * 1.05, root),
            "predictions": {r: write_png16(folder / f"{r}.png", depth * (1 + i / 10), root)
                            for i, r in enumerate(RUNS)},
        })  # fmt: skip
    return out


CLAIMS = [
    ("merged-vs-best-part", "The merged model beats its parts", "held", 0.3, 0.1, 0.5),
    ("post-vs-raw-gray", "Post beats raw", "not established", 0.1, -0.2, 0.4),
    ("mono-vs-stereo", "Mono is comparable to stereo", "contradicted", -4.0, -4.5, -3.5),
    ("seg-predicted", "Segmentation (predicted labels) helps", "skipped", None, None, None),
]


def claim(cid: str, title: str, verdict: str, diff: float | None, low: float | None,
          high: float | None) -> dict[str, Any]:  # fmt: skip
    """A claim as the runner writes it."""
    return {"id": cid, "title": title, "paper": f"the paper says {cid}", "a": "Exp. 2",
            "b": "net8", "metric": "psnr", "truth": "exact", "kind": "better",
            "verdict": verdict, "difference": diff, "low": low, "high": high,
            "p_value": None if diff is None else 0.03, "seeds": 2, "images": 2,
            "reason": "no segmentation model" if diff is None else ""}  # fmt: skip


def ablation() -> dict[str, Any]:
    """Eight parts (worse than exp2), their voting, the warm start; cost and step time."""
    networks = {
        f"net{i}": method(f"net{i}", "part", (0.22 + i / 100, 0.22 + i / 100),
                          f"ablation/parts/net{i}", parameters=1000 * i, flops=10**8 * i)
        for i in range(1, 9)
    }  # fmt: skip
    return {
        "setting": "exp2",
        "networks": networks,
        "voting": method("Voting (mean of the parts)", "voting", (0.225, 0.225), None,
                         parameters=36000, flops=36 * 10**8),
        "warm": method("SPDNN (warm start)", "warm", (0.19, 0.2), "ablation/warm",
                       parameters=380783, flops=1097015040),
        "warm_cost": {"parts_seconds": 100.0, "merged_seconds": 20.0, "parts_train_flops": 4e12,
                      "merged_train_flops": 2e12, "scratch_train_flops": 2e12,
                      "scratch_seconds": 21.0, "epochs_to_scratch_best": {"0": 2, "1": None}},
        "step_time": {"merged_seconds": 0.25, "separate_seconds": 0.55, "ratio": 0.25 / 0.55,
                      "per_network": {f"net{i}": 0.06 for i in range(1, 9)}, "batch": 4,
                      "repeats": 10},
    }  # fmt: skip


def make_study(root: Path) -> dict[str, Any]:
    """Write a complete study folder (results.json, graph, examples) and return its results."""
    runs = {r: method(LABELS[r], "scratch", RMSE[r], f"runs/{r}", input="gray", target="post",
                      parameters=380783, flops=1097015040) for r in RUNS}  # fmt: skip
    row_mean = baseline("Row-mean prior", "prior", 0.25)
    for seed in row_mean["seeds"].values():  # the row-mean prior wins SSIM
        seed["eval"]["exact"]["ssim"] = 0.99
    (root / "contracted.svg").write_text(
        '<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg" width="40" '
        'height="20"><rect width="40" height="20" fill="blue"/></svg>\n'
    )
    results = {
        "format": "spdnnc-study", "version": 2, "study": f"paper {SCRIPT} {ATTR}",
        "study_file": "experiments/paper.yaml", "study_yaml": f"name: {SCRIPT}\nruns: [{ATTR}]\n",
        "settings": {"epochs": 3, "batch_size": 4, "lr": 0.01, "seeds": [0, 1], "limit": None,
                     "augment": "none", "ablation": True},
        "versions": {"spdnnc": "0.1.0", "python": "3.11", "torch": "2.x", "cpu_count": 2},
        "data": {"name": "data", "fingerprint": "abc", "train": 8, "val": 2, "test": 2,
                 "size": [H, W]},
        "model": {"parameters": 380783, "flops": 1097015040, "contracted_svg": "contracted.svg",
                  "specs": [f"net{i}" for i in range(1, 9)]},
        "runs": runs,
        "baselines": {
            "constant": baseline("Constant mean", "prior", 0.30),
            "row_mean": row_mean,
            "mean_map": baseline("Mean depth map", "prior", 0.26),
            "sgbm_raw": baseline("SGBM raw", "stereo", 0.18, coverage=0.84, target="raw"),
            "sgbm_post": baseline("SGBM post", "stereo", 0.19, coverage=1.0, target="post"),
        },
        "best": "exp2",
        "speed": {"model_seconds_per_megapixel": 0.02, "model_fps": 50.0, "backend": "onnx",
                  "threads": 2, "sgbm_seconds_per_megapixel": 0.35},
        "examples": examples(root),
        "ablation": ablation(),
        "claims": [claim(*c) for c in CLAIMS],
    }  # fmt: skip
    (root / "results.json").write_text(json.dumps(results, indent=1))
    return results
