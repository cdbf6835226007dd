"""``spdnnc data lidar``: Velodyne scans to the KITTI depth benchmark's sparse 16-bit maps.

References: a per-point loop written from monodepth2's ``generate_depth_map`` (without its
``- 1``), hand-placed points on known pixels, and the exact rendered depth of ``data synth``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import velodyne as V
from spdnn_compiler.runtime.data.cli import data_group
from spdnn_compiler.runtime.data.lidar import find_frames, frame_depth
from spdnn_compiler.runtime.data.targets import lidar_scan

# KITTI raw 2011_09_26's calibration (rounded): camera 2 rectified, R_rect_00, velo -> cam.
P_RECT_02 = np.array([[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791],
                      [0, 0, 1, 0.002745884]])  # fmt: skip
R_RECT_00 = np.array([[0.9999239, 0.00983776, -0.007445048], [-0.009869795, 0.9999421,
                      -0.004278459], [0.007402527, 0.004351614, 0.9999631]])  # fmt: skip
VELO_R = np.array([[7.533745e-03, -9.999714e-01, -6.166020e-04], [1.480249e-02, 7.280733e-04,
                   -9.998902e-01], [9.998621e-01, 7.523790e-03, 1.480755e-02]])  # fmt: skip
VELO_T = np.array([-4.069766e-03, -7.631618e-02, -2.717806e-01])
SIZE = (375, 1242)


def _numbers(values: np.ndarray) -> str:
    return " ".join(f"{v:.9e}" for v in np.ravel(values))


def _write_raw_calib(date: Path, s_rect: str = "1.242000e+03 3.750000e+02") -> None:
    date.mkdir(parents=True, exist_ok=True)
    (date / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        f"S_rect_02: {s_rect}\nR_rect_00: {_numbers(R_RECT_00)}\n"
        f"P_rect_02: {_numbers(P_RECT_02)}\n"
    )
    (date / "calib_velo_to_cam.txt").write_text(
        f"calib_time: 15-Mar-2012 11:37:16\nR: {_numbers(VELO_R)}\nT: {_numbers(VELO_T)}\n"
        "delta_f: 0 0\ndelta_c: 0 0\n"
    )


def _velo_of_pixels(pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Velodyne points (N,4) that project onto (u, v) at projected depth ``depth``."""
    rect = np.eye(4)
    rect[:3, :3] = R_RECT_00
    velo_to_cam = np.vstack([np.hstack([VELO_R, VELO_T[:, None]]), [0, 0, 0, 1]])
    m = np.vstack([P_RECT_02 @ rect @ velo_to_cam, [0, 0, 0, 1]])
    image = np.stack([pixels[:, 0] * depth, pixels[:, 1] * depth, depth, np.ones_like(depth)])
    velo = np.linalg.solve(m, image).T
    return np.hstack([velo[:, :3], np.full((len(depth), 1), 0.5)]).astype(np.float32)


