"""The paper's claims, each tested as a paired comparison on this study's per-image metrics.

Every claim compares two methods on the same test images and, where both are trained, the same
seeds: the difference of PSNR against the exact truth (positive in the claimed direction), its
95 % bootstrap interval over images and seeds, a paired sign-flip p-value and the verdict of
:func:`.stats.verdict` (docs/study.md). A claim whose runs the study does not have is
``skipped`` with the reason.
"""

from __future__ import annotations

from collections.abc import Iterator

from .results import Ablation, Claim, Method, StudyResults
from .stats import beyond_p, bootstrap_interval, equivalence_p, paired, sign_flip_p, verdict

METRIC, TRUTH = "psnr", "exact"
STEREO_MARGIN = 0.5  # dB: "comparable" means the gap is within this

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
    """One paired comparison of a against b (a claimed better, or comparable)."""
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
    }
    if pair.diff.size == 0:
        reason = "the two have no test image (and seed) in common with a value"
        return Claim(**base, verdict="skipped", reason=reason)
    low, high = bootstrap_interval(pair.diff)
    p = sign_flip_p(pair.diff)
    band: dict[str, float] = {}
    if kind == "comparable":
        band = {"p_within": equivalence_p(pair.diff, margin),
                "p_beyond": beyond_p(pair.diff, margin)}  # fmt: skip
    return Claim(
        **base,
        verdict=verdict(low, high, kind, margin, p, **band),
        difference=float(pair.diff.mean()),
        low=low,
        high=high,
        p_value=p,
        **band,
        seeds=len(pair.seeds),
        images=len(pair.images),
    )


def skipped(cid: str, title: str, paper: str, reason: str) -> Claim:
    """A claim the study cannot test, with the reason."""
    return Claim(
        id=cid,
        title=title,
        paper=paper,
        a="-",
        b="-",
        metric=METRIC,
        truth=TRUTH,
        kind="better",
        verdict="skipped",
        reason=reason,
    )


def _scratch(results: StudyResults) -> dict[str, Method]:
    return {k: m for k, m in results.runs.items() if m.kind == "scratch"}


def labels_of(results: StudyResults, method: Method) -> str | None:
    """The labels a gray+seg method was fed (older results: the study's ``seg``); None for gray."""
    if method.input != "gray+seg":
        return None
    return method.seg or results.seg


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


def merged_claims(results: StudyResults) -> list[Claim]:
    """Merged vs each part, vs the best part, vs the parts' voting."""
    title = "The merged model beats its parts"
    ablation = results.ablation
    if ablation is None or not ablation.networks:
        return [
            skipped(
                "merged-vs-parts",
                title,
                PAPER["merged"],
                "the study ran no ablation (run it with --ablation)",
            )
        ]
    merged = _named(results, ablation.setting)
    parts = ablation.networks
    best = max(parts, key=lambda k: parts[k].mean(TRUTH)[METRIC] or -1e9)
    claims = [
        compare(
            "merged-vs-best-part",
            f"{title}: the best part ({best})",
            PAPER["merged"],
            merged,
            (parts[best].label, parts[best]),
        )
    ]
    claims += _ablation_extras(ablation, merged, title)
    for key, part in parts.items():
        claims.append(
            compare(
                f"merged-vs-{key}", f"{title}: {key}", PAPER["merged"], merged, (part.label, part)
            )
        )
    return claims


def _ablation_extras(ablation: Ablation, merged: tuple[str, Method], title: str) -> list[Claim]:
    """Merged vs the best compute-matched part, vs the widened network, vs the voting."""
    claims: list[Claim] = []
    if ablation.compute:
        matched = ablation.compute
        top = max(matched, key=lambda k: matched[k].mean(TRUTH)[METRIC] or -1e9)
        claims.append(
            compare(
                "merged-vs-best-part-compute",
                f"{title}, given its training FLOPs: the best compute-matched part ({top})",
                PAPER["merged"],
                merged,
                (matched[top].label, matched[top]),
            )
        )
    if ablation.wide is not None:
        claims.append(
            compare(
                "merged-vs-wide",
                "The merged model beats one network of its size",
                PAPER["merged"],
                merged,
                (ablation.wide.label, ablation.wide),
            )
        )
    if ablation.voting is not None:
        claims.append(
            compare(
                "merged-vs-voting",
                "The merged model beats the parts' voting",
                PAPER["voting"],
                merged,
                (ablation.voting.label, ablation.voting),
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
        claims.append(
            compare(
                f"post-vs-raw-{results.runs[a].input}{suffix}",
                f"Post-processed beats raw targets ({what} input)",
                PAPER["post"],
                _named(results, a),
                _named(results, b),
            )
        )
    if not claims:
        claims.append(
            skipped(
                "post-vs-raw",
                "Post-processed beats raw targets",
                PAPER["post"],
                "no two scratch runs differ only in post vs raw target",
            )
        )
    return claims


def segmentation_claims(results: StudyResults) -> list[Claim]:
    """Segmentation helps, with the exact labels (an upper bound) and with predicted ones."""
    pairs = list(_pairs(results, "input", "gray+seg", "gray"))
    claims: list[Claim] = []
    for labels in ("exact", "predicted"):
        cid, title = f"seg-{labels}", f"Segmentation ({labels} labels) helps"
        mine = [(a, b) for a, b in pairs if labels_of(results, results.runs[a]) == labels]
        if not mine:
            reason = (
                "no gray+seg run was fed the segmenter's labels (seg: predicted, with a "
                "segmenter: block and --seg-data)"
                if labels == "predicted"
                else "no gray+seg run was fed the renderer's exact labels (seg: exact, the "
                "upper bound)"
            )
            if not pairs:
                reason = "no two scratch runs differ only in gray vs gray+seg input"
            claims.append(skipped(cid, title, PAPER["seg"], reason))
            continue
        for a, b in mine:
            claims.append(
                compare(
                    f"{cid}-{results.runs[a].target}",
                    f"{title} ({results.runs[a].target} target)",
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
    return [
        compare(
            "mono-vs-stereo",
            title,
            PAPER["stereo"],
            _named(results, results.best),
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
        if run.kind != "warm":
            continue
        match = [k for k, m in scratch.items() if (m.input, m.target) == (run.input, run.target)]
        if match:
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
        claims.append(
            skipped(
                "warm-vs-scratch",
                title,
                PAPER["warm"],
                "the study has no warm-started run (--ablation, or kind: warm)",
            )
        )
    return claims


def study_claims(results: StudyResults) -> list[Claim]:
    """Every claim, in the report's order."""
    return [
        *merged_claims(results),
        *target_claims(results),
        *segmentation_claims(results),
        *stereo_claim(results),
        *warm_claims(results),
    ]
