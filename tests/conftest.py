"""Fixtures shared by the compiler tests (plain helpers live in helpers.py).

Hypothesis: under CI (the ``CI`` environment variable set) every property test draws the same
examples each run (``derandomize``), so a submission is judged on reproducible inputs; locally
each run explores new ones. ``HYPOTHESIS_PROFILE=default`` or ``=ci`` picks one explicitly.

The engines' export cache (``SPDNNC_CACHE_DIR``) is a folder of the test session, so the suite
never writes into the user's ``~/.cache`` (commands the tests start inherit it).
"""

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import write_specs
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(
    os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "default")
)

__all__ = ["write_specs"]


@pytest.fixture(scope="session", autouse=True)
def engine_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """``SPDNNC_CACHE_DIR`` for the whole session: a temporary folder."""
    folder = tmp_path_factory.mktemp("engine-cache")
    before = os.environ.get("SPDNNC_CACHE_DIR")
    os.environ["SPDNNC_CACHE_DIR"] = str(folder)
    yield folder
    if before is None:
        os.environ.pop("SPDNNC_CACHE_DIR", None)
    else:
        os.environ["SPDNNC_CACHE_DIR"] = before
