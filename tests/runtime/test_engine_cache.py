"""The disk cache of ONNX exports (engines/cache.py): a second build of the same model reads
the export instead of making it; a damaged or hostile entry is never loaded, but deleted and
written afresh; ``SPDNNC_CACHE_DIR`` moves or disables it; the least recently used entries go
beyond the caps; ``auto`` counts on a cached export for mid-sized jobs; a command hashes the
weights once for both (asking whether the export is cached, then reading it)."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import cast

import pytest
import torch

from spdnn_compiler.runtime.infer import engines, export
from spdnn_compiler.runtime.infer.engines import cache, common
from spdnn_compiler.runtime.infer.engines.factory import make_engine
from spdnn_compiler.runtime.infer.session import by_cache, engine_for, export_key
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.load import Loaded, load_for_inference

ORT = pytest.mark.skipif(not engines.installed("onnxruntime"), reason="onnxruntime not installed")


@pytest.fixture(scope="module")
def tiny(tiny_spec_path: str) -> Loaded:
    return load_for_inference([tiny_spec_path])


@pytest.fixture(scope="module")
def real(tiny: Loaded) -> bytes:
    """The tiny model's export, made once (the slow part)."""
    return export.onnx_bytes(common.rewrite(tiny.model, 1, tiny.size), 1, tiny.size)


