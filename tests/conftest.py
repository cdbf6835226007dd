"""Fixtures shared by the compiler tests (plain helpers live in helpers.py).

Hypothesis: under CI (the ``CI`` environment variable set) every property test draws the same
examples each run (``derandomize``), so a submission is judged on reproducible inputs; locally
each run explores new ones. ``HYPOTHESIS_PROFILE=default`` or ``=ci`` picks one explicitly.
"""

import os

from helpers import write_specs
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(
    os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "default")
)

__all__ = ["write_specs"]
