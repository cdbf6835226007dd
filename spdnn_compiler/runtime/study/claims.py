"""The paper's claims, each tested as a paired comparison with the seed as the unit.

Every claim compares two methods on the same test images and, where both are trained, the same
seeds: the difference of PSNR against the exact truth (positive in the claimed direction), its
95 % hierarchical bootstrap interval, the crossed random-effects t-test (seeds and images
random, Satterthwaite df), the exact sign-flip test over the seeds' means and the minimum
detectable effect at 80 % power (:mod:`.stats`). Holm's adjustment runs within the
pre-registered family (the study file's ``claims:``; by default every claim the study can
test, each once), and the verdict follows :func:`.stats.verdict` (docs/study.md). A claim
whose runs the study does not have is ``skipped`` with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import asdict
from typing import get_args

from ..data.choices import Labels
from . import paper_numbers
from .convergence import ANNEALED, unannealed
from .results import Ablation, Claim, Method, StudyResults
from .stats import (
    beyond_p,
    bootstrap_interval,
    crossed_model,
    detectable,
    equivalence_p,
    paired,
    seed_sign_flip_p,
    t_p,
)
from .verdicts import METRIC, TRUTH, Family, decide, recorded_family, skipped

STEREO_MARGIN = 0.5  # dB: "comparable" means the gap is within this
MATCH = 0.10  # "matched" in parameters and FLOPs: each within 10 %

PAPER = {
    "merged": "[SPDNN] can be further optimized by retraining to achieve an improved model "
    "compared to the individual topologies.",
    "voting": "The main difference between the SPDNN approach and other mixing approaches, like "
    "the voting approach, lies in the back propagation step [...]",
    "post": "using post-processing techniques to refine the target of the network increases the "
    "accuracy of depth estimation on individual mono images.",
    "seg": "using semantic segmentation along with the visible image as input will improve the "
    "model marginally.",
    "stereo": "using mono camera images and deep learning techniques can provide results which "
    "are comparable to stereo matching techniques.",
    "warm": "The optimized SPDNN topology is re-trained on the full training dataset and "
    "converges to an improved set of network weights.",
}


def compare(
    cid: str,
    title: str,
    paper: str,
    a: tuple[str, Method],
    b: tuple[str, Method],
    kind: str = "better",
    margin: float = 0.0,
) -> Claim:
    """One paired comparison of a against b (a claimed better, or comparable); its verdict is
    set later, within the family (:func:`decide`)."""
    pair = paired(a[1], b[1], TRUTH, METRIC)
    base = {
        "id": cid,
        "title": title,
        "paper": paper,
        "a": a[0],
        "b": b[0],
        "metric": METRIC,
        "truth": TRUTH,
        "kind": kind,
        "margin": margin,
        "verdict": "not established",
        **asdict(paper_numbers.claim_figure(cid)),
    }
    if pair.diff.size == 0:
        reason = "the two have no test image (and seed) in common with a value"
        return Claim(**base | {"verdict": "skipped"}, reason=reason)
    fit = crossed_model(pair.diff)
    low, high = bootstrap_interval(pair.diff)
    flip = seed_sign_flip_p(pair.diff) if len(pair.seeds) > 1 else None
    band = {}
    if kind == "comparable":
        band = {"p_within": equivalence_p(fit, margin), "p_beyond": beyond_p(fit, margin)}
    known = fit.df > 0 and math.isfinite(fit.se)
    notes = [] if known else ["one seed: the seed variance is not known, no seed-level test"]
    notes += [_annealing(label, method) for label, method in (a, b) if unannealed(method)]
    reason = "; ".join(notes)
    return Claim(
        **base,
        difference=fit.mean,
        low=low,
        high=high,
        p_value=t_p(fit),
        **band,
        seeds=len(pair.seeds),
        images=len(pair.images),
        se=fit.se if known else None,
        df=fit.df if known and math.isfinite(fit.df) else None,
        seed_share=fit.seed_share if known else None,
        p_seeds=flip.value if flip else None,
        p_seeds_resamples=flip.resamples if flip else None,
        mde=detectable(fit, kind),
        reason=reason,
    )


def _annealing(label: str, method: Method) -> str:
    """The flag of an arm some of whose runs stopped with the lr above ANNEALED of its peak."""
    seeds = ", ".join(f"seed {seed} at {share:.0%}" for seed, share in unannealed(method))
    return f"{label} not annealed (lr at stop > {ANNEALED:.0%} of its peak: {seeds})"


def labels_of(results: StudyResults, method: Method) -> str | None:
    """The labels a gray+seg method was fed (older results: the study's ``seg``); None for gray."""
    if method.input != "gray+seg":
        return None
    return method.seg or results.seg


def _scratch(results: StudyResults) -> dict[str, Method]:
    return {k: m for k, m in results.runs.items() if m.kind == "scratch"}


def _pairs(results: StudyResults, field: str, better: str, worse: str) -> Iterator[tuple[str, str]]:
    """Scratch runs equal in everything but ``field`` (better value, worse value); for the
    target, two gray+seg runs must also have been fed the same labels."""
    runs = _scratch(results)
    other = "target" if field == "input" else "input"
    for ka, ma in runs.items():
        for kb, mb in runs.items():
            same = getattr(ma, other) == getattr(mb, other)
            if field == "target":
                same = same and labels_of(results, ma) == labels_of(results, mb)
            if same and getattr(ma, field) == better and getattr(mb, field) == worse:
                yield ka, kb


def _named(results: StudyResults, key: str) -> tuple[str, Method]:
    return results.runs[key].label, results.runs[key]


def best_on_validation(methods: dict[str, Method]) -> tuple[str, str]:
    """The method with the lowest mean best validation loss over its seeds (the checkpoint
    each run keeps), and how it was chosen; test PSNR only when no run has a history."""
    scores = {}
    for key, method in methods.items():
        losses = [
            min(v)
            for t in method.trainings()
            if (v := [r.val_loss for r in t.history if r.val_loss is not None])
        ]
        if losses:
            scores[key] = sum(losses) / len(losses)
    if scores:
        return min(scores, key=lambda k: scores[k]), "chosen on validation loss"
    best = max(methods, key=lambda k: methods[k].mean(TRUTH)[METRIC] or -1e9)
    return best, "chosen on test PSNR (no validation history)"


def merged_claims(results: StudyResults) -> list[Claim]:
    """Merged vs the best part (chosen on validation) and the ablation's other arms."""
    title = "The merged model beats its parts"
    ablation = results.ablation
    if ablation is None or not ablation.networks:
        reason = "the study ran no ablation (run it with --ablation)"
        return [skipped("merged-vs-best-part", title, PAPER["merged"], reason)]
    merged = _named(results, ablation.setting)
    best, how = best_on_validation(ablation.networks)
    part = ablation.networks[best]
    claim = compare(
        "merged-vs-best-part",
        f"{title}: the best part ({best}, {how})",
        PAPER["merged"],
        merged,
        (part.label, part),
    )
    return [claim, *_ablation_extras(ablation, merged, title)]


def _matched(wide: Method, merged: Method) -> bool:
    """True when a single network is within MATCH of the merged model in both parameters and
    FLOPs per sample."""
    pairs = ((wide.parameters, merged.parameters), (wide.flops, merged.flops))
    return all(x and y and abs(x - y) <= MATCH * y for x, y in pairs)


def _ablation_extras(ablation: Ablation, merged: tuple[str, Method], title: str) -> list[Claim]:
    """Merged vs the best compute-matched part, vs one network of its size, vs the voting."""
    claims: list[Claim] = []
    if ablation.compute:
        top, how = best_on_validation(ablation.compute)
        arm = ablation.compute[top]
        claims.append(
            compare(
                "merged-vs-best-part-compute",
                f"{title}, given its training FLOPs: the best compute-matched part ({top}, {how})",
                PAPER["merged"],
                merged,
                (arm.label, arm),
            )
        )
    wide = ablation.wide
    if wide is not None:
        if _matched(wide, merged[1]):
            cid, what = "merged-vs-matched", "one network matched in parameters and FLOPs"
        else:
            ratio = (wide.flops or 0) / (merged[1].flops or 1)
            cid, what = "merged-vs-wide", f"one network of its parameters ({ratio:.1f} × FLOPs)"
        claims.append(
            compare(
                cid, f"The merged model beats {what}", PAPER["merged"], merged, (wide.label, wide)
            )
        )
    if ablation.voting is not None:
        voting = (ablation.voting.label, ablation.voting)
        claims.append(
            compare(
                "merged-vs-voting",
                "The merged model beats the parts' voting",
                PAPER["voting"],
                merged,
                voting,
            )
        )
    return claims


def target_claims(results: StudyResults) -> list[Claim]:
    """The post-processed target beats the raw one, with and without segmentation."""
    claims: list[Claim] = []
    for a, b in _pairs(results, "target", "post", "raw"):
        labels = labels_of(results, results.runs[a])
        what = f"{results.runs[a].input}" + (f", {labels} labels" if labels else "")
        suffix = "" if labels in (None, results.seg) else f"-{labels}"
        cid = f"post-vs-raw-{results.runs[a].input}{suffix}"
        claims.append(
            compare(
                cid,
                f"Post-processed beats raw targets ({what} input)",
                PAPER["post"],
                _named(results, a),
                _named(results, b),
            )
        )
    if not claims:
        reason = "no two scratch runs differ only in post vs raw target"
        claims.append(
            skipped("post-vs-raw", "Post-processed beats raw targets", PAPER["post"], reason)
        )
    return claims


def _no_seg_reason(labels: str, any_pair: bool) -> str:
    if not any_pair:
        return "no two scratch runs differ only in gray vs gray+seg input"
    if labels == "predicted":
        return (
            "no gray+seg run was fed the segmenter's labels (seg: predicted, with a "
            "segmenter: block and --seg-data)"
        )
    return "no gray+seg run was fed the renderer's exact labels (seg: exact, the upper bound)"


def segmentation_claims(results: StudyResults) -> list[Claim]:
    """Segmentation helps, with the exact labels (an upper bound) and with predicted ones."""
    pairs = list(_pairs(results, "input", "gray+seg", "gray"))
    claims: list[Claim] = []
    for labels in get_args(Labels):
        cid, title = f"seg-{labels}", f"Segmentation ({labels} labels) helps"
        mine = [(a, b) for a, b in pairs if labels_of(results, results.runs[a]) == labels]
        if not mine:
            claims.append(skipped(cid, title, PAPER["seg"], _no_seg_reason(labels, bool(pairs))))
        for a, b in mine:
            target = results.runs[a].target
            claims.append(
                compare(
                    f"{cid}-{target}",
                    f"{title} ({target} target)",
                    PAPER["seg"],
                    _named(results, a),
                    _named(results, b),
                )
            )
    return claims


def stereo_claim(results: StudyResults) -> list[Claim]:
    """The best mono model is comparable to stereo matching: the gap within 0.5 dB."""
    title = f"Mono is comparable to stereo (gap within {STEREO_MARGIN} dB)"
    stereo = results.baselines.get("sgbm_post")
    if stereo is None:
        return [skipped("mono-vs-stereo", title, PAPER["stereo"], "no stereo baseline")]
    best = _named(results, results.best)
    return [
        compare(
            "mono-vs-stereo",
            title,
            PAPER["stereo"],
            best,
            (stereo.label, stereo),
            "comparable",
            STEREO_MARGIN,
        )
    ]


def warm_claims(results: StudyResults) -> list[Claim]:
    """The merged model warm-started from its parts beats the one trained from scratch."""
    title = "Warm start from the parts beats training from scratch"
    claims: list[Claim] = []
    ablation = results.ablation
    if ablation is not None and ablation.warm is not None:
        claims.append(
            compare(
                "warm-vs-scratch",
                title,
                PAPER["warm"],
                (ablation.warm.label, ablation.warm),
                _named(results, ablation.setting),
            )
        )
    scratch = _scratch(results)
    for key, run in results.runs.items():
        match = [k for k, m in scratch.items() if (m.input, m.target) == (run.input, run.target)]
        if run.kind == "warm" and match:
            claims.append(
                compare(
                    f"warm-vs-scratch-{key}",
                    f"{title} ({run.label})",
                    PAPER["warm"],
                    _named(results, key),
                    _named(results, match[0]),
                )
            )
    if not claims:
        reason = "the study has no warm-started run (--ablation, or kind: warm)"
        claims.append(skipped("warm-vs-scratch", title, PAPER["warm"], reason))
    return claims


def study_claims(results: StudyResults, family: Family | None = None) -> list[Claim]:
    """Every claim, decided within the family (default: the one the results record, else the
    one their study file declares, else every claim), in the family's order."""
    claims = [
        *merged_claims(results),
        *target_claims(results),
        *segmentation_claims(results),
        *stereo_claim(results),
        *warm_claims(results),
    ]
    return decide(claims, family or recorded_family(results))