@pytest.fixture
def where(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A private cache (SPDNNC_CACHE_DIR) and no export kept in the process."""
    monkeypatch.setenv(cache.ENV, str(tmp_path / "cache"))
    common.forget(None)  # the process's copy only
    return tmp_path / "cache" / cache.SUBFOLDER


@pytest.fixture
def exports(monkeypatch: pytest.MonkeyPatch, real: bytes) -> list[int]:
    """Count the exports (each returns the tiny model's real bytes)."""
    calls: list[int] = []

    def counted(*args: object) -> bytes:
        calls.append(1)
        return real

    monkeypatch.setattr(export, "onnx_bytes", counted)
    return calls


def _build(tiny: Loaded) -> bytes:
    common.forget(None)  # a new process: nothing kept in memory
    return common.onnx_of(tiny.model, 1, tiny.size, _key(tiny))


def _entries(where: Path) -> list[Path]:
    return sorted(where.glob("*.onnx"))


def _key(tiny: Loaded) -> str:
    return common.cache_key(tiny.model, 1, tiny.size, tiny.plan.source_sha256)


@ORT
def test_a_second_build_reads_the_cached_export(
    tiny: Loaded, where: Path, exports: list[int], real: bytes
) -> None:
    first = make_engine(tiny.model, 1, tiny.size, "onnxruntime", key=_key(tiny))
    (entry,) = _entries(where)
    assert entry.name == f"{_key(tiny)}-{hashlib.sha256(real).hexdigest()}.onnx"
    assert entry.read_bytes() == real
    common.forget(None)
    second = make_engine(tiny.model, 1, tiny.size, "onnxruntime", key=_key(tiny))
    assert len(exports) == 1  # the second engine came from the cache
    x = torch.rand(1, 1, *tiny.size).numpy()
    assert (first(x) == second(x)).all()
    trained = _trained(tiny)
    key = export_key(trained, "auto")
    assert key == _key(tiny) and export_key(trained, "onnxruntime") == key
    assert by_cache("auto", key) and not by_cache("onnxruntime", key)
    assert export_key(tiny, "auto") is None  # random weights: never kept, never counted on
    assert export_key(trained, "torch") is None and not by_cache("auto", None)


def _trained(tiny: Loaded, model: torch.nn.Module | None = None) -> Loaded:
    """``tiny`` as if its weights were trained (a checkpoint's), with ``model`` if given."""
    return dataclasses.replace(
        tiny, model=model or tiny.model, checkpoint=cast(Checkpoint, object())
    )


@ORT
def test_auto_hashes_the_weights_once_to_ask_and_to_read(
    tiny: Loaded, where: Path, exports: list[int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``eval`` and ``predict`` with ``--engine auto``: one key for whether the export is
    cached and for reading it (it hashed every weight twice)."""
    _build(tiny)  # the export in the cache
    common.forget(None)  # a new process
    model = copy.deepcopy(tiny.model)  # the same weights, its state_dict counted
    hashed: list[int] = []
    state_dict = model.state_dict
    monkeypatch.setattr(model, "state_dict", lambda: hashed.append(1) or state_dict())
    trained = _trained(tiny, model)
    key = export_key(trained, "auto")
    assert by_cache("auto", key)
    engine = engine_for(trained, "onnxruntime", "fp32", "cpu", 1, images=200, key=key)
    assert engine.name == "onnxruntime" and len(hashed) == 1  # once for both
    assert len(exports) == 1  # the engine's export came from the cache


@ORT
def test_an_untrained_models_export_is_not_kept(
    tiny: Loaded, where: Path, exports: list[int]
) -> None:
    """Random weights are new in every process: their export would never be read again."""
    engine_for(tiny, "onnxruntime", "fp32", "cpu", 1, key=export_key(tiny, "onnxruntime"))
    assert len(exports) == 1 and not where.exists()


def test_without_a_key_nothing_is_cached(tiny: Loaded, where: Path, exports: list[int]) -> None:
    common.onnx_of(tiny.model, 1, tiny.size)
    assert not where.exists() and len(exports) == 1


def _damage_truncate(entry: Path) -> None:
    entry.write_bytes(entry.read_bytes()[:100])


def _damage_flip(entry: Path) -> None:
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))


def _damage_folder(entry: Path) -> None:
    entry.unlink()
    entry.mkdir()


@pytest.mark.parametrize("damage", [_damage_truncate, _damage_flip, _damage_folder])
def test_a_damaged_entry_is_ignored_and_rewritten(
    tiny: Loaded, where: Path, exports: list[int], real: bytes, damage: Callable[[Path], None]
) -> None:
    _build(tiny)
    (entry,) = _entries(where)
    damage(entry)
    assert _build(tiny) == real  # exported again, never the damaged bytes
    assert len(exports) == 2
    if entry.is_file():  # a folder in the way cannot be replaced: the export is just not kept
        assert entry.read_bytes() == real
        assert _build(tiny) == real and len(exports) == 2  # and then read again


def test_a_hostile_entry_is_never_loaded(
    tiny: Loaded, where: Path, exports: list[int], real: bytes, tmp_path: Path
) -> None:
    """Bytes whose hash is not their name's, and a link with the right name and bytes: neither
    is read, both are deleted, and the link's target is never written through."""
    key, digest = _key(tiny), hashlib.sha256(real).hexdigest()
    where.mkdir(parents=True)
    forged = b"\x08\x07" + bytes(64)  # not what was exported, under the export's hash
    (where / f"{key}-{digest}.onnx").write_bytes(forged)
    assert _build(tiny) == real and len(exports) == 1
    assert (where / f"{key}-{digest}.onnx").read_bytes() == real
    name = where / f"{key}-{digest}.onnx"
    victim = tmp_path / "victim.onnx"
    victim.write_bytes(real)  # the right bytes, behind a link under the right name
    name.unlink()
    name.symlink_to(victim)
    assert cache.lookup(key) is None  # a link is not followed
    assert not name.is_symlink() and victim.read_bytes() == real  # the link is removed
    name.symlink_to(victim)
    victim.write_bytes(b"another file")
    assert cache.store(key, real) == name
    assert victim.read_bytes() == b"another file"  # never written through
    assert not name.is_symlink() and name.read_bytes() == real


def test_the_folder_follows_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(cache.ENV, raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.folder() == tmp_path / "home" / ".cache" / "spdnnc" / cache.SUBFOLDER
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.folder() == tmp_path / "xdg" / "spdnnc" / cache.SUBFOLDER
    monkeypatch.setenv(cache.ENV, str(tmp_path / "mine"))
    assert cache.folder() == tmp_path / "mine" / cache.SUBFOLDER
    for off in (cache.OFF, cache.OFF.upper()):
        monkeypatch.setenv(cache.ENV, off)
        assert cache.folder() is None


def test_off_keeps_nothing_and_exports_each_time(
    tiny: Loaded, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exports: list[int]
) -> None:
    monkeypatch.setenv(cache.ENV, cache.OFF)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    _build(tiny)
    _build(tiny)
    assert len(exports) == 2
    assert list(tmp_path.iterdir()) == []  # no folder named off, nothing in XDG_CACHE_HOME
    assert not by_cache("auto", _key(tiny))


def test_an_unwritable_cache_is_skipped(
    tiny: Loaded, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exports: list[int], real: bytes
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(cache.ENV, str(blocker))
    assert _build(tiny) == real and _build(tiny) == real
    assert len(exports) == 2 and blocker.read_text() == "not a folder"


def _stored(key: str, data: bytes, age: float) -> Path:
    path = cache.store(key, data)
    assert path is not None
    stamp = path.stat().st_mtime - age
    os.utime(path, (stamp, stamp))
    return path


def test_the_least_recently_used_entries_go_beyond_the_caps(
    where: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cache, "MAX_ENTRIES", 3)
    keys = [hashlib.sha256(bytes([i])).hexdigest() for i in range(5)]
    for i, key in enumerate(keys[:3]):  # keys[0] the oldest
        _stored(key, key.encode(), 100.0 * (3 - i))
    assert cache.lookup(keys[0]) == keys[0].encode()  # used now: the most recent
    _stored(keys[3], keys[3].encode(), 0.0)
    left = {p.name.split("-")[0] for p in _entries(where)}
    assert left == {keys[0], keys[2], keys[3]}  # keys[1] was the least recently used
    monkeypatch.setattr(cache, "MAX_BYTES", 2 * len(keys[4]) + 10)  # room for two entries
    _stored(keys[4], keys[4].encode(), 0.0)
    left = {p.name.split("-")[0] for p in _entries(where)}
    assert keys[4] in left and len(left) == 2
    stale = where / ".x.onnx.tmp"
    stale.write_bytes(b"half")
    os.utime(stale, (0, 0))
    cache.evict(where)
    assert not stale.exists()


@ORT
def test_a_cached_export_that_disagrees_is_exported_again(
    tiny: Loaded, where: Path, real: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A well-formed entry under the right name and hash but of other weights (a stale key):
    the engine's check against torch catches it, and the entry is replaced by a fresh export."""
    other = copy.deepcopy(tiny.model)
    with torch.no_grad():
        next(other.parameters()).add_(1.0)
    wrong = export.onnx_bytes(common.rewrite(other, 1, tiny.size), 1, tiny.size)
    assert cache.store(_key(tiny), wrong) is not None
    calls: list[int] = []
    monkeypatch.setattr(export, "onnx_bytes", lambda *a: calls.append(1) or real)
    common.forget(None)
    engine = make_engine(tiny.model, 1, tiny.size, "onnxruntime", key=_key(tiny))
    assert engine.name == "onnxruntime"
    (entry,) = _entries(where)
    assert len(calls) == 1 and entry.read_bytes() == real  # exported again, and kept


def test_auto_counts_on_a_cached_export_for_mid_sized_jobs() -> None:
    mid = engines.CACHED_WORK + 1
    assert engines.CACHED_WORK < mid <= engines.SMALL_WORK
    assert engines.by_work("auto", mid, exported=False) == "torch"
    assert engines.by_work("auto", mid, exported=True) == "auto"
    assert engines.by_work("auto", engines.CACHED_WORK, exported=True) == "torch"
    assert engines.by_work("onnxruntime", 1, exported=True) == "onnxruntime"
    assert engines.by_work("auto", None, exported=False) == "auto"
