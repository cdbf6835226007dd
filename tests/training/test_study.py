"""spdnnc experiment run: a tiny study end to end (two seeds, an ablation, a warm run), reuse of
finished runs only while nothing changed, name checks, and study-file errors."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from conftest import cli, make_data, spdnnc

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.infer.metrics import METRIC_KEYS

# The spec names (alpha, beta) differ from the file stems (a, b): the runner keys by name.
SPEC = """\
name: {name}
input: {{channels: 1, height: 32, width: 96}}
defaults: {{filters: 4}}
layers: [3C, 3C{pool}P, 3C]
"""

STUDY = """\
name: tiny
specs: [a.yaml, b.yaml]
train: {epochs: 2, batch_size: 4}
seeds: [0, 1]
runs:
  - {name: exp1, label: Exp. 1, input: gray+seg, target: post}
  - {name: exp2, label: Exp. 2, input: gray, target: post}
  - {name: exp4, label: Exp. 4, input: gray, target: raw}
  - {name: warm2, label: Warm, input: gray, target: post, kind: warm}
  - {name: exp1x, label: Exact, input: gray+seg, target: post, seg: exact}
ablation: {run: exp2, wide: c.yaml, wide_seeds: [1], compute_matched: {seeds: [0], max_epochs: 5}}
examples: 2
seg: predicted
segmenter: {spec: s.yaml, epochs: 2}
"""
# A tiny segmenter: the gray image in, one linear logit per class (11) out.
SEGMENTER = """\
name: segtiny
input: {channels: 1, height: 32, width: 96}
defaults: {filters: 6}
layers:
  - {label: 3C, id: full}
  - {label: 3C2P, id: half}
  - {label: 3C, from: [full, {id: half, unpool: bilinear}]}
output: {label: 3C, filters: 11, activation: linear, batch_norm: false}
"""
TRUTHS = ("exact", "lidar", "stereo")


@pytest.fixture(scope="module")
def study_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 small synthetic scenes with targets (28 train, 8 val, 4 test)."""
    return make_data(tmp_path_factory.mktemp("study") / "data", 40, "48x160", 11, jobs=2)


@pytest.fixture(scope="module")
def seg_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 other scenes for the segmenter (seed 1000: another seed's stream, so disjoint from
    study_data's); no stereo targets needed."""
    root = tmp_path_factory.mktemp("seg") / "data"
    spdnnc("data", "synth", "--out", str(root), "--count", "20", "--size", "48x160", "--seed",
           "1000", "--jobs", "2")  # fmt: skip
    return root


def _study(folder: Path, text: str = STUDY, names: tuple[str, str] = ("alpha", "beta")) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "s.yaml").write_text(SEGMENTER)
    (folder / "a.yaml").write_text(SPEC.format(name=names[0], pool=2))
    (folder / "b.yaml").write_text(SPEC.format(name=names[1], pool=4))
    (folder / "c.yaml").write_text(
        SPEC.format(name="gamma", pool=2).replace("filters: 4", "filters: 7")
    )
    (folder / "study.yaml").write_text(text)
    return folder / "study.yaml"


def _run(study: Path, data: Path, out: Path, *extra: str, check: bool = True) -> Any:
    """The study as a user runs it; one expected to be refused (``check=False``) in-process."""
    args = ["experiment", "run", str(study), "--data", str(data), "--out", str(out), "--threads",
            "1", *extra]  # fmt: skip
    return spdnnc(*args) if check else cli(*args)


@pytest.fixture(scope="module")
def study_out(study_data: Path, seg_data: Path, tmp_path_factory: pytest.TempPathFactory
              ) -> Path:  # fmt: skip
    """The finished tiny study, with its ablation and its segmenter."""
    base = tmp_path_factory.mktemp("tiny_study")
    result = _run(_study(base / "spec"), study_data, base / "out", "--ablation", "--seg-data",
                  str(seg_data))  # fmt: skip
    assert "What this study found" in result.stdout and "Ablation" not in result.stderr
    for name in ("exp1", "exp2", "exp4", "exp1x"):  # each arm's seeds train in one pass
        assert f"runs/{name}: training seeds 0,1 together" in result.stdout, name
    return base / "out"


