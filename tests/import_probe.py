"""Import each named module in a process of its own that has loaded no module of the package.

Run as ``python tests/import_probe.py MODULE...``; prints one JSON object per module:
``{"module", "ok", "error"}``. The parent first imports the third-party libraries the package
uses (torch alone costs seconds), then forks one child per module, so each child starts from
the package unloaded, as a fresh interpreter would, without paying the libraries again.
"""

from __future__ import annotations

import importlib
import json
import multiprocessing
import sys

PRELOAD = ("torch", "numpy", "scipy.stats", "cv2", "PIL.Image", "matplotlib.pyplot", "pydantic")


def _probe(module: str) -> dict[str, object]:
    try:
        importlib.import_module(module)
    except BaseException as exc:  # noqa: BLE001 - any failure is the finding
        return {"module": module, "ok": False, "error": f"{type(exc).__name__}: {exc}"}
    return {"module": module, "ok": True, "error": ""}


def main(modules: list[str]) -> None:
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:  # an optional library not installed: the child imports what it can
            pass
    assert not [m for m in sys.modules if m.split(".")[0] == "spdnn_compiler"]
    context = multiprocessing.get_context("fork")
    with context.Pool(2, maxtasksperchild=1) as pool:  # a new child per module
        for result in pool.imap(_probe, modules):
            print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
