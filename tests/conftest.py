"""Fixtures shared by the compiler tests (plain helpers live in helpers.py)."""

from helpers import write_specs

__all__ = ["write_specs"]