def _results(study_out: Path) -> dict[str, Any]:
    return json.loads((study_out / "results.json").read_text())


def _strings(value: Any) -> list[str]:
    if isinstance(value, dict):
        return [s for k, v in value.items() for s in [str(k), *_strings(v)]]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    return [value] if isinstance(value, str) else []


def test_results_are_typed_relative_and_per_image(study_out: Path, study_data: Path) -> None:
    """results.json validates as StudyResults; no absolute path; per-image metrics for every
    run, seed and truth, whose mean is the run's metrics."""
    from spdnn_compiler.runtime.study.resultsfile import read_results

    results = read_results(study_out)
    raw = _results(study_out)
    assert raw["format"] == "spdnnc-study" and raw["version"] == 3
    base = str(study_data.parent.parent)  # pytest's temporary folder: no path of this machine
    assert not [s for s in _strings(raw) if s.startswith("/") or base in s]
    order = ["exp1", "exp2", "exp4", "warm2", "exp1x"]  # the study file's, not the sorted keys
    assert raw["run_order"] == order and list(results.runs) == order
    test_images = {e.name for e in results.examples} | set()
    for name, run in results.runs.items():
        assert set(run.seeds) == {"0", "1"}, name
        for seed in run.seeds.values():
            assert seed.training is not None and (study_out / seed.training.dir).is_dir()
            for truth in TRUTHS:
                rows = seed.per_image[truth]
                assert len(rows) == 4 and test_images <= set(rows)
                mean = np.mean([r["psnr"] for r in rows.values()])
                assert seed.eval[truth]["psnr"] == pytest.approx(mean, rel=1e-9)
    means = {k: np.mean([s.eval["exact"]["psnr"] for s in m.seeds.values()])
             for k, m in results.runs.items()}  # fmt: skip
    assert results.best == max(means, key=means.__getitem__)
    priors = {"constant", "row_mean", "mean_map", "sgbm_raw", "sgbm_post"}
    classes = {"class_mean_map_exact", "class_mean_map_predicted"}  # the gray+seg runs' labels
    assert set(results.baselines) == priors | classes
    assert results.baselines["class_mean_map_exact"].input == "gray+seg"
    assert 0 < results.baselines["sgbm_raw"].coverage < 1 == results.baselines["sgbm_post"].coverage  # type: ignore[operator]
    assert results.data.train == 28 and results.data.test == 4
    tables = (study_out / "tables.txt").read_text()
    assert tables.index("What this study found") < tables.index("Table 2")
    assert "Mean depth map" in tables and "SPDNN (warm start)" in tables


