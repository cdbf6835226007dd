"""runtime/allocator.tune_allocator: a training process keeps its freed buffers instead of
faulting them back in each step (glibc), and leaves a user's own malloc settings alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

CHILD = """
import json, resource, sys
import torch
from spdnn_compiler.runtime.allocator import tune_allocator
tuned = tune_allocator() if sys.argv[1] == "tune" else None
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):  # a step's pattern: activations alive together, then all freed
    held = [torch.ones(10 << 18) for _ in range(8)]  # 8 float32 buffers of 10 MiB, written
    del held
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(json.dumps({"tuned": tuned, "faults": faults}))
"""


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


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_tuned_buffers_stay_in_the_process() -> None:
    plain, tuned = _child("plain"), _child("tune")
    assert tuned["tuned"] is True
    pages = 10 * 8 * (10 << 20) // 4096  # what faulting every buffer back in would cost
    assert int(plain["faults"]) > pages * 3 // 4  # glibc gives them back to the kernel ...
    assert int(tuned["faults"]) < pages // 3  # ... a tuned process keeps them


def test_a_users_own_setting_wins() -> None:
    assert _child("tune", MALLOC_TRIM_THRESHOLD_="131072")["tuned"] is False
