"""``spdnnc experiment analyse``: the claims of a finished study computed again from its
``results.json`` (the per-image metrics it holds), under this spdnnc's analysis and the family
of a study file, without training anything; ``results.json`` and ``tables.txt`` are rewritten.
"""

from __future__ import annotations

from pathlib import Path

from ...fileio import write_atomic
from ..lock import folder_lock
from .claims import study_claims
from .results import RESULTS, VERSION, StudyResults
from .resultsfile import read_results
from .studyfile import read_study
from .tables import render_tables
from .verdicts import Family, family_of

TABLES = "tables.txt"


def study_family(study_file: str | Path | None, results: StudyResults) -> Family:
    """The family of ``study_file`` (validated like any study file), else the one the results'
    own study file declared."""
    if study_file is None:
        return family_of(results.study_yaml)
    study = read_study(study_file)[0]
    if study.claims is None:
        return Family()
    return Family(tuple(study.claims.family), study.claims.effect)


def reanalyse(study_dir: str | Path, study_file: str | Path | None = None) -> StudyResults:
    """The study's claims decided again (:func:`.claims.study_claims`); writes results.json (in
    this spdnnc's format version) and tables.txt, atomically, and returns the results."""
    folder = Path(study_dir)
    results = read_results(folder)  # before the lock: a missing study is not created
    with folder_lock(folder, "study folder"):  # never beside a running experiment run
        results = read_results(folder)
        claims = study_claims(results, study_family(study_file, results))
        updated = StudyResults.model_validate(
            {**results.model_dump(), "claims": [c.model_dump() for c in claims], "version": VERSION}
        )
        write_atomic(folder / RESULTS, updated.to_json())
        write_atomic(folder / TABLES, render_tables(updated))
    return updated
