"""The claims of a hand-made study (per-image values chosen so that each verdict comes out), the
hierarchical bootstrap against scipy, the pre-registered family and the re-analysis of a
finished study; the seed-level tests themselves are checked in test_seed_stats.py."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.stats
from study_fixture import make_study

from spdnn_compiler.errors import SpecError
from spdnn_compiler.runtime.study.ablation_runs import compute_parts
from spdnn_compiler.runtime.study.analyse import reanalyse
from spdnn_compiler.runtime.study.claims import best_on_validation, study_claims
from spdnn_compiler.runtime.study.results import FamilyUsed, Method
from spdnn_compiler.runtime.study.resultsfile import read_results
from spdnn_compiler.runtime.study.stats import bootstrap_interval, paired
from spdnn_compiler.runtime.study.studyfile import ComputeMatched, read_study
from spdnn_compiler.runtime.study.verdicts import EFFECT, Family


def test_bootstrap_over_images_and_seeds() -> None:
    """One seed: the interval is scipy's percentile bootstrap of the mean over images; with
    seeds that disagree the interval widens; a constant difference gives a point."""
    rng = np.random.default_rng(7)
    d = rng.normal(0.5, 1.0, (1, 60))
    low, high = bootstrap_interval(d, resamples=20_000)
    ref = scipy.stats.bootstrap(
        (d[0],), np.mean, method="percentile", n_resamples=20_000, random_state=2
    ).confidence_interval
    assert low == pytest.approx(ref.low, abs=0.03) and high == pytest.approx(ref.high, abs=0.03)
    assert low < d.mean() < high
    seeds = np.stack([d[0] - 1.0, d[0], d[0] + 1.0])  # seeds far apart: more uncertainty
    wide = bootstrap_interval(seeds)
    assert wide[1] - wide[0] > 1.5 * (high - low)
    assert bootstrap_interval(np.full((3, 5), 0.25)) == pytest.approx((0.25, 0.25))
    assert bootstrap_interval(d) == bootstrap_interval(d)  # seeded


def _method(per_image: dict[str, list[float]], label: str = "m") -> Method:
    """A method whose seeds have the given per-image PSNR (exact truth)."""
    seeds = {}
    for seed, values in per_image.items():
        rows = {f"img{i}": {"psnr": v} for i, v in enumerate(values)}
        seeds[seed] = {
            "eval": {"exact": {"psnr": float(np.mean(values))}},
            "per_image": {"exact": rows},
        }
    return Method.model_validate({"label": label, "kind": "scratch", "seeds": seeds})


def test_pairing_uses_common_seeds_and_images_and_broadcasts_a_baseline() -> None:
    a = _method({"0": [1.0, 2.0, 3.0], "1": [2.0, 3.0, 4.0], "2": [0.0, 0.0, 0.0]})
    b = _method({"0": [0.5, 1.0, 1.0], "1": [1.0, 1.0, 1.0]})
    p = paired(a, b, "exact", "psnr")
    assert p.seeds == ["0", "1"] and p.images == ["img0", "img1", "img2"]
    assert p.diff.tolist() == [[0.5, 1.0, 2.0], [1.0, 2.0, 3.0]]
    base = _method({"none": [1.0, 1.0]})
    q = paired(a, base, "exact", "psnr")
    assert q.seeds == ["0", "1", "2"] and q.images == ["img0", "img1"]
    assert q.diff.tolist() == [[0.0, 1.0], [1.0, 2.0], [-1.0, -1.0]]


IMAGES = [f"img{i}" for i in range(8)]  # 8 images: the smallest exact p is 2 / 2**8


def _widen(value: Any) -> None:
    """Every method's exact-truth per-image rows become the 8 IMAGES (the first row's values)."""
    if isinstance(value, dict):
        rows = value.get("per_image", {}).get("exact")
        if isinstance(rows, dict) and rows:
            first = next(iter(rows.values()))
            value["per_image"]["exact"] = {name: dict(first) for name in IMAGES}
        for item in value.values():
            _widen(item)


def _with_psnr(study: Path, values: dict[str, list[float]]) -> None:
    """Set the exact-truth PSNR of each named run's images (every seed alike)."""
    results = json.loads((study / "results.json").read_text())
    for run, psnr in values.items():
        for seed in results["runs"][run]["seeds"].values():
            rows = seed["per_image"]["exact"]
            for name, value in zip(rows, psnr, strict=True):
                rows[name]["psnr"] = value
    (study / "results.json").write_text(json.dumps(results))


