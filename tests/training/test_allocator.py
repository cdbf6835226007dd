"""runtime/allocator.tune_allocator: a process that runs a model keeps its large buffers on
glibc's heap (no fresh mmap per buffer, no trimming when freed), so a training step or a
forward pass does not fault them back in; a user's own malloc settings are left alone.

Read through glibc's own accounting (mallinfo2) in a fresh process: deterministic, unlike page
fault counts, which depend on what else the heap holds."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys

import pytest

CHILD = """
import ctypes, json, sys
from spdnn_compiler.runtime.allocator import tune_allocator
tuned = tune_allocator() if sys.argv[1] == "tune" else None
fields = ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
          "fordblks", "keepcost")
class Info(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in fields]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
libc.malloc.restype = ctypes.c_void_p
block = libc.malloc(24 << 20)  # 24 MiB: an activation of a large batch, say
mapped = libc.mallinfo2().hblkhd  # bytes in blocks mmapped on their own
libc.free(ctypes.c_void_p(block))
kept = libc.mallinfo2().arena  # bytes of heap still held after the free
print(json.dumps({"tuned": tuned, "mapped": mapped, "kept": kept}))
"""
MIB = 1 << 20


def _child(mode: str, **env: str) -> dict[str, object]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, mode],
        env={**clean, **env},
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    return json.loads(out.stdout)


@pytest.mark.skipif(
    not hasattr(ctypes.CDLL(None), "mallinfo2"), reason="glibc >= 2.33 (mallinfo2) only"
)
def test_a_large_buffer_stays_on_the_heap() -> None:
    plain, tuned = _child("plain"), _child("tune")
    assert int(plain["mapped"]) >= 24 * MIB  # glibc maps it on its own, unmapped when freed
    assert int(plain["kept"]) < 24 * MIB
    assert tuned["tuned"] is True
    assert int(tuned["mapped"]) < 24 * MIB  # from the heap ...
    assert int(tuned["kept"]) >= 24 * MIB  # ... which keeps it after the free


def test_a_users_own_setting_wins() -> None:
    assert _child("tune", MALLOC_TRIM_THRESHOLD_="131072")["tuned"] is False
