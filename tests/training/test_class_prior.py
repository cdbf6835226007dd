"""The per-(class, pixel) mean depth prior of gray+seg runs against a hand computation, and the
margins that measure a gray+seg run against the prior of its own labels."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from study_fixture import baseline, make_study

from spdnn_compiler.runtime.data.camera import MAX_DEPTH
from spdnn_compiler.runtime.data.classes import NUM_CLASSES
from spdnn_compiler.runtime.study.baselines import (
    VOID_BIN,
    class_ids,
    class_pixel_predict,
    class_pixel_table,
)
from spdnn_compiler.runtime.study.resultsfile import read_results
from spdnn_compiler.runtime.study.tables import margins_table, run_priors


def _batch(ids: list[list[int]], depth_m: list[list[float]], valid: list[list[bool]]) -> dict:
    seg = torch.tensor(ids, dtype=torch.float32) / (NUM_CLASSES - 1)
    gray = torch.zeros_like(seg)
    return {
        "input": torch.stack([gray, seg])[None],  # (1, 2, H, W)
        "target": (torch.tensor(depth_m) / MAX_DEPTH)[None, None],
        "target_valid": torch.tensor(valid)[None, None],
    }


def test_class_pixel_means_by_hand() -> None:
    """Two training images of 2 x 2 pixels. Pixel (0, 0): road (3) at 10 m and road at 20 m:
    15 m for road there; pixel (0, 1): car (8) at 4 m, then sky (0) at 80 m: car 4, sky 80;
    pixel (1, 0): road at 30 m, then road invalid: 30; pixel (1, 1) never valid: the fallback.
    A (class, pixel) never seen takes the fallback too; void (255) has its own bin."""
    first = _batch([[3, 8], [3, 255]], [[10.0, 4.0], [30.0, 9.0]], [[True, True], [True, False]])
    second = _batch([[3, 0], [3, 255]], [[20.0, 80.0], [5.0, 9.0]], [[True, True], [False, False]])
    fallback = torch.full((2, 2), 42.0)
    table = class_pixel_table([first, second], (2, 2), fallback)
    assert table.shape == (NUM_CLASSES + 1, 2, 2)
    assert table[3, 0, 0] == pytest.approx(15.0, abs=1e-4)
    assert table[8, 0, 1] == pytest.approx(4.0, abs=1e-4)
    assert table[0, 0, 1] == pytest.approx(80.0, abs=1e-4)
    assert table[3, 1, 0] == pytest.approx(30.0, abs=1e-4)
    assert table[VOID_BIN, 1, 1] == pytest.approx(42.0)  # never valid
    assert table[8, 0, 0] == pytest.approx(42.0)  # a car never seen at (0, 0)
    test = _batch([[8, 0], [3, 255]], [[0.0] * 2] * 2, [[True] * 2] * 2)
    assert class_ids(test["input"]).tolist() == [[[8, 0], [3, VOID_BIN]]]
    pred, mask = class_pixel_predict(table)(test)
    assert mask is None and pred.shape == (1, 1, 2, 2)
    assert pred[0, 0].flatten().tolist() == pytest.approx([42.0, 80.0, 30.0, 42.0], abs=1e-4)


def test_a_gray_seg_run_is_measured_against_its_labels_prior(tmp_path: Path) -> None:
    """exp1 made gray+seg (exact labels) and a class-pixel prior better than every other prior:
    exp1's margin is taken over it, exp2's (gray) is not."""
    results = make_study(tmp_path)
    results["runs"]["exp1"]["input"] = "gray+seg"
    results["runs"]["exp1"]["seg"] = "exact"
    results["baselines"]["class_mean_map_exact"] = baseline(
        "Class-pixel mean (exact labels)", "prior", 0.21
    )
    (tmp_path / "results.json").write_text(json.dumps(results))
    loaded = read_results(tmp_path)
    names = [c.name for c in run_priors(loaded, loaded.runs["exp1"], "exact")]
    assert names[-1] == "Class-pixel mean (exact labels)"
    assert "Class-pixel" not in " ".join(
        c.name for c in run_priors(loaded, loaded.runs["exp2"], "exact")
    )
    table = margins_table(loaded, "exact")
    rows = {r.name: r for r in table.groups[0].rows}
    psnr = rows["Exp. 1"].cells[0]
    assert psnr.note == "Class-pixel mean (exact labels)"  # exp1 rmse 0.24 vs the prior's 0.21
    assert psnr.text.startswith("−") and psnr.tone == "bad"
    assert rows["Exp. 2"].cells[0].note != "Class-pixel mean (exact labels)"


def test_the_convergence_record_flags_runs_that_did_not_anneal(tmp_path: Path) -> None:
    """The fixture's runs keep lr 0.01 to the end (100 % of the peak): every row is red and the
    note counts them; a run whose lr fell to 5 % of its peak is not flagged."""
    from spdnn_compiler.runtime.study.convergence import lr_share, runs_table, unannealed

    results = make_study(tmp_path)
    history = results["runs"]["exp2"]["seeds"]["0"]["training"]["history"]
    for row, lr in zip(history, (0.01, 0.004, 0.0005), strict=True):
        row["lr"] = lr
    (tmp_path / "results.json").write_text(json.dumps(results))
    loaded = read_results(tmp_path)
    exp2 = loaded.runs["exp2"]
    assert lr_share(exp2.seeds["0"].training) == pytest.approx(0.05)  # type: ignore[arg-type]
    assert [seed for seed, _ in unannealed(exp2)] == ["1"]
    table = runs_table(loaded)
    column = table.header.index("lr at stop (of peak)") - 1
    cells = {(r.name, r.cells[2].text): r.cells[column] for r in table.groups[0].rows}
    assert cells[("Exp. 2", "0")].tone == "good" and cells[("Exp. 2", "0")].text == "0.0005 (5%)"
    assert cells[("Exp. 2", "1")].tone == "bad" and cells[("Exp. 2", "1")].text == "0.01 (100%)"
    flagged = sum(c.tone == "bad" for c in cells.values())
    assert f"{flagged} of {len(cells)} runs were not" in table.notes[1]