def _study(root: Path) -> None:
    """The hand-made study with exp1, exp3 gray+seg and exp3, exp4 raw."""
    root.mkdir()
    results: dict[str, Any] = make_study(root)
    results["runs"]["exp1"]["input"] = results["runs"]["exp3"]["input"] = "gray+seg"
    results["runs"]["exp3"]["target"] = results["runs"]["exp4"]["target"] = "raw"
    (root / "results.json").write_text(json.dumps(results))


def test_two_images_are_underpowered(tmp_path: Path) -> None:
    """Two test images, +1.0 and +1.1 dB on both seeds: the interval excludes 0 and the
    crossed model's p is 0.03 at 1 df, but Holm within the family lifts it over 0.05 and the
    minimum detectable effect (1 df) is far above 0.5 dB: underpowered, not "not established"."""
    _study(tmp_path / "study")
    _with_psnr(tmp_path / "study", {"exp1": [21.0, 21.2], "exp2": [20.0, 20.1]})
    claim = {c.id: c for c in study_claims(read_results(tmp_path / "study"))}["seg-exact-post"]
    assert claim.low > 0 and claim.df == pytest.approx(1.0)  # type: ignore[operator]
    se = np.std([1.0, 1.1], ddof=1) / np.sqrt(2)  # identical seeds: the images' SE alone
    assert claim.p_value == pytest.approx(2 * scipy.stats.t.sf(1.05 / se, 1), rel=1e-9)
    assert claim.p_holm > 0.05 and claim.mde > 0.5  # type: ignore[operator]
    assert claim.verdict == "underpowered" and claim.images == 2 and claim.family


def _eight_images(root: Path) -> None:
    _study(root)
    results = json.loads((root / "results.json").read_text())
    _widen(results)
    (root / "results.json").write_text(json.dumps(results))
    psnr = {
        "exp1": [21.0 + 0.02 * i for i in range(8)],
        "exp2": [20.0 + 0.01 * i for i in range(8)],
        "exp3": [18.0] * 8,
        "exp4": [19.0 + 0.05 * i for i in range(8)],
    }
    _with_psnr(root, psnr)


def test_every_verdict_path_from_a_study(tmp_path: Path) -> None:
    """Hand-made per-image PSNR on 8 images (seeds alike): exp1 vs exp2 held, exp3 vs exp4
    contradicted, the best run within 0.3 dB of SGBM post (comparable: held), predicted labels
    skipped; every p Holm-adjusted within the default family."""
    root = tmp_path / "study"
    _eight_images(root)
    loaded = read_results(root)
    sgbm = loaded.baselines["sgbm_post"].seeds["none"].per_image["exact"]
    best = loaded.runs[loaded.best].seeds["0"].per_image["exact"]
    assert loaded.best == "exp2"
    for i, name in enumerate(best):  # the best run within +-0.3 dB of stereo, alternating
        sgbm[name]["psnr"] = best[name]["psnr"] + (0.3 if i % 2 else -0.3)  # type: ignore[operator]
    claims = {c.id: c for c in study_claims(loaded)}
    held = claims["seg-exact-post"]  # exp1 - exp2 = 1 + 0.01 i on image i
    assert held.verdict == "held" and held.difference == pytest.approx(1.035)
    assert held.df == pytest.approx(7.0) and held.images == 8 and held.seeds == 2
    assert held.p_seeds == pytest.approx(0.5)  # 2 seeds: the sign-flip floor is 2/4
    assert claims["seg-exact-raw"].verdict == "contradicted"  # exp3 - exp4 < 0 everywhere
    assert claims["post-vs-raw-gray"].verdict == "held"  # exp2 - exp4 = 1 - 0.04 i > 0
    stereo = claims["mono-vs-stereo"]
    assert stereo.kind == "comparable" and stereo.verdict == "held"
    assert stereo.low >= -0.3 and stereo.high <= 0.3  # type: ignore[operator]
    se = 0.3 * np.sqrt(8 / 7) / np.sqrt(8)  # alternating +-0.3: sd with ddof 1, over sqrt(I)
    assert stereo.p_within == pytest.approx(scipy.stats.t.sf(0.5 / se, 7), rel=1e-6)
    assert claims["seg-predicted"].verdict == "skipped"
    assert "seg: predicted" in claims["seg-predicted"].reason
    tested = [c for c in claims.values() if c.verdict != "skipped"]
    assert all(
        c.p_holm is not None and c.p_holm >= (c.p_value or 0) - 1e-12
        for c in tested
        if c.kind == "better"
    )
    _with_psnr(root, {"exp1": [21.0, 19.0] * 4, "exp2": [20.0] * 8})  # +1 and -1: includes 0
    claim = {c.id: c for c in study_claims(read_results(root))}["seg-exact-post"]
    assert claim.p_value == pytest.approx(1.0) and claim.verdict == "underpowered"
    no_ablation = json.loads((root / "results.json").read_text())
    no_ablation["ablation"] = None
    (root / "results.json").write_text(json.dumps(no_ablation))
    claims = {c.id: c for c in study_claims(read_results(root))}
    assert claims["merged-vs-best-part"].verdict == "skipped"
    assert "--ablation" in claims["merged-vs-best-part"].reason


