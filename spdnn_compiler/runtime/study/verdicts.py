"""The pre-registered family of claims and their verdicts: Holm's adjustment within the family,
then the rule of :func:`.stats.verdict` (docs/study.md)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from . import paper_numbers
from .results import Claim, FamilyUsed, StudyResults
from .stats import holm, verdict

METRIC, TRUTH = "psnr", "exact"
EFFECT = 0.5  # dB: the smallest effect of interest when the study file names none


@dataclass(frozen=True)
class Family:
    """The pre-registered claims (ids, in order; None: every claim, each once) and the
    smallest effect of interest in dB."""

    ids: tuple[str, ...] | None = None
    effect: float = EFFECT


class _Declared(BaseModel):
    """A study file's ``claims:`` block as any version of spdnnc wrote it: the family's ids
    and, when it is a positive number, the effect of interest (other keys ignored)."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    family: list[Any]
    effect: object = EFFECT


class _Declaring(BaseModel):
    """A study file, as far as its ``claims:`` block."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    claims: _Declared | None = None


def family_of(study_yaml: str) -> Family:
    """The family a study file's text declares under ``claims:`` (the default without one)."""
    try:
        declared = _Declaring.model_validate(yaml.safe_load(study_yaml)).claims
    except (yaml.YAMLError, ValidationError):
        return Family()
    if declared is None:
        return Family()
    effect = declared.effect
    if not (isinstance(effect, int | float) and 0 < effect < math.inf):
        effect = EFFECT  # not a positive number: the default
    return Family(tuple(str(c) for c in declared.family), float(effect))


def recorded_family(results: StudyResults) -> Family:
    """The family the results were decided within (:attr:`.StudyResults.family`), else, for
    results written before it was kept, the one their study file declares."""
    if results.family is None:
        return family_of(results.study_yaml)
    ids = results.family.ids
    return Family(tuple(ids) if ids is not None else None, results.family.effect)


def family_record(family: Family, study_file: str | None = None) -> FamilyUsed:
    """``family`` as results.json keeps it, read from ``study_file`` (None: the results' own)."""
    ids = list(family.ids) if family.ids is not None else None
    return FamilyUsed(ids=ids, effect=family.effect, study_file=study_file)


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
        **asdict(paper_numbers.claim_figure(cid)),
    )


def _deciding_p(c: Claim) -> float | None:
    """The p-value a claim's verdict rests on: the two-sided test, or for "comparable" the
    band test its interval points to (equivalence inside the band, beyond it outside)."""
    if c.kind != "comparable" or c.low is None or c.high is None:
        return c.p_value
    outside = c.low > c.margin or c.high < -c.margin
    return c.p_beyond if outside else c.p_within


def decide(claims: list[Claim], family: Family) -> list[Claim]:
    """Holm-adjusted p within the family and the verdicts; the family's order first, a claim
    outside it marked (``family`` False: exploratory, its own p unadjusted), a pre-registered
    claim the study cannot test skipped."""
    by_id = {c.id: c for c in claims}
    ids = list(family.ids) if family.ids is not None else [c.id for c in claims]
    members = [
        by_id.get(cid)
        or skipped(cid, f"{cid} (pre-registered)", "", "the study has no runs for it")
        for cid in ids
    ]
    others = [c for c in claims if c.id not in set(ids)]
    tested = [m for m in members if m.verdict != "skipped"]
    adjusted = dict(
        zip((m.id for m in tested), holm([_deciding_p(m) for m in tested]), strict=True)
    )
    out = []
    for c, in_family in [(m, True) for m in members] + [(o, False) for o in others]:
        if c.verdict == "skipped":
            out.append(c.model_copy(update={"family": in_family}))
            continue
        effect = c.margin if c.kind == "comparable" else family.effect
        p = adjusted[c.id] if in_family else _deciding_p(c)
        assert c.low is not None and c.high is not None
        shown = verdict(c.kind, (c.low, c.high), p, c.mde, effect, c.margin)
        note = c.reason if in_family else "exploratory: not in the pre-registered family"
        out.append(
            c.model_copy(
                update={
                    "p_holm": p if in_family else None,
                    "effect": effect,
                    "verdict": shown,
                    "family": in_family,
                    "reason": note,
                }
            )
        )
    return out
