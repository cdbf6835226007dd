"""Reading ``results.json``: the bounded read, the format and version check, the range of every
number, then every field of :class:`.results.StudyResults`; any problem a :class:`DataError`
naming the field."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ...errors import DataError, Location
from ...validation import problem
from .numbers import number_problem
from .results import FORMAT, MAX_RESULTS_BYTES, READABLE, RESULTS, VERSION, StudyResults


def read_results(study_dir: str | Path) -> StudyResults:
    """The validated ``results.json`` of a study folder; DataError naming the bad field."""
    path = Path(study_dir) / RESULTS
    where = Location(str(path))
    hint = "pass the --out folder of `spdnnc experiment run` (it holds results.json)"
    if not path.is_file():
        raise DataError("the folder holds no results.json of a study", where, hint=hint)
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_RESULTS_BYTES + 1)
    except OSError as exc:
        raise DataError(f"cannot read the file ({exc.strerror})", where) from None
    if len(raw) > MAX_RESULTS_BYTES:
        raise DataError(f"results.json is larger than {MAX_RESULTS_BYTES:,} bytes", where)
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise DataError("the file is not UTF-8 text", where, hint=hint) from None
    except json.JSONDecodeError as exc:
        raise DataError(
            f"the file is not valid JSON ({exc.msg})",
            Location(str(path), exc.lineno, exc.colno),
            hint="rerun `spdnnc experiment run`; it rewrites results.json",
        ) from None
    except RecursionError:
        raise DataError("the file nests too deeply to be the results of a study", where) from None
    except ValueError:  # an integer of more than sys.get_int_max_str_digits() digits
        message = "results.json: a number in the file is too long to be read"
        raise DataError(message, where, hint=hint) from None
    return validate_results(data, where, hint)


def validate_results(data: Any, where: Location, hint: str) -> StudyResults:
    """Check the format and version, the range of every number, then every field."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DataError(
            f"the file is not the results of a study (no format {FORMAT!r})", where, hint=hint
        )
    version = data.get("version")
    if version not in READABLE:
        shown = str(version)[:20] if isinstance(version, int | str) else "?"
        raise DataError(
            f"the results are in version {shown} of the study format; this spdnnc reads "
            f"versions {READABLE[0]}-{VERSION}",
            where,
            hint="rerun the study with this spdnnc (finished runs are reused where unchanged)",
        )
    bad_number = number_problem(data)
    if bad_number is not None:
        raise DataError(f"results.json: {bad_number}"[:300], where, hint=hint)
    try:
        return StudyResults.model_validate(data)
    except ValidationError as exc:
        raise DataError(f"results.json: {problem(exc)}", where, hint=hint) from None
    except RecursionError:
        raise DataError("the file nests too deeply to be the results of a study", where) from None
