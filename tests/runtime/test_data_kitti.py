"""KITTI stereo 2012/2015 and depth readers on tiny files written in those formats."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import kitti

# The rectified part of a real KITTI 2015 calib_cam_to_cam.txt (2011_09_26).
CAM_TO_CAM = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_rect_02: 1.242000e+03 3.750000e+02
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 \
1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 \
1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
""".replace("\\\n", "")

# KITTI 2012 calib/000000.txt (P0..P3 of the odometry-style file).
CALIB_2012 = """P0: 7.070912e+02 0.000000e+00 6.018873e+02 0.000000e+00 0.000000e+00 7.070912e+02 \
1.831104e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P1: 7.070912e+02 0.000000e+00 6.018873e+02 -3.798145e+02 0.000000e+00 7.070912e+02 \
1.831104e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P2: 7.070912e+02 0.000000e+00 6.018873e+02 4.688783e+01 0.000000e+00 7.070912e+02 \
1.831104e+02 1.178601e-01 0.000000e+00 0.000000e+00 1.000000e+00 6.203223e-03
P3: 7.070912e+02 0.000000e+00 6.018873e+02 -3.334597e+02 0.000000e+00 7.070912e+02 \
1.831104e+02 1.930130e+00 0.000000e+00 0.000000e+00 1.000000e+00 3.318498e-03
""".replace("\\\n", "")


def _png16(path: Path, values: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.round(values * 256).astype(np.uint16)).save(path)


def _rgb(path: Path, gray: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    shape = (4, 6) if gray else (4, 6, 3)
    Image.fromarray(np.full(shape, 100, dtype=np.uint8)).save(path)


def test_calib_cam_to_cam_gives_focal_and_baseline(tmp_path: Path) -> None:
    path = tmp_path / "000000.txt"
    path.write_text(CAM_TO_CAM)
    calib = kitti.read_stereo_calib(path)
    assert calib.focal == pytest.approx(721.5377)
    assert calib.baseline == pytest.approx((44.85728 + 339.5242) / 721.5377)  # ~0.5327 m
    assert calib.baseline == pytest.approx(0.5327, abs=1e-4)
    assert (calib.cx, calib.cy) == pytest.approx((609.5593, 172.854))


def test_written_calib_reads_back(tmp_path: Path) -> None:
    calib = kitti.StereoCalib(focal=306.7, baseline=0.54, cx=259.1, cy=73.75)
    kitti.write_calib(tmp_path / "c.txt", calib, (160, 528))
    back = kitti.read_stereo_calib(tmp_path / "c.txt")
    assert back.focal == pytest.approx(306.7)
    assert back.baseline == pytest.approx(0.54, rel=1e-6)


def test_calib_errors_name_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.txt"
    path.write_text("P_rect_02: 1 2 3\n")
    with pytest.raises(DataError, match="12 numbers"):
        kitti.read_stereo_calib(path)
    path.write_text("P_rect_02: " + " ".join(["1"] * 12) + "\ngarbage line\n")
    with pytest.raises(DataError) as info:
        kitti.read_stereo_calib(path)
    assert f"{path}:2" in str(info.value)


def test_kitti_2015_layout(tmp_path: Path) -> None:
    root = tmp_path / "data_scene_flow" / "training"
    disp = np.array([[0.0, 10.5, 20.25, 0, 1, 2]] * 4)
    for i in range(2):
        _rgb(root / "image_2" / f"00000{i}_10.png")
        _rgb(root / "image_3" / f"00000{i}_10.png")
        _rgb(root / "image_2" / f"00000{i}_11.png")  # the second frame of scene flow: ignored
        _png16(root / "disp_occ_0" / f"00000{i}_10.png", disp)
        (root / "calib_cam_to_cam").mkdir(exist_ok=True)
        (root / "calib_cam_to_cam" / f"00000{i}.txt").write_text(CAM_TO_CAM)
    _png16(root / "disp_noc_0" / "000000_10.png", disp * 0)
    data = kitti.KittiStereo(tmp_path / "data_scene_flow")
    assert data.version == 2015 and len(data) == 2
    first, second = data.samples
    assert first.left.name == "000000_10.png" and first.right.parent.name == "image_3"
    np.testing.assert_allclose(data.disparity(first), disp)
    assert data.disparity(first, occluded=False).max() == 0
    assert second.disp_noc is None
    with pytest.raises(DataError, match="disp_noc"):
        data.disparity(second, occluded=False)
    assert data.calib(second).focal == pytest.approx(721.5377)


@pytest.mark.parametrize("colored", [True, False])
def test_kitti_2012_layout(tmp_path: Path, colored: bool) -> None:
    left, right = ("colored_0", "colored_1") if colored else ("image_0", "image_1")
    _rgb(tmp_path / left / "000003_10.png", gray=not colored)
    _rgb(tmp_path / right / "000003_10.png", gray=not colored)
    _png16(tmp_path / "disp_occ" / "000003_10.png", np.full((4, 6), 33.0))
    _png16(tmp_path / "disp_noc" / "000003_10.png", np.full((4, 6), 32.0))
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "000003.txt").write_text(CALIB_2012)
    data = kitti.KittiStereo(tmp_path)
    assert data.version == 2012 and len(data) == 1
    sample = data.samples[0]
    assert data.disparity(sample).mean() == 33.0
    assert data.disparity(sample, occluded=False).mean() == 32.0
    calib = data.calib(sample)
    # Gray cameras 0/1 sit 0.537 m apart; colour cameras 2/3 0.532 m.
    expected = (46.88783 + 333.4597) if colored else 379.8145
    assert calib.baseline == pytest.approx(expected / 707.0912)


def test_not_a_kitti_folder(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="not a KITTI stereo 2012 layout"):
        kitti.KittiStereo(tmp_path)


def test_kitti_depth_layout(tmp_path: Path) -> None:
    drive = "2011_09_26_drive_0001_sync"
    gt = tmp_path / "train" / drive / "proj_depth" / "groundtruth" / "image_02"
    depth = np.zeros((4, 6))
    depth[1, 2], depth[3, 5] = 12.5, 79.99609375
    _png16(gt / "0000000005.png", depth)
    _png16(gt / "0000000006.png", depth)
    raw = tmp_path / "raw" / "2011_09_26" / drive / "image_02" / "data"
    _rgb(raw / "0000000005.png")
    data = kitti.KittiDepth(tmp_path / "train", raw_root=tmp_path / "raw")
    assert len(data) == 2
    first, second = data.samples
    assert (first.drive, first.camera, first.frame) == (drive, "image_02", "0000000005")
    assert first.image == raw / "0000000005.png" and second.image is None
    np.testing.assert_allclose(data.depth(0), depth)
    with pytest.raises(DataError, match="proj_depth"):
        kitti.KittiDepth(tmp_path / "raw")
