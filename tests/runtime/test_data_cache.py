"""The split cache: cached items equal uncached ones, changes rebuild it, racing builders agree."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import cache, kitti
from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.data.io import read_png16, write_png16
from spdnn_compiler.runtime.data.samples import KEYS

OPTIONS = [
    {"inputs": "gray+seg", "target": "post", "truth": "exact", "augment": "photometric"},
    {"inputs": "gray", "target": "raw", "truth": "lidar", "augment": "expand"},
    {"inputs": "gray", "target": "exact", "truth": "exact", "size": (64, 212), "augment": "none"},
]


def _entries(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if not p.name.startswith("."))


def _assert_same_items(a: DepthDataset, b: DepthDataset) -> None:
    assert len(a) == len(b) > 0
    for index in range(len(a)):
        x, y = a[index], b[index]
        assert x["name"] == y["name"] and x["flip"] == y["flip"]
        for key in KEYS:
            assert x[key].dtype == y[key].dtype and torch.equal(x[key], y[key]), (index, key)


@pytest.mark.parametrize("options", OPTIONS)
def test_cached_items_equal_uncached(
    synth_dir: Path, tmp_path: Path, options: dict[str, Any]
) -> None:
    plain = DepthDataset(synth_dir, "train", seed=4, **options)
    cached = DepthDataset(synth_dir, "train", seed=4, cache=True, cache_dir=tmp_path, **options)
    assert cached.cache is not None and cached.cache.path.parent == tmp_path
    for epoch in (0, 3):
        plain.set_epoch(epoch)
        cached.set_epoch(epoch)
        _assert_same_items(plain, cached)
    # the batch fast path gives the items, collated
    indices = list(range(len(cached)))[::-1]
    batch = cached.batch(indices, epoch=3)
    for row, index in enumerate(indices):
        item = cached[index]
        assert batch["name"][row] == item["name"]
        assert tuple(batch["flip"][row].tolist()) == item["flip"]
        for key in KEYS:
            torch.testing.assert_close(batch[key][row], item[key], atol=1e-6, rtol=0)
    assert torch.equal(plain.batch(indices)["target"], batch["target"])


def test_arrays_are_read_only_memory_maps(synth_dir: Path, tmp_path: Path) -> None:
    data = DepthDataset(synth_dir, "val", inputs="gray+seg", cache=True, cache_dir=tmp_path)
    arrays = data.arrays()
    n = len(data.cache_names)
    assert n == len(data)
    assert arrays["input"].shape == (n, 2, 80, 264) and arrays["input"].dtype == np.float32
    assert arrays["valid"].shape == (n, 1, 80, 264) and arrays["valid"].dtype == np.bool_
    assert all(isinstance(a, np.memmap) and not a.flags.writeable for a in arrays.values())
    first = data[0]
    assert data.cache_names[0] == first["name"]
    assert np.array_equal(arrays["depth"][0], first["depth"].numpy())
    with pytest.raises(RuntimeError, match="cache=True"):
        DepthDataset(synth_dir, "val").arrays()


def test_default_place_reuse_and_rebuild_on_change(
    synth_copy: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    builds: list[int] = []
    fill = cache._fill

    def counted(*args: Any) -> None:
        builds.append(1)
        fill(*args)

    monkeypatch.setattr(cache, "_fill", counted)
    first = DepthDataset(synth_copy, "train", cache=True, jobs=1)
    assert first.cache is not None and first.cache.path.parent == synth_copy / ".cache"
    again = DepthDataset(synth_copy, "train", cache=True, jobs=1)
    assert again.cache is not None and again.cache.path == first.cache.path and len(builds) == 1
    # another option: another entry, the first one kept
    raw = DepthDataset(synth_copy, "train", target="raw", cache=True, jobs=1)
    assert raw.cache is not None and raw.cache.path != first.cache.path
    # a new mtime alone gives a new key; the stale entry of the same options is removed
    name = first.names[0]
    image = synth_copy / "image_2" / f"{name}.png"
    stat = image.stat()
    os.utime(image, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    touched = DepthDataset(synth_copy, "train", cache=True, jobs=1)
    assert touched.cache is not None and touched.cache.path != first.cache.path
    assert not first.cache.path.exists() and raw.cache.path.exists() and len(builds) == 3
    # rewritten content: the cache follows the files
    post = synth_copy / "disp_post" / f"{name}.png"
    write_png16(post, read_png16(post) * 0.5)
    rewritten = DepthDataset(synth_copy, "train", cache=True, jobs=1)
    plain = DepthDataset(synth_copy, "train")
    _assert_same_items(rewritten, plain)
    assert not torch.equal(rewritten[0]["target"], touched[0]["target"])
    assert len(_entries(synth_copy / ".cache")) == 2  # post (current) and raw


def test_damaged_entry_and_dead_temporaries(synth_copy: Path) -> None:
    folder = synth_copy / ".cache"
    first = DepthDataset(synth_copy, "val", cache=True, jobs=1)
    assert first.cache is not None
    path = first.cache.path
    (path / "target.npy").write_bytes(b"\x93NUMPY garbage")
    host = cache._tmp_name("0" * 16).split("-")[2]
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    stale = folder / f".tmp-{'0' * 16}-{host}-{dead}-abcd"
    alive = folder / f".tmp-{'1' * 16}-{host}-{os.getpid()}-abcd"
    for tmp in (stale, alive):
        tmp.mkdir()
        (tmp / "input.npy").write_bytes(b"partial")
    again = DepthDataset(synth_copy, "val", cache=True, jobs=1)
    assert again.cache is not None and again.cache.path == path
    _assert_same_items(again, DepthDataset(synth_copy, "val"))
    assert not stale.exists() and alive.exists()  # a live builder's folder is left alone


def test_unwritable_data_folder_uses_the_user_cache(
    synth_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    writable = cache._writable
    monkeypatch.setattr(cache, "_writable", lambda f: cache.FOLDER not in f.parts and writable(f))
    data = DepthDataset(synth_dir, "val", cache=True, jobs=1)
    assert data.cache is not None
    assert data.cache.path.is_relative_to(tmp_path / "xdg" / "spdnnc")
    assert not (synth_dir / ".cache").exists()


def test_a_cache_too_large_for_the_disk_is_refused(
    synth_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cache, "DISK_SHARE", 1e-12)
    with pytest.raises(DataError, match="would take") as info:
        DepthDataset(synth_dir, "train", cache=True, cache_dir=tmp_path)
    assert "--no-cache" in (info.value.hint or "")
    assert list(tmp_path.iterdir()) == []


def test_a_full_data_disk_falls_back_to_the_user_cache(
    synth_copy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    usage = shutil.disk_usage

    def fake(path: Any) -> Any:  # no room beside the data; plenty in the user cache
        real = usage(path)
        return real._replace(free=0) if cache.FOLDER in Path(path).parts else real

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(shutil, "disk_usage", fake)
    data = DepthDataset(synth_copy, "val", cache=True, jobs=1)
    assert data.cache is not None and data.cache.path.is_relative_to(tmp_path / "xdg")
    assert not any((synth_copy / ".cache").iterdir())  # made, but left empty


def test_kitti_layout(synth_dir: Path, tmp_path: Path) -> None:
    """A KITTI folder (sparse GT, per-frame calibration, no manifest): cached == uncached."""
    root = tmp_path / "training"
    calib = kitti.StereoCalib(700.0, 0.54, 100.0, 30.0)
    rng = np.random.default_rng(1)
    for path in sorted((synth_dir / "image_2").glob("*_10.png")):
        for folder in ("image_2", "image_3"):
            (root / folder).mkdir(parents=True, exist_ok=True)
            (root / folder / path.name).write_bytes((synth_dir / folder / path.name).read_bytes())
        for folder in ("disp_occ_0", "disp_noc_0"):
            disp = read_png16(synth_dir / folder / path.name)
            write_png16(root / folder / path.name, np.where(rng.random(disp.shape) < 0.3, disp, 0))
        frame = path.stem.split("_")[0]
        kitti.write_calib(root / "calib_cam_to_cam" / f"{frame}.txt", calib, (64, 212))
    options: dict[str, Any] = {"target": "exact", "truth": "lidar", "augment": "random"}
    plain = DepthDataset(root, "train", **options)
    cached = DepthDataset(root, "train", cache=True, jobs=1, **options)
    assert cached.cache is not None and cached.cache.path.parent == root / ".cache"
    _assert_same_items(plain, cached)
    assert not bool(cached[0]["valid"].all()) and bool(cached[0]["valid"].any())  # sparse


_RACER = """
    import os, sys, time
    from pathlib import Path
    import numpy as np
    from spdnn_compiler.runtime.data import cache, kitti
    from spdnn_compiler.runtime.data.samples import SampleSpec
    from spdnn_compiler.runtime.data.sources import open_source

    root, flags, out, jobs = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], int(sys.argv[4])
    publish = cache._publish

    def wait_for_the_other(tmp, final):  # both temporaries are complete before either renames
        (flags / str(os.getpid())).touch()
        deadline = time.monotonic() + 60
        while len(list(flags.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        publish(tmp, final)

    cache._publish = wait_for_the_other
    source = open_source(root)
    entry = cache.open_cache(source, "train", source.names("train"), SampleSpec(), jobs=jobs)
    np.save(out, entry.arrays["input"])
    print(entry.path)
"""


def test_two_builders_at_once_both_succeed(synth_copy: Path, tmp_path: Path) -> None:
    flags = tmp_path / "flags"
    flags.mkdir()
    code = textwrap.dedent(_RACER)
    racers = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                code,
                str(synth_copy),
                str(flags),
                str(tmp_path / f"{i}.npy"),
                str(jobs),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i, jobs in enumerate((1, 2))  # the serial and the pooled build
    ]
    results = [r.communicate(timeout=120) for r in racers]
    assert all(r.returncode == 0 for r in racers), [err for _, err in results]
    paths = {out.strip() for out, _ in results}
    assert len(paths) == 1 and len(list(flags.iterdir())) == 2
    a, b = (np.load(tmp_path / f"{i}.npy") for i in range(2))
    assert np.array_equal(a, b)
    folder = synth_copy / ".cache"
    assert [p.name for p in folder.iterdir()] == [Path(paths.pop()).name]  # no temporaries left
    entry = _entries(folder)[0]
    assert json.loads((entry / "meta.json").read_text())["count"] == len(a)
    plain = DepthDataset(synth_copy, "train")
    assert np.array_equal(a, np.stack([plain[i]["input"].numpy() for i in range(len(plain))]))