def test_the_ablation_is_fair(study_out: Path) -> None:
    """Parts keyed by their name:, with the merged model's seeds; voting and warm per seed;
    the warm start's epoch reaching the scratch best, from the histories."""
    from spdnn_compiler.runtime.study.resultsfile import read_results

    results = read_results(study_out)
    ablation = results.ablation
    assert ablation is not None and ablation.setting == "exp2"
    assert set(ablation.networks) == {"alpha", "beta"}
    for part in ablation.networks.values():
        assert set(part.seeds) == {"0", "1"} and part.kind == "part"
    assert (study_out / "ablation" / "parts" / "alpha" / "seed1" / "best.pt").is_file()
    assert ablation.voting is not None and set(ablation.voting.seeds) == {"0", "1"}
    assert ablation.wide is not None and set(ablation.wide.seeds) == {"1"}  # wide_seeds: [1]
    assert (study_out / "ablation" / "wide" / "gamma" / "seed1" / "eval.json").is_file()
    assert not (study_out / "ablation" / "wide" / "gamma" / "seed0").exists()
    wide = next(c for c in results.claims if c.id == "merged-vs-wide")
    assert wide.seeds == 1 and wide.verdict != "skipped"  # paired on the seed both have
    assert ablation.warm is not None and set(ablation.warm.seeds) == {"0", "1"}
    init = torch.load(study_out / "ablation" / "warm" / "init-seed1.pt", weights_only=True)
    assert init["format"] == "spdnnc-init" and set(init["parts"]) == {"alpha", "beta"}
    assert results.runs["exp2"].parameters > ablation.networks["alpha"].parameters  # type: ignore[operator]
    cost = ablation.warm_cost
    assert cost is not None
    for seed, warm in ablation.warm.seeds.items():
        scratch = results.runs["exp2"].seeds[seed].training
        assert warm.training is not None and scratch is not None
        best = min(r.val_loss for r in scratch.history)  # type: ignore[type-var]
        reached = [r.epoch for r in warm.training.history if r.val_loss <= best]  # type: ignore[operator]
        assert cost.epochs_to_scratch_best[seed] == (reached[0] if reached else None)
    part_seconds = sum(np.mean([s.training.train_seconds for s in p.seeds.values()])  # type: ignore[union-attr]
                       for p in ablation.networks.values())  # fmt: skip
    assert cost.parts_seconds == pytest.approx(part_seconds)


def test_voting_is_the_mean_of_the_parts(study_out: Path, study_data: Path) -> None:
    """Seed 0's voting MSE (exact truth) by hand: the mean of the two parts' depth maps."""
    from spdnn_compiler.runtime.data.dataset import DepthDataset
    from spdnn_compiler.runtime.model.load import load_for_inference
    from spdnn_compiler.runtime.study.resultsfile import read_results

    results = read_results(study_out)
    parts = [load_for_inference([str(study_out / "ablation" / "parts" / n / "seed0" / "best.pt")])
             for n in ("alpha", "beta")]  # fmt: skip
    test = DepthDataset(study_data, "test", "gray", "post", (32, 96))
    errors = []
    for i in range(len(test)):
        x = test[i]["input"][None]
        with torch.inference_mode():
            pred = torch.stack([p.model(x).clamp(0, 1) for p in parts]).mean(0)[0, 0]
        gt, ok = test[i]["depth"][0], test[i]["valid"][0]
        errors.append(float(((pred - (gt / 80).clamp(0, 1))[ok] ** 2).mean()))
    voting = results.ablation.voting  # type: ignore[union-attr]
    assert voting.seeds["0"].eval["exact"]["mse"] == pytest.approx(np.mean(errors), rel=1e-4)  # type: ignore[union-attr]


def test_the_priors_are_what_their_names_say(study_out: Path, study_data: Path) -> None:
    """Row-mean and per-pixel mean priors: MSE against the exact truth computed by hand."""
    from spdnn_compiler.runtime.data.dataset import DepthDataset
    from spdnn_compiler.runtime.study.resultsfile import read_results

    train = DepthDataset(study_data, "train", "gray", "post", (32, 96))
    targets = torch.stack([train[i]["target"] for i in range(len(train))]) * 80
    valid = torch.stack([train[i]["target_valid"] for i in range(len(train))]).double()
    rows = (targets * valid).sum((0, 1, 3)) / valid.sum((0, 1, 3))
    pixels = (targets * valid).sum((0, 1)) / valid.sum((0, 1)).clamp(min=1)
    pixels = torch.where(valid.sum((0, 1)) > 0, pixels, rows[:, None].expand(32, 96))
    test = DepthDataset(study_data, "test", "gray", "post", (32, 96))
    results = read_results(study_out)
    for key, image in (("row_mean", rows[:, None].expand(32, 96)), ("mean_map", pixels)):
        errors = []
        for i in range(len(test)):
            gt, ok = test[i]["depth"][0], test[i]["valid"][0]
            diff = (image / 80).clamp(0, 1) - (gt / 80).clamp(0, 1)  # metrics clip to [0, 1]
            errors.append(float((diff[ok] ** 2).mean()))
        ours = results.baselines[key].seeds["none"].eval["exact"]["mse"]
        assert ours == pytest.approx(np.mean(errors), rel=1e-4), key