def test_the_family_decides_holm_and_what_is_exploratory(tmp_path: Path) -> None:
    """A pre-registered family of two claims: Holm adjusts within those two only (twice the
    smaller p), the claims outside it are exploratory (unadjusted), a family member the study
    cannot test is skipped; the family's order is the claims' order."""
    root = tmp_path / "study"
    _eight_images(root)
    loaded = read_results(root)
    family = Family(("post-vs-raw-gray", "seg-exact-post", "merged-vs-matched"), 0.5)
    claims = study_claims(loaded, family)
    assert [c.id for c in claims[:3]] == list(family.ids)  # type: ignore[arg-type]
    a, b, missing = claims[:3]
    ps = sorted([a.p_value, b.p_value])  # type: ignore[type-var]
    assert min(a.p_holm, b.p_holm) == pytest.approx(min(1.0, 2 * ps[0]))  # type: ignore[type-var]
    assert missing.verdict == "skipped" and missing.family
    others = claims[3:]
    assert others and all(not c.family and c.p_holm is None for c in others)
    assert all("exploratory" in c.reason for c in others if c.verdict != "skipped")


def test_best_part_is_chosen_on_validation(tmp_path: Path) -> None:
    """The fixture's parts: net1 has the lowest validation loss and the worst test PSNR; the
    claim's best part is net1, chosen on validation, not net8."""
    root = tmp_path / "study"
    _study(root)
    loaded = read_results(root)
    assert loaded.ablation is not None
    best, how = best_on_validation(loaded.ablation.networks)
    assert (best, how) == ("net1", "chosen on validation loss")
    claim = next(c for c in study_claims(loaded) if c.id == "merged-vs-best-part")
    assert "net1" in claim.title and claim.b == "net1"


def test_compute_matched_retrains_all_parts_or_the_best_on_validation(tmp_path: Path) -> None:
    """parts: all gives every part to train again; parts: best only net1, the fixture's part
    with the lowest validation loss (its worst on test), and the paper's study asks for that."""
    root = tmp_path / "study"
    _study(root)
    loaded = read_results(root)
    assert loaded.ablation is not None
    networks = loaded.ablation.networks
    specs = {name: f"{name}.yaml" for name in networks}
    assert compute_parts(ComputeMatched(), networks, specs) == specs
    assert compute_parts(ComputeMatched(parts="best"), networks, specs) == {"net1": "net1.yaml"}
    study = read_study("experiments/paper.yaml")[0]
    assert study.ablation is not None and study.ablation.compute_matched is not None
    assert study.ablation.compute_matched.parts == "best"


def test_study_file_lists_each_claim_once(tmp_path: Path) -> None:
    """The paper's study file pre-registers its family; a claim listed twice is an error at
    its line."""
    study = read_study("experiments/paper.yaml")[0]
    assert study.claims is not None and "merged-vs-best-part" in study.claims.family
    assert len(set(study.claims.family)) == len(study.claims.family)
    specs = str(Path("specs").resolve())
    text = Path("experiments/paper.yaml").read_text().replace("../specs", specs)
    twice = "family: [merged-vs-best-part, merged-vs-best-part,"
    copy = tmp_path / "twice.yaml"
    copy.write_text(text.replace("family: [merged-vs-best-part,", twice))
    with pytest.raises(SpecError, match="more than once"):
        read_study(copy)


def test_reanalyse_rewrites_a_version_2_study(tmp_path: Path) -> None:
    """The fixture is a version-2 results.json (no seed-level fields): it is read, its claims
    decided again with the paper's family, and it is written in this version with tables.txt."""
    root = tmp_path / "study"
    _eight_images(root)
    assert json.loads((root / "results.json").read_text())["version"] == 2
    results = reanalyse(root, "experiments/paper.yaml")
    again = read_results(root)
    assert again.version == 3 and again.claims == results.claims
    assert [c.id for c in again.claims[:2]] == [
        "merged-vs-best-part",
        "merged-vs-best-part-compute",
    ]
    assert "Holm p" in (root / "tables.txt").read_text()


