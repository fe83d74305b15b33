"""Camera intrinsics from the files cameras and tools write, fitted to the frames or refused."""

import json
import shutil
import warnings

import cv2
import numpy as np
import pytest

from rlseg_core import FrameError, Intrinsics, Segmenter
from rlseg_core.io.camera import (
    Calibration,
    calibration_from_matrix,
    fitted_intrinsics,
    read_calibration,
)
from rlseg_core.io.dataset import open_dataset

# NYUv2's colour camera at its native 640x480 (the dataset's published calibration)
FX, FY, CX, CY = 518.857901, 519.469611, 325.582449, 253.736166
HALF = Intrinsics(FX / 2, FY / 2, CX / 2, CY / 2)


def _values(k: Intrinsics) -> tuple:
    return k.fx, k.fy, k.cx, k.cy


def _open3d(path):
    """Open3D's PinholeCameraIntrinsic JSON: the matrix column by column."""
    matrix = [FX, 0, 0, 0, FY, 0, CX, CY, 1]
    path.write_text(json.dumps({"width": 640, "height": 480, "intrinsic_matrix": matrix}))
    return path


def _ros_camera_info(path):
    """`rostopic echo -n 1 /camera/color/camera_info` output (ROS 1 names)."""
    path.write_text(
        "header:\n  seq: 4\n  frame_id: camera_color_optical_frame\nheight: 480\nwidth: 640\n"
        "distortion_model: plumb_bob\nD: [0.0, 0.0, 0.0, 0.0, 0.0]\n"
        f"K: [{FX}, 0.0, {CX}, 0.0, {FY}, {CY}, 0.0, 0.0, 1.0]\n"
        "R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n"
    )
    return path


def _ros_calibration(path):
    """A camera_calibration / camera_info_manager file."""
    path.write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: kinect\ncamera_matrix:\n  rows: 3\n"
        f"  cols: 3\n  data: [{FX}, 0, {CX}, 0, {FY}, {CY}, 0, 0, 1]\n"
        "distortion_model: plumb_bob\n"
    )
    return path


def _rlseg(path):
    path.write_text(
        json.dumps({"fx": FX, "fy": FY, "cx": CX, "cy": CY, "width": 640, "height": 480})
    )
    return path


@pytest.mark.parametrize(
    ("name", "write"),
    [
        ("k.json", _rlseg),
        ("open3d.json", _open3d),
        ("camera_info.yaml", _ros_camera_info),
        ("calibration.yml", _ros_calibration),
    ],
)
def test_each_format_reads_the_camera_and_is_scaled_to_the_frame(tmp_path, name, write):
    calibration = read_calibration(write(tmp_path / name))
    assert calibration.size == (640, 480)
    assert calibration.for_frame(640, 480) == Intrinsics(FX, FY, CX, CY)
    k = calibration.for_frame(320, 240)
    assert (k.fx, k.fy, k.cx, k.cy) == pytest.approx((FX / 2, FY / 2, CX / 2, CY / 2))


def test_a_frame_of_another_aspect_ratio_is_refused_with_the_fix(tmp_path):
    calibration = read_calibration(_ros_camera_info(tmp_path / "camera_info.yaml"))
    with pytest.raises(FrameError, match=r"for a 640x480 image but the frame is 640x360"):
        calibration.for_frame(640, 360)


def test_a_principal_point_outside_the_frame_is_refused():
    # 640x480 intrinsics given without their size for a 320x240 frame
    with pytest.raises(FrameError, match=r"principal point \(325.582, 253.736\) lies outside"):
        fitted_intrinsics({"fx": FX, "fy": FY, "cx": CX, "cy": CY}, 320, 240)


def test_a_camera_matrix_is_read_as_numpy_gives_it():
    k = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1]])
    assert fitted_intrinsics(k, 640, 480) == Intrinsics(FX, FY, CX, CY)
    half = calibration_from_matrix(k, 640, 480).for_frame(320, 240)
    assert (half.fx, half.fy, half.cx, half.cy) == pytest.approx(_values(HALF))
    for bad, message in [
        (np.eye(2), "is 3x3, got shape"),
        (np.array([[FX, 0, CX], [0, FY, CY], [0, 1, 1]]), "last row 0, 0, 1"),
        (np.full((3, 3), np.nan), "finite numbers only"),
    ]:
        with pytest.raises(FrameError, match=message):
            fitted_intrinsics(bad, 640, 480)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("width: 640\nheight: 480\nK: &k [1, 2]\nD: *k\n", "YAML alias"),
        ("width: 640\nheight: 480\nK: [1, 2, 3]\n", "listing 9 numbers"),
        (f"K: [{FX}, 0, {CX}, 0, {FY}, {CY}, 0, 0, 1]\n", "gives width and height"),
        ("width: 640\nheight: -4\nK: [1, 0, 1, 0, 1, 1, 0, 0, 1]\n", "field 'height' must be"),
        ("- just\n- a list\n", "holds a mapping"),
    ],
)
def test_bad_camera_info_files_name_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "camera_info.yaml"
    path.write_text(text)
    with pytest.raises(FrameError, match=message):
        read_calibration(path)


def test_no_intrinsics_warns_only_for_frames_that_are_not_4_by_3():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fitted_intrinsics(None, 320, 240)
    with pytest.warns(RuntimeWarning, match="640x360 frame, which is not NYUv2's 4:3"):
        fitted_intrinsics(None, 640, 360)


def test_the_api_and_the_cli_take_any_format_for_the_same_map(tmp_path, sample_path, scene_models):
    from PIL import Image

    from rlseg_core.cli import main

    frame_files = (sample_path / "rgb" / "0060.jpg", sample_path / "depth" / "0060.png")
    seg = Segmenter.load(scene_models, labels="wall,floor,sofa")
    rgb = cv2.cvtColor(cv2.imread(str(frame_files[0])), cv2.COLOR_BGR2RGB)
    depth = cv2.imread(str(frame_files[1]), cv2.IMREAD_UNCHANGED)
    plain = seg.segment(rgb, depth, HALF).label
    info = _ros_camera_info(tmp_path / "camera_info.yaml")
    assert np.array_equal(seg.segment(rgb, depth, read_calibration(info)).label, plain)
    k = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1]]) / 2
    k[2, 2] = 1
    assert np.array_equal(seg.segment(rgb, depth, k).label, plain)
    out = tmp_path / "map.png"
    argv = ["segment", "--rgb", str(frame_files[0]), "--depth", str(frame_files[1])]
    argv += ["--models", str(scene_models), "--labels", "wall,floor,sofa"]
    assert main([*argv, "--intrinsics", str(info), "-o", str(out)]) == 0
    assert np.array_equal(np.asarray(Image.open(out)), plain)


def test_a_camera_folder_reads_a_ros_camera_info(tmp_path, sample_path, registry):
    root = tmp_path / "camera"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    shutil.copy(sample_path / "rgb" / "0060.jpg", root / "rgb" / "f.jpg")
    shutil.copy(sample_path / "depth" / "0060.png", root / "depth" / "f.png")
    _ros_camera_info(root / "camera_info.yaml")
    frame = open_dataset(root, registry.host)[0]
    assert _values(frame.intrinsics) == pytest.approx(_values(HALF))
    assert isinstance(read_calibration(root / "camera_info.yaml"), Calibration)