def test_claims_are_paired_and_complete(study_out: Path) -> None:
    """Every claim of the study is there; each tested one has its interval around its mean
    difference, recomputed here from the per-image values."""
    from spdnn_compiler.runtime.study.resultsfile import read_results

    results = read_results(study_out)
    ids = {c.id for c in results.claims}
    expected = {
        "merged-vs-best-part",
        "merged-vs-voting",
        "merged-vs-wide",
        "merged-vs-best-part-compute",
        "post-vs-raw-gray",
        "seg-exact-post",
        "seg-predicted-post",
        "mono-vs-stereo",
        "warm-vs-scratch",
        "warm-vs-scratch-warm2",
    }
    assert expected <= ids and len(ids) == len(results.claims)  # each claim once
    family = results.family  # the study file declares none: every claim, and it says so
    assert family is not None and family.ids is None and family.study_file is None
    assert family.effect == 0.5 and all(c.family for c in results.claims)
    claim = next(c for c in results.claims if c.id == "post-vs-raw-gray")
    a, b = results.runs["exp2"], results.runs["exp4"]
    diffs = [a.seeds[s].per_image["exact"][i]["psnr"] - b.seeds[s].per_image["exact"][i]["psnr"]  # type: ignore[operator]
             for s in ("0", "1") for i in a.seeds[s].per_image["exact"]]  # fmt: skip
    assert claim.difference == pytest.approx(np.mean(diffs))
    assert claim.low <= claim.difference <= claim.high  # type: ignore[operator]
    assert claim.seeds == 2 and claim.images == 4
    predicted = next(c for c in results.claims if c.id == "seg-predicted-post")
    exact = next(c for c in results.claims if c.id == "seg-exact-post")
    assert (predicted.a, predicted.b, exact.a, exact.b) == ("Exp. 1", "Exp. 2", "Exact", "Exp. 2")
    assert predicted.verdict != "skipped" and predicted.images == 4


def _imread(path: Path, flags: int) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), flags)
    assert image is not None, path
    return image


def test_predicted_labels_are_the_segmenters(study_out: Path, study_data: Path) -> None:
    """seg: predicted: the segmenter's labels for every image of the depth data, each the
    argmax of its logits (recomputed here with OpenCV and the checkpoint), then nearest to the
    image's size; its mIoU on the depth data's test split recomputed from those labels."""
    import cv2

    from spdnn_compiler.runtime.model.load import load_for_inference
    from spdnn_compiler.runtime.study.resultsfile import read_results

    results = read_results(study_out)
    info = results.segmenter
    assert info is not None and info.label == "segtiny" and info.train == 14
    assert results.runs["exp1"].seg == "predicted" and results.runs["exp1x"].seg == "exact"
    assert results.runs["exp2"].seg is None
    overlay = study_out / "runs" / "segmenter" / "data"
    semantic = sorted((overlay / "semantic").glob("*.png"))
    assert len(semantic) == 40 and (overlay / "image_2").is_symlink()
    model = load_for_inference([str(study_out / info.training.dir / "best.pt")]).model
    matrix = np.zeros((11, 11), np.int64)
    differs, mismatched, pixels = 0, 0, 0
    test = json.loads((study_data / "manifest.json").read_text())["split"]["test"]
    for path in semantic:
        bgr = _imread(study_data / "image_2" / path.name, cv2.IMREAD_COLOR)
        gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.float32) / 255
        small = cv2.resize(gray, (96, 32), interpolation=cv2.INTER_AREA)
        with torch.inference_mode():
            ids = model(torch.from_numpy(small)[None, None]).argmax(1)[0].numpy().astype(np.uint8)
        ours = _imread(path, cv2.IMREAD_UNCHANGED)
        assert ours.shape == gray.shape and ours.dtype == np.uint8
        # one image at a time here, 16 at a time there: a near-tie may round the other way
        mismatched += int(
            (ours != cv2.resize(ids, (160, 48), interpolation=cv2.INTER_NEAREST)).sum()
        )
        pixels += ours.size
        truth = _imread(study_data / "semantic" / path.name, cv2.IMREAD_UNCHANGED)
        differs += int(not np.array_equal(ours, truth))
        if path.stem in test:
            t = cv2.resize(truth, (96, 32), interpolation=cv2.INTER_NEAREST).astype(np.int64)
            np.add.at(matrix, (t.ravel(), ids.astype(np.int64).ravel()), 1)
    assert mismatched <= pixels // 1000
    assert differs > 0  # the runs did not see the renderer's labels
    union = matrix.sum(0) + matrix.sum(1) - np.diag(matrix)
    miou = np.mean([matrix[k, k] / union[k] for k in range(11) if union[k] > 0])
    assert info.depth_data["test"] is not None
    assert info.depth_data["test"]["miou"] == pytest.approx(miou, abs=0.01)
    assert info.own_test is not None and 0 <= info.own_test["miou"] <= 1  # type: ignore[operator]
    tables = (study_out / "tables.txt").read_text()
    assert "The segmentation model behind seg: predicted" in tables and "mIoU" in tables