def test_analyse_with_the_paper_study_file_rederives_the_committed_study(tmp_path: Path) -> None:
    """The committed study decided again with the paper's study file (as its claims were):
    results.json comes out as committed but for the family it now records (the file's ids in
    their order, its effect, the file as given), tables.txt as committed."""
    committed, root = Path("results/paper"), tmp_path / "paper"
    root.mkdir()
    (root / "results.json").write_bytes((committed / "results.json").read_bytes())
    reanalyse(root, "experiments/paper.yaml")
    declared = read_study("experiments/paper.yaml")[0].claims
    assert declared is not None
    after = json.loads((root / "results.json").read_text())
    assert after.pop("family") == {
        "ids": declared.family,
        "effect": declared.effect,
        "study_file": "experiments/paper.yaml",
    }
    before = json.loads((committed / "results.json").read_text())
    assert after == {k: v for k, v in before.items() if k != "family"}
    assert (root / "tables.txt").read_text() == (committed / "tables.txt").read_text()


def test_analyse_records_its_family_and_a_plain_analyse_keeps_it(tmp_path: Path) -> None:
    """Results that record no family and whose study file declares none: a plain analyse
    decides within every claim and records that (ids None, the results' own study file).
    With --study (an absolute path) the file's family of two is recorded, by the file's name;
    a later plain analyse decides within that family again, not within every claim."""
    root = tmp_path / "study"
    _eight_images(root)
    plain = reanalyse(root)
    assert plain.family == FamilyUsed(ids=None, effect=EFFECT, study_file=None)
    assert plain.claims and all(c.family for c in plain.claims)
    two = tmp_path / "two.yaml"
    text = (
        Path("experiments/paper.yaml").read_text().replace("../specs", str(Path("specs").resolve()))
    )
    pair = "family: [seg-exact-post, post-vs-raw-gray]"
    two.write_text(re.sub(r"family: \[[^\]]*\]", pair, text))
    decided = reanalyse(root, two)
    assert decided.family == FamilyUsed(
        ids=["seg-exact-post", "post-vs-raw-gray"], effect=0.5, study_file="two.yaml"
    )
    assert read_results(root).family == decided.family
    again = reanalyse(root)
    assert again.family == decided.family and again.claims == decided.claims
    held = [c.id for c in again.claims if c.family]
    assert held == ["seg-exact-post", "post-vs-raw-gray"]
    assert all(c.p_holm is None for c in again.claims if not c.family)


def test_reanalyse_waits_for_no_running_study(tmp_path: Path) -> None:
    """analyse takes the study folder's lock: beside a running experiment run (another process
    holding it) it is refused and results.json is left as it was."""
    import subprocess
    import sys

    from spdnn_compiler.errors import SpdnnError

    root = tmp_path / "study"
    _eight_images(root)
    before = (root / "results.json").read_bytes()
    code = (
        "import sys, time\n"
        "from spdnn_compiler.runtime.lock import folder_lock\n"
        f"with folder_lock({str(root)!r}, 'study folder'):\n"
        "    print('held', flush=True)\n    time.sleep(60)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(SpdnnError) as caught:
            reanalyse(root, "experiments/paper.yaml")
        assert "study folder" in str(caught.value)
    finally:
        holder.kill()
        holder.wait()
    assert (root / "results.json").read_bytes() == before


def test_analyse_command_reports_errors_at_their_file(tmp_path: Path) -> None:
    """spdnnc experiment analyse on a folder without results.json, or with a study file that
    lists a claim twice: exit status 2 with the file named, nothing written."""
    from click.testing import CliRunner

    from spdnn_compiler.cli import main

    empty = CliRunner().invoke(main, ["experiment", "analyse", str(tmp_path)])
    assert empty.exit_code == 2 and "no results.json" in empty.output
    root = tmp_path / "study"
    _eight_images(root)
    before = (root / "results.json").read_bytes()
    bad = tmp_path / "bad.yaml"
    specs = str(Path("specs").resolve())
    text = Path("experiments/paper.yaml").read_text().replace("../specs", specs)
    bad.write_text(
        text.replace("family: [merged-vs-best-part,", "family: [mono-vs-stereo, mono-vs-stereo,")
    )
    refused = CliRunner().invoke(main, ["experiment", "analyse", str(root), "--study", str(bad)])
    assert refused.exit_code == 2 and "bad.yaml" in refused.output
    assert (root / "results.json").read_bytes() == before and not (root / "tables.txt").exists()