def _reference(points: np.ndarray, matrix: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """One point at a time, as monodepth2's generate_depth_map reads (its ``- 1`` left out)."""
    out = np.zeros(size, np.float64)
    for x, y, z, _ in points.astype(np.float64):
        u, v, w = matrix @ np.array([x, y, z, 1.0])
        if not w > 0:
            continue
        col, row = round(u / w), round(v / w)
        if 0 <= col < size[1] and 0 <= row < size[0] and (out[row, col] == 0 or w < out[row, col]):
            out[row, col] = w
    return out


def test_project_matches_a_point_by_point_reference() -> None:
    rng = np.random.default_rng(0)
    # A 360-degree cloud: points behind the camera, off the image and many on one pixel.
    xy, z = rng.uniform(-60, 60, (4000, 2)), rng.uniform(-3, 1, (4000, 1))
    points = np.hstack([xy, z, rng.uniform(0, 1, (4000, 1))]).astype(np.float32)
    points = np.vstack([points, points[:500] * np.float32(1.2)])
    matrix = V.VeloCalib(P_RECT_02, R_RECT_00, np.hstack([VELO_R, VELO_T[:, None]]), None).matrix()
    got = V.project(points, matrix, SIZE)
    want = _reference(points, matrix, SIZE)
    assert (got > 0).sum() == (want > 0).sum() > 100
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert np.array_equal(V.project(points[::-1], matrix, SIZE), got)  # order does not matter


def test_hand_placed_points_nearest_wins_and_behind_dropped() -> None:
    pixels = np.array([[100.0, 200.0], [100.0, 200.0], [5.2, 7.8], [1241.0, 374.0]])
    depth = np.array([20.0, 10.0, 3.5, 79.0])
    points = _velo_of_pixels(pixels, depth)
    behind = _velo_of_pixels(np.array([[300.0, 100.0]]), np.array([-5.0]))
    outside = _velo_of_pixels(np.array([[1242.4, 100.0], [-0.6, 50.0]]), np.array([9.0, 9.0]))
    nan = np.array([[np.nan, 0, 0, 1]], np.float32)
    scan = np.vstack([points, behind, outside, nan])
    matrix = V.VeloCalib(P_RECT_02, R_RECT_00, np.hstack([VELO_R, VELO_T[:, None]]), None).matrix()
    got = V.project(scan, matrix, SIZE)
    assert np.count_nonzero(got) == 3
    assert got[200, 100] == pytest.approx(10.0, abs=1e-4)  # the nearer of the two
    assert got[8, 5] == pytest.approx(3.5, abs=1e-4)
    assert got[374, 1241] == pytest.approx(79.0, abs=1e-3)


def _raw_folder(root: Path, with_image: bool) -> Path:
    date = root / "2011_09_26"
    _write_raw_calib(date)
    drive = date / "2011_09_26_drive_0002_sync"
    (drive / "velodyne_points" / "data").mkdir(parents=True)
    pixels = np.array([[600.0, 300.0], [10.0, 370.0]])
    scan = _velo_of_pixels(pixels, np.array([7.25, 40.0]))
    (drive / "velodyne_points" / "data" / "0000000069.bin").write_bytes(scan.tobytes())
    (drive / "loop").symlink_to("..")  # a symlink loop: each real folder is walked once
    if with_image:
        (drive / "image_02" / "data").mkdir(parents=True)
        cv2.imwrite(
            str(drive / "image_02" / "data" / "0000000069.png"), np.zeros((375, 1242, 3), np.uint8)
        )
    return root


@pytest.mark.parametrize("with_image", [True, False])
def test_raw_layout_cli(tmp_path: Path, with_image: bool) -> None:
    root = _raw_folder(tmp_path / "raw", with_image)
    result = CliRunner().invoke(
        data_group, ["lidar", str(root), "-o", str(tmp_path / "gt"), "--jobs", "1"]
    )
    assert result.exit_code == 0, result.output
    out = tmp_path / "gt/2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png"
    raw = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.shape == SIZE  # S_rect_02 or the image's size
    assert np.count_nonzero(raw) == 2
    assert raw[300, 600] == round(7.25 * 256) and raw[370, 10] == 40 * 256
    assert "1 depth maps written" in result.output


def test_synth_scans_give_the_rendered_depth(tmp_path: Path) -> None:
    runner = CliRunner()
    ds, gt = tmp_path / "ds", tmp_path / "gt"
    args = ["synth", "--out", str(ds), "--count", "2", "--size", "64x212", "--velodyne"]
    assert runner.invoke(data_group, [*args, "--jobs", "1"]).exit_code == 0
    result = runner.invoke(data_group, ["lidar", str(ds), "-o", str(gt), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    for name in ("000000_10", "000001_10"):
        got = cv2.imread(str(gt / "image_2" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        truth = cv2.imread(str(ds / "depth" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        hit = got > 0
        # Every projected point lands on a pixel of its own rendered depth (1/256 m steps) ...
        assert np.mean(np.abs(got[hit].astype(int) - truth[hit].astype(int)) <= 1) > 0.995
        # ... and the scan covers about as many pixels as the 64 lines of data targets' lidar/.
        calib = (ds / "calib" / f"{name}.txt").read_text().split("\n")[0].split()[1:]
        f, cx, cy = float(calib[0]), float(calib[2]), float(calib[6])
        lines = lidar_scan(truth / 256.0, f, cx, cy)
        assert 0.8 < hit.sum() / np.count_nonzero(lines) < 1.25


def test_synth_without_velodyne_writes_no_scan(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    args = ["synth", "--out", str(ds), "--count", "1", "--size", "32x64", "--jobs", "1"]
    assert CliRunner().invoke(data_group, args).exit_code == 0
    assert not (ds / "velodyne").exists()
    assert "velodyne" not in (ds / "manifest.json").read_text()


def _object_folder(root: Path, calib: str) -> Path:
    top = root / "training"
    for folder in ("velodyne", "calib", "image_2"):
        (top / folder).mkdir(parents=True)
    (top / "velodyne" / "000007.bin").write_bytes(np.zeros((3, 4), np.float32).tobytes())
    (top / "calib" / "000007.txt").write_text(calib)
    cv2.imwrite(str(top / "image_2" / "000007.png"), np.zeros((20, 30), np.uint8))
    return root


GOOD_OBJECT_CALIB = (
    "P2: 100 0 15 0 0 100 10 0 0 0 1 0\nR0_rect: 1 0 0 0 1 0 0 0 1\n"
    "Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\n"
)


def test_object_layout_size_from_the_image(tmp_path: Path) -> None:
    root = _object_folder(tmp_path / "obj", GOOD_OBJECT_CALIB)
    (frame,) = find_frames(root)
    assert frame.key == "training/image_2/000007"
    points = np.array([[10.0, 0.0, 0.0, 1.0], [10.0, 0.05, 0.0, 1.0], [-10.0, 0, 0, 1]])
    (root / "training/velodyne/000007.bin").write_bytes(points.astype(np.float32).tobytes())
    depth = frame_depth(frame)
    assert depth.shape == (20, 30)
    # x forward 10 m, on the axis: pixel (cx, cy); 0.05 m left: u = 15 - 100·0.05/10 = 14.5 -> 14
    assert depth[10, 15] == pytest.approx(10.0) and depth[10, 14] == pytest.approx(10.0)
    assert np.count_nonzero(depth) == 2  # the point behind is dropped


@pytest.mark.parametrize(
    ("calib", "line", "message"),
    [
        (GOOD_OBJECT_CALIB.replace("R0_rect: 1 0 0 0 1 0 0 0 1", "R0_rect: 1 0 0"), 2, "9 numbers"),
        (GOOD_OBJECT_CALIB.replace("P2: 100", "P2: nan"), 1, "finite"),
        (GOOD_OBJECT_CALIB.replace("Tr_velo_to_cam: 0", "Tr_velo_to_cam: zero"), 3, "12 numbers"),
        (GOOD_OBJECT_CALIB + "garbage\n", 4, "not a KITTI calibration line"),
    ],
)
def test_hostile_calibration_names_file_and_line(
    tmp_path: Path, calib: str, line: int, message: str
) -> None:
    root = _object_folder(tmp_path / "obj", calib)
    result = CliRunner().invoke(
        data_group, ["lidar", str(root), "-o", str(tmp_path / "gt"), "--jobs", "1"]
    )
    assert result.exit_code == 2
    assert f"000007.txt:{line}: " in result.output and message in result.output
    assert "Traceback" not in result.output


def test_hostile_scans_and_outputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = _object_folder(tmp_path / "obj", GOOD_OBJECT_CALIB)
    scan = root / "training/velodyne/000007.bin"
    scan.write_bytes(b"\0" * 17)
    with pytest.raises(DataError, match="not a whole number"):
        frame_depth(find_frames(root)[0])
    monkeypatch.setattr(V, "MAX_SCAN_BYTES", 32)
    scan.write_bytes(b"\0" * 48)
    with pytest.raises(DataError, match="more than the 32 allowed"):
        frame_depth(find_frames(root)[0])
    result = CliRunner().invoke(data_group, ["lidar", str(root), "-o", str(root / "gt")])
    assert result.exit_code == 2 and "inside one of the command's inputs" in result.output
    result = CliRunner().invoke(data_group, ["lidar", str(tmp_path), "-o", str(tmp_path / "x")])
    assert result.exit_code == 2 and "no Velodyne scan" in result.output


def test_resized_image_against_s_rect_is_refused(tmp_path: Path) -> None:
    root = _raw_folder(tmp_path / "raw", with_image=False)
    image = root / "2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png"
    image.parent.mkdir(parents=True)
    cv2.imwrite(str(image), np.zeros((188, 621), np.uint8))
    with pytest.raises(DataError, match="S_rect_02 says 1242x375"):
        frame_depth(find_frames(root)[0])


@pytest.mark.parametrize("s_rect", ["-1242 -375", "1242.5 375", "1e9 1e9", "1242"])
def test_hostile_s_rect_names_its_line(tmp_path: Path, s_rect: str) -> None:
    root = _raw_folder(tmp_path / "raw", with_image=False)
    _write_raw_calib(root / "2011_09_26", s_rect)
    with pytest.raises(DataError, match="S_rect_02 must be") as error:
        frame_depth(find_frames(root)[0])
    assert error.value.location is not None and error.value.location.line == 3