def test_compute_matched_parts_get_the_merged_flops(study_out: Path) -> None:
    """Each part of seed 0 trained again for round(merged epochs x merged FLOPs / its FLOPs)
    epochs, at least the study's 2 and at most max_epochs 5."""
    from spdnn_compiler.runtime.study.resultsfile import read_results

    results = read_results(study_out)
    ablation = results.ablation
    assert ablation is not None and set(ablation.compute) == {"alpha", "beta"}
    merged = results.runs["exp2"]
    trained = merged.seeds["0"].training
    assert trained is not None and merged.flops is not None
    for name, method in ablation.compute.items():
        part = ablation.networks[name]
        assert part.flops is not None and method.flops == part.flops
        want = min(5, max(2, round(len(trained.history) * merged.flops / part.flops)))
        assert ablation.compute_epochs[name] == {"0": want} and set(method.seeds) == {"0"}
        training = method.seeds["0"].training
        assert training is not None and training.epochs == want
        assert training.dir == f"ablation/compute/{name}/seed0"
        assert method.kind == "compute" and method.label == f"{name} (compute-matched)"
    tables = (study_out / "tables.txt").read_text()
    assert "alpha (compute-matched)" in tables and "Compute-matched (" in tables
    from spdnn_compiler.runtime.study.convergence import runs_table

    record = {(r.name, r.cells[2].text): r.cells for r in runs_table(results).groups[0].rows}
    for name in ablation.compute:  # each in the convergence record too
        cells = record[(f"{name} (compute-matched)", "0")]
        epochs = ablation.compute_epochs[name]["0"]
        assert cells[3].text.endswith(f" of {epochs}") and cells[0].text == "gray"


def test_seg_data_must_be_given_and_disjoint(study_data: Path, tmp_path: Path) -> None:
    """seg: predicted without --seg-data, with the depth data itself, or with a folder sharing
    an image: exit status 2 before any training."""
    path = _study(tmp_path / "spec")
    base = ["experiment", "run", str(path), "--data", str(study_data), "--out", str(tmp_path / "o")]
    missing = CliRunner().invoke(main, base)
    assert missing.exit_code == 2 and "no --seg-data was given" in missing.output
    same = CliRunner().invoke(main, [*base, "--seg-data", str(study_data)])
    assert same.exit_code == 2 and "is the depth data folder itself" in same.output
    overlap = spdnnc(
        "data",
        "synth",
        "--out",
        str(tmp_path / "near"),
        "--count",
        "3",
        "--size",
        "48x160",
        "--seed",
        "11",
        check=False,
    )  # the depth data's seed: its first 3 scenes
    assert overlap.returncode == 0, overlap.stderr
    shared = CliRunner().invoke(main, [*base, "--seg-data", str(tmp_path / "near")])
    assert shared.exit_code == 2 and "shares 3 image(s) with the depth data" in shared.output
    assert not (tmp_path / "o" / "runs" / "exp1").exists()


