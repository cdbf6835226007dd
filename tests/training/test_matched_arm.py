"""The fair "one network of its size" arm: specs/matched/single.yaml is within 10 % of the merged
SPDNN in both parameters and FLOPs by the compiler's own cost, the paper's study names it, and
its claim is merged-vs-matched (a parameter-only match stays merged-vs-wide)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from study_fixture import make_study

from spdnn_compiler.pipeline import compile_paths
from spdnn_compiler.runtime.study.claims import study_claims
from spdnn_compiler.runtime.study.resultsfile import read_results
from spdnn_compiler.runtime.study.studyfile import read_study
from spdnn_compiler.shapes import graph_cost

PARTS = sorted(str(p) for p in Path("specs/paper").glob("net*.yaml"))


@pytest.mark.parametrize("channels", [1, 2])
def test_the_matched_network_matches_in_parameters_and_flops(channels: int) -> None:
    merged = graph_cost(compile_paths(PARTS, channels).merge.contracted)
    single = graph_cost(compile_paths(["specs/matched/single.yaml"], channels).merge.contracted)
    wide = graph_cost(compile_paths(["specs/wide/net4_wide.yaml"], channels).merge.contracted)
    assert abs(single.params - merged.params) <= 0.10 * merged.params
    assert abs(single.flops - merged.flops) <= 0.10 * merged.flops
    assert wide.flops > 5 * merged.flops  # the widened network matches the parameters only


def test_the_paper_study_names_it_and_its_claim_is_merged_vs_matched(tmp_path: Path) -> None:
    study, _, _, wide = read_study("experiments/paper.yaml")
    assert study.ablation is not None and study.ablation.wide == "../specs/matched/single.yaml"
    assert wide == "single_matched" and study.claims is not None
    assert "merged-vs-matched" in study.claims.family
    assert study.ablation.compute_matched is not None
    assert study.ablation.compute_matched.schedule == "plateau"
    results = make_study(tmp_path)
    arm = dict(results["ablation"]["networks"]["net1"], label="single_matched")
    results["ablation"]["wide"] = {**arm, "kind": "wide", "parameters": 377953, "flops": 1092115200}
    (tmp_path / "results.json").write_text(json.dumps(results))
    ids = [c.id for c in study_claims(read_results(tmp_path))]
    assert "merged-vs-matched" in ids and "merged-vs-wide" not in ids
    results["ablation"]["wide"]["flops"] = 8236831680  # 7.5 x: parameters only
    (tmp_path / "results.json").write_text(json.dumps(results))
    ids = [c.id for c in study_claims(read_results(tmp_path))]
    assert "merged-vs-wide" in ids and "merged-vs-matched" not in ids
