"""``spdnnc experiment analyse``: the claims of a finished study computed again from its
``results.json`` (the per-image metrics it holds), under this spdnnc's analysis and the family
of a study file, without training anything; ``results.json`` and ``tables.txt`` are rewritten.

The family the claims were decided within is written with them (``family``: its ids, effect
and the file it was read from), so the Holm-adjusted p of a file analysed with ``--study``
say which family they were adjusted within, and a later plain ``analyse`` keeps it.
"""

from __future__ import annotations

from pathlib import Path

from ...fileio import write_atomic
from ..lock import folder_lock
from .claims import study_claims
from .results import RESULTS, VERSION, FamilyUsed, StudyResults, stored_name
from .resultsfile import read_results
from .studyfile import read_study
from .tables import render_tables
from .verdicts import Family, family_record, recorded_family

TABLES = "tables.txt"


def study_family(study_file: str | Path | None, results: StudyResults) -> FamilyUsed:
    """The family of ``study_file`` (validated like any study file), else the one the results
    were decided within (:func:`.verdicts.recorded_family`), as results.json records it."""
    if study_file is None:
        if results.family is not None:
            return results.family
        return family_record(recorded_family(results))
    study = read_study(study_file)[0]
    declared = study.claims
    family = Family() if declared is None else Family(tuple(declared.family), declared.effect)
    return family_record(family, stored_name(str(study_file)))


def reanalyse(study_dir: str | Path, study_file: str | Path | None = None) -> StudyResults:
    """The study's claims decided again (:func:`.claims.study_claims`) within
    :func:`study_family`; writes results.json (in this spdnnc's format version, with the family
    used) and tables.txt, atomically, and returns the results."""
    folder = Path(study_dir)
    results = read_results(folder)  # before the lock: a missing study is not created
    with folder_lock(folder, "study folder"):  # never beside a running experiment run
        results = read_results(folder)
        family = study_family(study_file, results)
        results = results.model_copy(update={"family": family})
        claims = study_claims(results)  # within the family just recorded
        updated = StudyResults.model_validate(
            {
                **results.model_dump(),
                "claims": [c.model_dump() for c in claims],
                "version": VERSION,
            }
        )
        write_atomic(folder / RESULTS, updated.to_json())
        write_atomic(folder / TABLES, render_tables(updated))
    return updated