def test_unchanged_runs_are_reused(study_out: Path, study_data: Path, seg_data: Path) -> None:
    before = (study_out / "runs" / "exp1" / "seed0" / "last.pt").stat().st_mtime_ns
    labels = study_out / "runs" / "segmenter" / "data" / "semantic" / "000011_10.png"
    labels_before = labels.stat().st_mtime_ns
    result = _run(study_out.parent / "spec" / "study.yaml", study_data, study_out, "--seg-data",
                  str(seg_data))  # fmt: skip
    # 5 runs x 2 seeds, the warm run's 2 parts x 2 seeds, the segmenter
    assert result.stdout.count("finished, unchanged, reused") == 5 * 2 + 2 * 2 + 1
    assert "writing the segmenter's labels" not in result.stdout
    assert labels.stat().st_mtime_ns == labels_before
    assert (study_out / "runs" / "exp1" / "seed0" / "last.pt").stat().st_mtime_ns == before


def test_a_changed_study_is_refused_or_retrained(study_data: Path, tmp_path: Path) -> None:
    """After a change of epochs, lr, data or spec a finished run is refused, naming what
    differs; --rerun-changed trains it again and keeps the old folder as .stale."""
    one = STUDY.split("runs:")[0].replace("seeds: [0, 1]", "seeds: [0]") + (
        "runs:\n  - {name: exp2, input: gray, target: post}\nexamples: 0\n"
    )
    study, out = _study(tmp_path / "spec", one), tmp_path / "out"
    _run(study, study_data, out)
    refused = _run(study, study_data, out, "--epochs", "3", check=False)
    assert refused.returncode == 2 and "epochs 2 -> 3" in refused.stderr, refused.stderr
    assert "--rerun-changed" in refused.stderr
    study.write_text(one.replace("batch_size: 4}", "batch_size: 4, lr: 0.004}"))
    refused = _run(study, study_data, out, check=False)
    assert refused.returncode == 2 and "lr 0.002 -> 0.004" in refused.stderr, refused.stderr
    study.write_text(one)
    (tmp_path / "spec" / "a.yaml").write_text(SPEC.format(name="alpha", pool=2).replace(
        "3C2P, 3C]", "3C2P, 3C, 3C]"))  # fmt: skip
    refused = _run(study, study_data, out, check=False)
    assert refused.returncode == 2 and "the model (its specs)" in refused.stderr
    (tmp_path / "spec" / "a.yaml").write_text(SPEC.format(name="alpha", pool=2))
    first = sorted((study_data / "image_2").iterdir())[0]
    stat = first.stat()
    os.utime(first, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))  # as if rewritten
    refused = _run(study, study_data, out, check=False)
    assert refused.returncode == 2 and "the data folder's content" in refused.stderr
    redone = _run(study, study_data, out, "--rerun-changed")
    assert "training it again" in redone.stdout or "training it again" in redone.stderr
    assert (out / "runs" / "exp2" / "seed0.stale" / "eval.json").is_file()
    assert (out / "runs" / "exp2" / "seed0" / "eval.json").is_file()


