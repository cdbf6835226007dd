"""A split's samples preprocessed once at the model's size, as memory-mapped ``.npy`` arrays.

One cache entry holds, for the ``N`` samples of a split in the order of ``names.json``:
``input.npy`` (N,C,H,W) float32, ``target.npy`` (N,1,H,W) float32, ``target_valid.npy`` and
``valid.npy`` (N,1,H,W) bool, ``depth.npy`` (N,1,H,W) float32 (metres): exactly what
:func:`samples.load_sample` gives, so a cached sample equals one read from the PNGs.

The entry's folder is named by its key: a SHA-256 over the options (inputs, target, truth,
size, max_depth, split, names), the code that makes a sample (this module's version, the
source of the modules that define a sample, OpenCV's version) and each source file's
(relative path, size, mtime_ns); a changed file or option gives a new key and a rebuild.
Entries live in ``<data>/.cache/`` or, where the data folder is not writable, in
``$XDG_CACHE_HOME/spdnnc/<hash of the data folder>/`` (``cache_dir`` overrides both).

Building writes a temporary folder (``.tmp-KEY-HOST-PID-RANDOM``), fills it in parallel with
the worker pool (a progress bar on a terminal), writes ``meta.json`` last and renames the
folder into place: readers never see a partial entry. Of two builders racing, the one whose
rename fails uses the winner's entry. Temporaries of dead builders on this host are removed;
older entries of the same options (their files have changed) are removed after a build.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import socket
from dataclasses import asdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.lib.format import open_memmap

from ...errors import DataError, Location
from ..workers import check_jobs, imap_progress
from .io import atomic_write_json
from .layout import read_json
from .samples import KEYS, SampleSpec, load_sample, sample_paths
from .sources import DataSource, open_source

VERSION = 1  # bump when the meaning of a cached array changes
FOLDER = ".cache"
META = "meta.json"
NAMES = "names.json"
DISK_SHARE = 0.5  # a cache may take at most this share of the free disk space
_CODE = ("samples.py", "inputs.py", "camera.py", "sources.py", "io.py")
_HINT = "pass --no-cache to read the PNGs every epoch, or set XDG_CACHE_HOME to a writable folder"
_SOURCES: dict[str, DataSource] = {}  # the pool's workers (forked) find the source here


def _dtypes(spec: SampleSpec) -> dict[str, tuple[np.dtype[Any], tuple[int, ...]]]:
    """dtype and per-sample shape of each array."""
    h, w = spec.size
    f32, boolean = np.dtype(np.float32), np.dtype(np.bool_)
    return {
        "input": (f32, (spec.channels, h, w)),
        "target": (f32, (1, h, w)),
        "target_valid": (boolean, (1, h, w)),
        "depth": (f32, (1, h, w)),
        "valid": (boolean, (1, h, w)),
    }


def sample_bytes(spec: SampleSpec) -> int:
    """Bytes one sample takes in the cache."""
    return sum(dt.itemsize * int(np.prod(shape)) for dt, shape in _dtypes(spec).values())


def _code_digest() -> str:
    """SHA-256 of the code that defines a sample and of OpenCV's version."""
    digest = hashlib.sha256(f"{VERSION} {cv2.__version__} {np.__version__}".encode())
    here = Path(__file__).parent
    for name in _CODE:
        digest.update((here / name).read_bytes())
    return digest.hexdigest()


def _options(split: str, names: list[str], spec: SampleSpec) -> dict[str, Any]:
    """The options part of the key (JSON-able)."""
    return {"split": split, "names": names, **asdict(spec), "inputs": str(spec.inputs)}


def cache_key(
    source: DataSource, split: str, names: list[str], spec: SampleSpec
) -> tuple[str, str]:
    """(options id, key): SHA-256s of the options, and of the options, code and file stats."""
    options = hashlib.sha256(json.dumps(_options(split, names, spec), sort_keys=True).encode())
    digest = hashlib.sha256(f"{options.hexdigest()} {_code_digest()}".encode())
    root = source.root
    for name in names:
        for path in sample_paths(source, name, spec).values():
            try:
                stat = path.stat()
            except OSError as exc:
                why = exc.strerror or str(exc)
                raise DataError(f"cannot read the file ({why})", Location(str(path))) from None
            where = os.path.relpath(path, root)
            digest.update(f"{where}\0{stat.st_size}\0{stat.st_mtime_ns}\n".encode())
    return options.hexdigest(), digest.hexdigest()


