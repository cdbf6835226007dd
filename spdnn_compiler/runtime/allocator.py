"""The allocator setting every process that runs a model starts with (glibc's malloc).

It imports no numpy or torch (ctypes, os), so ``predict`` prints its first line before torch
loads and on ONNX Runtime or OpenVINO never loads it.
"""

from __future__ import annotations

import ctypes
import os

MMAP_THRESHOLD = 32 << 20  # bytes: blocks below this come from the heap, not a fresh mmap
TRIM_THRESHOLD = 1 << 30  # bytes of free heap kept before it is given back to the kernel
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (<malloc.h>)
# The same setting as glibc's environment variables (a child process started with them).
MALLOC_ENV = {
    "MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD),
    "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD),
}


def tune_allocator() -> bool:
    """Keep a model's buffers in the process (glibc only); True when set. Every process that
    runs a model calls it: training's setup, the engines, predict and bench.

    glibc's malloc serves blocks over its mmap threshold (dynamic, from 128 KiB) with fresh
    ``mmap`` calls and unmaps them when freed, so every training step faulted its activations
    and gradients back in (~42,000 minor page faults a step for the paper's model at batch 8)
    and every forward pass of a fresh process its activations (~25 % of its CPU time). With the
    thresholds raised a step faults ~0 times and ran 1.05-1.13x faster on the 2-core AVX2 EPYC
    (benchmarks/step_profile.py, docs/training.md); the arithmetic is the same. Left alone
    when the user set ``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_TRIM_THRESHOLD_`` or the C
    library has no ``mallopt`` (musl, macOS)."""
    if set(MALLOC_ENV) & set(os.environ):
        return False
    mallopt = getattr(ctypes.CDLL(None), "mallopt", None)
    if mallopt is None:
        return False
    return bool(
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