@pytest.mark.parametrize(
    ("change", "names", "message"),
    [
        (("epochs: 2", "epochs: 0"), None, "study.yaml:3: train.epochs: Input should be greater"),
        (("examples: 2", "examples: 2\nextra: 1"), None, "study.yaml:13: unknown key 'extra'"),
        (("{run: exp2,", "{run: exp9,"), None, "ablation.run 'exp9' is not one of the runs"),
        (("wide: c.yaml", "wide: d.yaml"), None, "study.yaml:11: spec file not found: d.yaml"),
        (("b.yaml]", "z.yaml]"), None, "study.yaml:2: spec file not found: z.yaml"),
        (("name: exp2", "name: exp1"), None, "run names must be unique: exp1 is repeated"),
        (("name: exp2", "name: EXP1"), None, "run names 'exp1' and 'EXP1' differ only in case"),
        (("name: warm2", "name: Warm"), None, "run name 'Warm' is one of the runner's own"),
        (("input: gray,", "input: rgb,"), None, "study.yaml:7: runs.1.input: Input should be"),
        (("segmenter: {spec: s.yaml, epochs: 2}", ""), None, "needs a segmenter: block"),
        (("spec: s.yaml", "spec: t.yaml"), None, "study.yaml:14: spec file not found: t.yaml"),
        (("max_epochs: 5", "max_epoch: 5"), None, "did you mean 'max_epochs'? allowed"),
        (("kind: warm}", "kind: warm, seg: exact}"), None, "run 'warm2': seg: applies to"),
        (None, ("warm", "beta"), "spec name 'warm' is one of the runner's own names"),
        (None, ("alpha", "ALPHA"), "names 'alpha' and 'ALPHA' differ only in case"),
        (None, ("exp1", "beta"), "spec and run name 'exp1' is used twice"),
    ],
)
def test_study_file_errors(
    tmp_path: Path, study_data: Path, change: tuple[str, str] | None,
    names: tuple[str, str] | None, message: str,
) -> None:  # fmt: skip
    text = STUDY.replace(*change) if change else STUDY
    path = _study(tmp_path, text, names or ("alpha", "beta"))
    result = CliRunner().invoke(
        main,
        ["experiment", "run", str(path), "--data", str(study_data), "--out", str(tmp_path / "o")],
    )
    assert result.exit_code == 2 and message in result.output, result.output


def test_the_tiny_study_report_renders_in_chromium(study_out: Path, tmp_path: Path) -> None:
    """The report of the real tiny study: every image loads in headless Chromium, no error,
    the verdicts first."""
    from test_report import WRAPPER, Page, chromium, console_errors, run_chromium

    from spdnn_compiler.runtime.study.report import write_report

    binary = chromium()
    page = tmp_path / "page"
    page.mkdir()
    report = write_report(study_out, page / "report.html")
    text = report.read_text(encoding="utf-8")
    assert "What this study found" in text and "SPDNN against its parts" in text
    images = sum(1 for tag, _ in Page(text).tags if tag == "img")
    assert images >= 8  # graph, loss curves, depth maps, error maps, ablation and speed charts
    (page / "wrapper.html").write_text(WRAPPER)
    dom = run_chromium(binary, tmp_path / "profile", "--allow-file-access-from-files",
                       "--virtual-time-budget=10000", "--dump-dom",
                       (page / "wrapper.html").as_uri())  # fmt: skip
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert f"<title>ok {images} | What this study found | claims first</title>" in dom.stdout
    assert console_errors(dom.stderr) == []


def test_results_hold_every_metric(study_out: Path) -> None:
    results = _results(study_out)
    for run in results["runs"].values():
        for seed in run["seeds"].values():
            for truth in TRUTHS:
                assert set(seed["eval"][truth]) == set(METRIC_KEYS)


@pytest.mark.parametrize("order", [["exp1"], ["exp1", "exp2", "exp4", "warm2", "nope"], [{"a": 1}]])
def test_a_bad_run_order_is_refused(study_out: Path, tmp_path: Path, order: list[Any]) -> None:
    from spdnn_compiler.errors import DataError
    from spdnn_compiler.runtime.study.resultsfile import read_results

    raw = _results(study_out)
    (tmp_path / "results.json").write_text(json.dumps({**raw, "run_order": order}))
    with pytest.raises(DataError, match="run_order"):
        read_results(tmp_path)
