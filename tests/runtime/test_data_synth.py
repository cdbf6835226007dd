"""The synthetic generator: rig, layout, geometry against hand computations, determinism."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from synth_fixture import COUNT, SEED, SIZE

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import camera, classes, io, kitti, layout, stats, synth


def test_kitti_rig_scaled_to_render_size() -> None:
    rig = camera.Rig.kitti(160, 528)
    assert rig.focal == pytest.approx(721.5377 * 528 / 1242)  # ~306.7 px
    assert rig.baseline == 0.54 and rig.camera_height == 1.65
    assert rig.cx == pytest.approx(609.5593 * 528 / 1242)
    assert rig.cy == pytest.approx(172.854 * 160 / 375)


def test_depth_disparity_conversion_by_hand() -> None:
    # f = 700 px, B = 0.5 m: 35 px -> 10 m, 7 px -> 50 m; 0 stays invalid.
    depth = camera.disparity_to_depth(np.array([35.0, 7.0, 0.0]), 700.0, 0.5)
    np.testing.assert_allclose(depth, [10.0, 50.0, 0.0])
    disp = camera.depth_to_disparity(np.array([10.0, np.inf, 0.0]), 700.0, 0.5)
    np.testing.assert_allclose(disp, [35.0, 0.0, 0.0])


def test_normalisation_is_inverted_exactly_in_range() -> None:
    depth = np.array([0.0, 1.0, 12.34, 79.9, 80.0, 120.0], dtype=np.float32)
    target = camera.normalise_depth(depth)
    np.testing.assert_allclose(target, [0, 1 / 80, 12.34 / 80, 79.9 / 80, 1, 1], rtol=1e-6)
    np.testing.assert_allclose(camera.denormalise_depth(target), np.minimum(depth, 80), rtol=1e-6)


def test_layout_and_manifest(synth_dir: Path) -> None:
    manifest = json.loads((synth_dir / "manifest.json").read_text())
    assert manifest["seed"] == SEED and manifest["size"] == list(SIZE)
    names = [layout.sample_name(i) for i in range(COUNT)]
    for folder in layout.SYNTH_FOLDERS:
        assert sorted(p.stem for p in (synth_dir / folder).glob("*.png")) == names
    split = manifest["split"]
    assert sorted(split["train"] + split["val"] + split["test"]) == names
    assert manifest["version"] == synth.VERSION
    calib = kitti.read_stereo_calib(synth_dir / "calib_cam_to_cam" / "000000.txt")
    lo, hi = manifest["rig_ranges"]["focal"]
    nominal = manifest["calib"]["focal"]
    assert lo == pytest.approx(0.87 * nominal) and hi == pytest.approx(1.13 * nominal)
    assert lo <= calib.focal <= hi
    assert calib.baseline == pytest.approx(0.54, rel=1e-6)
    assert manifest["rig_ranges"]["camera_height_m"] == [1.4, 1.9]


def _rig_of(root: Path, name: str) -> tuple[kitti.StereoCalib, float, float]:
    """Per-sample calibration, camera height (m) and pitch (deg) of a synth sample."""
    path = root / "calib_cam_to_cam" / f"{name.split('_')[0]}.txt"
    pose = kitti.read_rig_pose(path)
    assert pose is not None
    return kitti.read_stereo_calib(path), pose[0], pose[1]


def test_rig_varies_within_the_documented_bounds(synth_dir: Path) -> None:
    """Camera height, pitch and focal are recorded per sample, inside the bounds, and vary."""
    nominal = camera.Rig.kitti(*SIZE)
    heights, pitches, focals = [], [], []
    for i in range(COUNT):
        calib, height, pitch = _rig_of(synth_dir, layout.sample_name(i))
        assert camera.CAMERA_HEIGHT_RANGE[0] <= height <= camera.CAMERA_HEIGHT_RANGE[1]
        assert camera.PITCH_DEG_RANGE[0] <= pitch <= camera.PITCH_DEG_RANGE[1]
        lo, hi = camera.FOCAL_SCALE_RANGE
        assert lo * nominal.focal <= calib.focal <= hi * nominal.focal
        assert (calib.cx, calib.cy) == pytest.approx((nominal.cx, nominal.cy), rel=1e-6)
        heights.append(height), pitches.append(pitch), focals.append(calib.focal)
    for values in (heights, pitches, focals):
        assert len(set(values)) == COUNT  # a fresh draw per sample
    assert np.ptp(heights) > 0.05 and np.ptp(pitches) > 0.3 and np.ptp(focals) > 2.0
    assert camera.CAMERA_HEIGHT_RANGE == (1.4, 1.9)  # the bounds docs/data.md states
    assert camera.PITCH_DEG_RANGE == (-2.5, 2.5) and camera.FOCAL_SCALE_RANGE == (0.87, 1.13)


def test_real_kitti_calibration_has_no_rig_pose(tmp_path: Path) -> None:
    path = tmp_path / "000000.txt"
    path.write_text(kitti.calib_text(700.0, 0.54, 600.0, 170.0, (375, 1242)))
    assert kitti.read_rig_pose(path) is None
    path.write_text(kitti.calib_text(700.0, 0.54, 600.0, 170.0, (375, 1242), 1.7, -1.25))
    assert kitti.read_rig_pose(path) == pytest.approx((1.7, -1.25))
    path.write_text(kitti.calib_text(700.0, 0.54, 600.0, 170.0, (375, 1242), -1.0, 0.0))
    with pytest.raises(DataError, match="camera height must be positive"):
        kitti.read_rig_pose(path)


def test_split_is_70_20_10_and_seeded() -> None:
    split = layout.synth_split(1000, 3)
    assert [len(split[k]) for k in ("train", "val", "test")] == [700, 200, 100]
    assert split == layout.synth_split(1000, 3)
    assert split != layout.synth_split(1000, 4)
    assert not set(split["train"]) & set(split["test"])


def test_exact_depth_and_disparity_agree_with_geometry(synth_dir: Path) -> None:
    for i in range(COUNT):
        name = layout.sample_name(i)
        calib, height, pitch_deg = _rig_of(synth_dir, name)
        depth = io.read_png16(synth_dir / "depth" / f"{name}.png")
        disp = io.read_png16(synth_dir / "disp_occ_0" / f"{name}.png")
        labels = io.read_labels(synth_dir / "semantic" / f"{name}.png")
        sky = labels == classes.SKY
        assert (depth[sky] == 0).all() and (disp[sky] == 0).all() and (depth[~sky] > 0).all()
        # disparity = f·B / z (both quantised to 1/256)
        ok = depth > 1.0
        fb = calib.focal * calib.baseline  # this sample's own focal
        np.testing.assert_allclose(disp[ok], fb / depth[ok], rtol=2e-3, atol=4e-3)
        # Road pixels lie on the ground plane: the pitched ray (b cos p + sin p) reaches the
        # road h below the camera at z-depth h / (b cos p + sin p), b = (v - cy) / f.
        v, u = np.nonzero(labels == classes.ROAD)
        p = np.deg2rad(pitch_deg)
        b = (v - calib.cy) / calib.focal
        expected = height / (b * np.cos(p) + np.sin(p))
        close = expected < 200
        np.testing.assert_allclose(depth[v, u][close], expected[close], rtol=1e-3, atol=2 / 256)


def test_left_and_right_views_are_photometrically_consistent(synth_dir: Path) -> None:
    """Non-occluded pixels reappear in the right view d pixels to the left."""
    name = layout.sample_name(0)
    left = io.read_rgb(synth_dir / "image_2" / f"{name}.png").astype(np.float32)
    right = io.read_rgb(synth_dir / "image_3" / f"{name}.png").astype(np.float32)
    noc = io.read_png16(synth_dir / "disp_noc_0" / f"{name}.png")
    occ = io.read_png16(synth_dir / "disp_occ_0" / f"{name}.png")
    assert ((noc > 0) <= (occ > 0)).all() and (noc > 0).sum() < (occ > 0).sum()
    v, u = np.nonzero(noc > 0)
    ur = np.rint(u - noc[v, u]).astype(int)
    diff = np.abs(left[v, u] - right[v, ur]).mean(axis=1)
    shuffled = np.abs(left[v, u] - right[v, np.roll(ur, 97)]).mean(axis=1)
    assert np.median(diff) < 8.0 < np.median(shuffled)


def test_scene_has_the_road_classes(synth_dir: Path) -> None:
    seen: set[int] = set()
    for i in range(COUNT):
        labels = io.read_labels(synth_dir / "semantic" / f"{layout.sample_name(i)}.png")
        seen |= set(np.unique(labels).tolist())
    wanted = {classes.SKY, classes.BUILDING, classes.ROAD, classes.PAVEMENT, classes.CAR}
    assert wanted <= seen and seen <= set(classes.CLASSES)


def test_same_seed_same_bytes_and_resume(synth_dir: Path, tmp_path: Path) -> None:
    other = tmp_path / "again"
    # Interrupt: only samples 1 and 3 exist, one of them with a file missing and a stale temp.
    assert synth.generate(other, COUNT, SEED, SIZE) == COUNT
    (other / "image_3" / "000001_10.png").unlink()
    (other / "depth" / ".000001_10.png.tmp123").write_bytes(b"half a png")
    assert synth.generate(other, COUNT, SEED, SIZE, jobs=2) == 1
    assert not list(other.rglob(".*.tmp*"))  # the stale temporary is gone
    for path in sorted(synth_dir.rglob("*.png")) + [synth_dir / "manifest.json"]:
        if path.parent.name in ("disp_raw", "disp_post", "lidar"):
            continue
        twin = other / path.relative_to(synth_dir)
        assert twin.read_bytes() == path.read_bytes(), path


def test_render_is_deterministic_and_the_look_varies() -> None:
    """Same (seed, index): same bytes. Across samples the brightness, its spread, the colour
    balance and the sign of the depth-brightness correlation all vary."""
    rig = camera.Rig.kitti(*SIZE)
    a = synth.render_sample(3, 11, rig)
    b = synth.render_sample(3, 11, rig)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    means, spreads, balance, corr = [], [], [], []
    for i in range(12):
        sample = synth.render_sample(i, 11, rig)
        gray = sample["image_2"].astype(np.float32) @ np.array([0.299, 0.587, 0.114])
        depth = sample["depth"].astype(np.float32) / 256.0
        means.append(gray.mean()), spreads.append(gray.std())
        balance.append(sample["image_2"][..., 2].mean() / max(sample["image_2"][..., 0].mean(), 1))
        corr.append(stats.depth_brightness_correlation(np.minimum(depth, 80), gray, depth > 0)[0])
    assert np.ptp(means) > 30 and np.ptp(spreads) > 10 and np.ptp(balance) > 0.3
    assert min(corr) < 0 < max(corr)


def test_old_version_folder_is_not_resumed(synth_copy: Path) -> None:
    path = synth_copy / "manifest.json"
    old = json.loads(path.read_text())
    old["version"] = 1
    path.write_text(json.dumps(old))
    with pytest.raises(DataError, match="different data set \\(version 1"):
        synth.generate(synth_copy, COUNT, SEED, SIZE)


def test_other_seed_differs_and_mismatch_is_refused(synth_dir: Path, tmp_path: Path) -> None:
    a = synth.render_sample(0, 1, camera.Rig.kitti(*SIZE))
    b = synth.render_sample(0, 2, camera.Rig.kitti(*SIZE))
    assert not np.array_equal(a["image_2"], b["image_2"])
    with pytest.raises(DataError, match="different data set"):
        synth.generate(synth_dir, COUNT, SEED + 1, SIZE)


def test_killed_synth_resumes_to_identical_files(synth_dir: Path, tmp_path: Path) -> None:
    """SIGKILL a synth run mid-way, re-run it: every file matches an uninterrupted run."""
    out = tmp_path / "killed"
    code = (
        "from spdnn_compiler.runtime.data.synth import generate; "
        f"generate({str(out)!r}, {COUNT}, {SEED}, {SIZE!r}, jobs=1)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "image_2").glob("*.png"))) >= 1:
            break
        time.sleep(0.005)
    proc.kill()
    proc.wait()
    synth.generate(out, COUNT, SEED, SIZE)
    for path in sorted(synth_dir.rglob("*")):
        made_by_targets = path.parent.name in ("disp_raw", "disp_post", "lidar")
        if path.is_file() and not made_by_targets and path.name != "targets.json":
            assert (out / path.relative_to(synth_dir)).read_bytes() == path.read_bytes(), path
    assert not list(out.rglob(".*.tmp*"))
