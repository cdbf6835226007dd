"""Zip-bomb checkpoints under an address-space limit: ``spdnnc eval`` ends with exit 2 and one
clean message (after eval's first progress line), never a MemoryError traceback, however much
the file claims or inflates to.

Each file is a 2-3 MB zip whose ``data.pkl`` is a genuine deflate stream of 1.9 or 2.4 GiB of
zeros (one compressed MiB repeated: after a full flush, deflate output does not depend on what
came before), its directory stating that size or lying that it is 1 KiB.
"""

from __future__ import annotations

import os
import resource
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

MIB = 1 << 20
LIMIT = 3 << 29  # 1.5 GiB of address space for the whole spdnnc process (torch included)


def _zeros(mib: int) -> bytes:
    """A raw deflate stream that inflates to ``mib`` MiB of zeros."""
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = packer.compress(bytes(MIB)) + packer.flush(zlib.Z_FULL_FLUSH)
    again = packer.compress(bytes(MIB)) + packer.flush(zlib.Z_FULL_FLUSH)
    assert block == again  # the stream is a repetition
    return block * mib + packer.flush()


def _zip(entries: list[tuple[str, int, bytes, int, int]]) -> bytes:
    """A zip of (name, method, data, crc, stated size) entries, written field by field."""
    body, directory = bytearray(), bytearray()
    for name, method, data, crc, size in entries:
        raw, offset = name.encode(), len(body)
        sizes = (crc, len(data), size, len(raw))
        body += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, *sizes, 0)
        body += raw + data
        directory += struct.pack(
            "<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0, 0x21, *sizes, 0, 0, 0, 0, 0,
            offset,
        )  # fmt: skip
        directory += raw
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(entries), len(entries), len(directory),
                      len(body), 0)  # fmt: skip
    return bytes(body + directory + end)


def _bomb(path: Path, mib: int, stated: int) -> Path:
    version = b"3\n"
    path.write_bytes(_zip([
        ("bomb/data.pkl", 8, _zeros(mib), 0, stated),  # CRC never reached: 0
        ("bomb/version", 0, version, zlib.crc32(version), len(version)),
    ]))  # fmt: skip
    assert path.stat().st_size < 3 * MIB
    return path


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))


CASES = {
    # the directory says 2.4 GiB: refused by the cap before anything inflates
    "stated 2.4 GiB": (2500, 2500 * MIB, "the checkpoint would inflate to 2.4 GB (at most 2 GB"),
    # under the cap but over the address space: the allocation fails, named as such
    "stated 1.9 GiB": (1900, 1900 * MIB, "the checkpoint inflates to 1.9 GB, more memory than"),
    # the directory lies (1 KiB): torch inflates only what it stated, the pickle is zeros
    "lying 1 KiB": (2500, 1024, "its pickle is damaged (Unsupported operand 0)"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_zip_bomb_checkpoint_is_refused_within_the_memory_limit(
    case: str, tmp_path: Path
) -> None:
    mib, stated, words = CASES[case]
    bomb = _bomb(tmp_path / "bomb.pt", mib, stated)
    # one thread and two malloc arenas, so the baseline does not grow with the machine's cores
    env = os.environ | {"OMP_NUM_THREADS": "1", "MALLOC_ARENA_MAX": "2"}
    cmd = [sys.executable, "-m", "spdnn_compiler", "eval", str(bomb), "--data", str(tmp_path)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env,
                            preexec_fn=_limited)  # fmt: skip
    assert result.returncode == 2, result.stderr[-2000:]
    first, *message = result.stderr.splitlines()
    assert first.startswith("eval: ") and first.endswith(f"loading {bomb} ..."), first
    assert message[0].startswith(f"{bomb}: ") and words in message[0], result.stderr
    assert "Traceback" not in result.stderr and "MemoryError" not in result.stderr
    assert len(message) == 2  # after eval's first line: one located message and its hint


BIG_SPEC = """\
name: big
input: {channels: 1, height: 32, width: 96}
defaults: {filters: 4}
layers: [3C, 3C4P, 3000F, 192F, 3C4P]
"""


def test_a_checkpoint_smaller_than_its_spec_is_refused_before_building(
    tiny_run: Path, tmp_path: Path
) -> None:
    """A small checkpoint whose (forged, hash-consistent) spec asks for more parameters than
    it holds, and more than CHEAP_PARAMS (lowered to 1,000 here), is refused by comparing what
    it holds with the spec's parameter count before the model is built."""
    import torch

    from spdnn_compiler.runtime.model.plan import plan_from_spec_yaml

    ckpt = torch.load(tiny_run / "last.pt", weights_only=True)
    from spdnn_compiler.runtime.model import load

    assert load.CHEAP_PARAMS == 50_000_000
    plan = plan_from_spec_yaml(BIG_SPEC, "forged")
    ckpt["spec_yaml"], ckpt["source_sha256"] = BIG_SPEC, plan.source_sha256
    forged = tmp_path / "forged.pt"
    torch.save(ckpt, forged)
    code = (
        "import spdnn_compiler.runtime.model.load as load\n"
        "def refuse(*a, **k):\n    raise SystemExit('INSTANTIATED')\n"
        "load.instantiate = refuse\n"
        "load.CHEAP_PARAMS = 1000\n"
        "from spdnn_compiler.errors import SpdnnError\n"
        f"try:\n    load.load_for_inference([{str(forged)!r}])\n"
        "except SpdnnError as e:\n    print('refused:', e)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert "refused:" in result.stdout, result.stdout + result.stderr
    assert "weight values, but the spec it carries has" in result.stdout
    assert "INSTANTIATED" not in result.stdout + result.stderr