def _user_cache(root: Path) -> Path:
    """``$XDG_CACHE_HOME/spdnnc/<hash of the data folder>`` (default ``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    tag = hashlib.sha256(str(root.resolve()).encode()).hexdigest()[:16]
    return Path(base) / "spdnnc" / tag


def _writable(folder: Path) -> bool:
    """True if ``folder`` exists (is made) and this process may write in it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK | os.X_OK)


def cache_folders(root: Path, cache_dir: Path | None) -> list[Path]:
    """The folders to look for an entry in, the first writable one being where to build."""
    if cache_dir is not None:
        return [Path(cache_dir)]
    return [Path(root) / FOLDER, _user_cache(Path(root))]


class SampleCache:
    """An opened cache entry: read-only memory maps of a split's arrays, by name."""

    def __init__(self, path: Path, key: str, names: list[str], spec: SampleSpec) -> None:
        self.path, self.key, self.spec = Path(path), key, spec
        self.names = list(names)
        self.row = {name: i for i, name in enumerate(self.names)}
        self.arrays = _open_arrays(self.path, len(self.names), spec)

    def __len__(self) -> int:
        return len(self.names)

    def rows(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Copies of rows ``rows`` (B,) of every array: (B,C,H,W) and (B,1,H,W)."""
        return {key: np.asarray(array[rows]) for key, array in self.arrays.items()}

    def __getstate__(self) -> dict[str, Any]:  # a spawned worker maps the files itself
        return {"path": self.path, "key": self.key, "names": self.names, "spec": self.spec}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["path"], state["key"], state["names"], state["spec"])  # type: ignore[misc]


def _open_arrays(path: Path, count: int, spec: SampleSpec) -> dict[str, np.ndarray]:
    """The entry's arrays as read-only memory maps; DataError unless each has the right form."""
    arrays = {}
    for key, (dtype, shape) in _dtypes(spec).items():
        file = path / f"{key}.npy"
        try:
            array = np.load(file, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DataError(f"unreadable cache array ({exc})", Location(str(file))) from None
        if array.dtype != dtype or array.shape != (count, *shape):
            raise DataError(
                f"cache array of shape {array.shape} {array.dtype}, expected "
                f"{(count, *shape)} {dtype}",
                Location(str(file)),
            )
        arrays[key] = array
    return arrays


def _valid_entry(path: Path, key: str, names: list[str], spec: SampleSpec) -> SampleCache | None:
    """The entry at ``path`` if it is complete and of ``key``; None otherwise."""
    meta_file = path / META
    if not meta_file.is_file():
        return None
    try:
        meta = read_json(meta_file, "cache metadata", 1 << 16)
        stored = read_json(path / NAMES, "cache names", 64 << 20)
        if meta.get("key") != key or stored != names:
            return None
        return SampleCache(path, key, names, spec)
    except (DataError, AttributeError):
        return None


def open_cache(
    source: DataSource | Path,
    split: str,
    names: list[str],
    spec: SampleSpec,
    cache_dir: Path | None = None,
    jobs: int | None = None,
) -> SampleCache:
    """The cache entry of these samples, built first if there is none (or it is out of date)."""
    source = open_source(source)
    options, key = cache_key(source, split, names, spec)
    folders = cache_folders(source.root, cache_dir)
    for folder in folders:
        found = _valid_entry(folder / key, key, names, spec)
        if found is not None:
            return found
    refused: list[DataError] = []
    for folder in folders:  # the first writable one with room
        if not _writable(folder):
            continue
        try:
            _check_space(folder, len(names), spec, split)
        except DataError as exc:
            refused.append(exc)
            continue
        return _build(folder, source, split, names, spec, options, key, jobs)
    if refused:
        raise refused[0]
    raise DataError("no writable folder for the data cache", Location(str(folders[0])), hint=_HINT)


def _check_space(folder: Path, count: int, spec: SampleSpec, split: str) -> None:
    """DataError if the entry would take more than ``DISK_SHARE`` of the free disk space."""
    need = count * sample_bytes(spec)
    free = shutil.disk_usage(folder).free
    if need > DISK_SHARE * free:
        raise DataError(
            f"the cache of split '{split}' would take {need / 1e9:.2f} GB, more than "
            f"{DISK_SHARE:.0%} of the {free / 1e9:.2f} GB free here",
            Location(str(folder)),
            hint=_HINT + " on a larger disk",
        )


def _load(item: tuple[str, str, SampleSpec]) -> dict[str, np.ndarray]:
    """Worker side: one sample's arrays (the source comes from the fork, or is reopened)."""
    root, name, spec = item
    source = _SOURCES.get(root)
    if source is None:  # pragma: no cover - spawned workers (not Linux)
        source = _SOURCES[root] = open_source(Path(root))
    return load_sample(source, name, spec)


def _tmp_name(key: str) -> str:
    """A temporary folder name that says which host and process is building it."""
    host = "".join(c if c.isalnum() else "_" for c in socket.gethostname())[:32]
    return f".tmp-{key[:16]}-{host}-{os.getpid()}-{secrets.token_hex(4)}"


def _build(
    folder: Path,
    source: DataSource,
    split: str,
    names: list[str],
    spec: SampleSpec,
    options: str,
    key: str,
    jobs: int | None,
) -> SampleCache:
    """Build the entry in a temporary folder, then rename it to ``folder/key`` atomically."""
    _remove_dead_temporaries(folder)
    final, tmp = folder / key, folder / _tmp_name(key)
    try:
        if final.exists():  # damaged (open_cache looked), unless a racing builder just won
            found = _valid_entry(final, key, names, spec)
            if found is not None:
                return found
            os.rename(final, tmp)
            shutil.rmtree(tmp)
        tmp.mkdir()
        _fill(tmp, source, names, spec, jobs, f"cache {split}")
        atomic_write_json(tmp / NAMES, names)
        meta = {"key": key, "options": options, "version": VERSION, "count": len(names)}
        atomic_write_json(tmp / META, {**meta, "root": str(source.root), "split": split})
        _publish(tmp, final)
    except OSError as exc:
        raise DataError(
            f"cannot write the data cache ({exc.strerror or exc})",
            Location(str(tmp)),
            hint=_HINT,
        ) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    found = _valid_entry(final, key, names, spec)
    if found is None:
        raise DataError("the data cache just built is incomplete", Location(str(final)))
    _prune(folder, options, key, str(source.root))
    return found


def _fill(
    tmp: Path, source: DataSource, names: list[str], spec: SampleSpec, jobs: int | None, desc: str
) -> None:
    """Write every sample's arrays into memory-mapped ``.npy`` files in ``tmp``."""
    count = len(names)
    arrays = {
        key: open_memmap(tmp / f"{key}.npy", mode="w+", dtype=dtype, shape=(count, *shape))
        for key, (dtype, shape) in _dtypes(spec).items()
    }
    root = str(source.root)
    _SOURCES[root] = source
    items = ((root, name, spec) for name in names)
    workers = check_jobs(jobs)
    chunk = max(1, min(16, count // (4 * workers) or 1))
    results = imap_progress(_load, items, workers, desc=desc, total=count, chunksize=chunk)
    for i, sample in enumerate(results):
        for key in KEYS:
            arrays[key][i] = sample[key]
    for array in arrays.values():
        array.flush()
    del arrays


def _publish(tmp: Path, final: Path) -> None:
    """Rename ``tmp`` to ``final``; a builder that lost the race keeps the winner's entry."""
    try:
        os.rename(tmp, final)
    except OSError:
        if not (final / META).is_file():
            raise


def _remove_dead_temporaries(folder: Path) -> None:
    """Remove the temporary folders of builders on this host that no longer run."""
    host = "".join(c if c.isalnum() else "_" for c in socket.gethostname())[:32]
    for path in folder.glob(".tmp-*"):
        parts = path.name.split("-")
        if len(parts) != 5 or parts[2] != host or not parts[3].isdigit():
            continue
        try:
            os.kill(int(parts[3]), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except OSError:  # alive, another user's
            continue


def _prune(folder: Path, options: str, key: str, root: str) -> None:
    """Remove the other entries of the same options and data folder: their files have changed."""
    for path in folder.iterdir():
        if path.name == key or path.name.startswith(".") or not (path / META).is_file():
            continue
        try:
            meta = read_json(path / META, "cache metadata", 1 << 16)
        except DataError:
            continue
        if isinstance(meta, dict) and (meta.get("options"), meta.get("root")) == (options, root):
            shutil.rmtree(path, ignore_errors=True)
