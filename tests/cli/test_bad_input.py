"""Bad input of every kind ends in one clear line naming what is wrong, and writes nothing."""

import json
import os
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from helpers import copy_sample, frame_args

from rlseg_core.cli import main
from rlseg_core.errors import FrameError
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.frame import read_depth, read_rgb
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.cache import FeatureCache


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_truncated_jpeg_is_refused_as_rgb_and_in_a_dataset(tmp_path, sample_path, registry):
    root = copy_sample(sample_path, tmp_path)
    _truncate(root / "rgb" / "0060.jpg")
    with pytest.raises(FrameError, match=r"0060\.jpg: truncated JPEG"):
        read_rgb(root / "rgb" / "0060.jpg")
    cache = FeatureCache(tmp_path / "cache", make_extractor(registry))
    with pytest.raises(FrameError, match=r"0060\.jpg: truncated JPEG"):
        cache.fill(open_dataset(root, registry.host), progress=False)
    # frame 0003, read before the bad one, is cached whole
    good = open_dataset(root, registry.host)[0]
    assert [p.stem for p in cache.folder.glob("*.npz")] == [good.content_hash]


def test_an_empty_file_or_a_depth_image_given_as_colour_is_refused(tmp_path, sample_path):
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(FrameError, match=r"empty\.png: rgb file is empty"):
        read_rgb(empty)
    with pytest.raises(FrameError, match=r"empty\.png: depth file is empty"):
        read_depth(empty)
    with pytest.raises(FrameError, match=r"0060\.png: colour image of uint16 .*depth image"):
        read_rgb(sample_path / "depth" / "0060.png")
    grey = tmp_path / "grey.png"
    cv2.imwrite(str(grey), cv2.imread(str(sample_path / "rgb" / "0060.jpg"), cv2.IMREAD_GRAYSCALE))
    rgb = read_rgb(grey)
    assert rgb.dtype == np.uint8 and rgb.shape == (240, 320, 3)
    assert np.array_equal(rgb[..., 0], rgb[..., 2])


def test_negative_depth_is_missing_unless_it_is_most_of_the_frame(tmp_path, sample_path):
    depth = cv2.imread(str(sample_path / "depth" / "0060.png"), cv2.IMREAD_UNCHANGED)
    marked = depth.astype(np.int32)
    marked[:40] = -1  # a "no reading" marker
    np.save(tmp_path / "marked.npy", marked)
    metres = read_depth(tmp_path / "marked.npy")
    assert np.isnan(metres[:40]).all()
    assert np.array_equal(metres[40:], depth[40:].astype(np.float32) / 1000)
    np.save(tmp_path / "flipped.npy", -depth.astype(np.float32) / 1000)
    with pytest.raises(FrameError, match=r"flipped\.npy: 100% of the depth values are negative"):
        read_depth(tmp_path / "flipped.npy")


@pytest.mark.parametrize("factor, scale", [(1 / 1000, 1000.0), (10, 1000.0), (1, 1.0)])
def test_depth_in_the_wrong_units_names_the_file_and_the_option(
    tmp_path, sample_path, factor, scale
):
    depth = cv2.imread(str(sample_path / "depth" / "0060.png"), cv2.IMREAD_UNCHANGED).astype(
        np.float64
    )
    path = tmp_path / "d.png"
    cv2.imwrite(str(path), np.clip(np.round(depth * factor), 1, 65535).astype(np.uint16))
    with pytest.raises(
        FrameError, match=r"d\.png: median depth .* outside the plausible .*--depth-scale"
    ):
        read_depth(path, scale)


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            "segment --rgb x.jpg --depth x.png --models m --steps -3 -o o.png".split(),
            "--steps: expected an integer of at least 0",
        ),
        (["features", "--jobs", "0"], "--jobs: expected an integer of at least 1"),
        (
            "segment --rgb x --depth y --models m --depth-scale nan -o o.png".split(),
            "--depth-scale: expected a finite number above 0",
        ),
        (
            "segment --rgb x --depth y --models m --depth-scale inf -o o.png".split(),
            "--depth-scale: expected a finite number above 0",
        ),
        (
            ["reproduce", "d", "--out", "o", "--folds", "1"],
            "--folds: expected an integer of at least 2",
        ),
        (
            "evaluate d --presence-threshold 1 --json".split(),
            "--presence-threshold: expected a number in [0, 1), got '1'",
        ),
        (
            ["reproduce", "d", "--out", "o", "--presence-threshold", "-0.2"],
            "--presence-threshold: expected a number in [0, 1), got '-0.2'",
        ),
        (
            ["reproduce", "d", "--out", "o", "--policy-frames", "test"],
            "--policy-frames: invalid choice: 'test' (choose from",
        ),
    ],
)
def test_options_are_range_checked_by_the_parser(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            ["--policy", "fixed", "--policy-file", "p.json"],
            "give --policy or --policy-file, not both",
        ),
        (["--scene", "bedroom", "--labels", "bed"], "give --labels or --scene, not both"),
    ],
)
def test_conflicting_options_are_refused(capsys, tmp_path, extra, message):
    code, _, err = run(capsys, "segment", "--models", tmp_path, "-o", tmp_path / "o", *extra)
    assert code == 2 and message in err and err.count("\n") == 1


def test_outputs_of_the_wrong_kind_are_refused(capsys, tmp_path, sample_path, scene_models):
    code, _, err = run(
        capsys,
        "segment",
        *frame_args(sample_path),
        "--models",
        scene_models,
        "--labels",
        "wall,floor",
        "-o",
        tmp_path,
    )
    assert code == 2 and "is a folder; with --rgb give an output PNG path" in err
    jpeg = tmp_path / "map.jpg"
    code, _, err = run(
        capsys, "segment", *frame_args(sample_path), "--models", scene_models, "-o", jpeg
    )
    assert code == 2 and "map.jpg: the label map is a PNG; give a path ending in .png" in err
    assert not jpeg.exists()
    existing = tmp_path / "taken.png"
    existing.write_bytes(b"mine")
    code, _, err = run(
        capsys, "segment", sample_path, "--models", scene_models, "--labels", "wall", "-o", existing
    )
    assert code == 2 and "is a file; segmenting a dataset writes into an output folder" in err
    assert existing.read_bytes() == b"mine"


@pytest.mark.parametrize(
    "command",
    [["train", "DATA", "--categories", "wall", "--models"], ["models", "build", "DATA", "--out"]],
)
def test_models_are_not_written_into_a_source_tree(capsys, tmp_path, sample_path, command):
    tree = tmp_path / "project"
    tree.mkdir()
    (tree / "main.py").write_text("print('mine')")
    cache = tmp_path / "cache"
    argv = [sample_path if a == "DATA" else a for a in command]
    code, _, err = run(capsys, *argv, tree, "--cache", cache)
    assert code == 2 and "project: holds 'main.py', which is no category model" in err
    assert [p.name for p in tree.iterdir()] == ["main.py"] and not cache.exists()


@pytest.mark.parametrize("target", ["registry", "policy"])
def test_a_folder_given_for_a_file_is_one_line(capsys, tmp_path, sample_path, scene_models, target):
    argv = [
        "segment",
        *frame_args(sample_path),
        "--models",
        scene_models,
        "--labels",
        "wall,floor,chair",
        "-o",
        tmp_path / "o.png",
    ]
    argv += ["--registry", tmp_path] if target == "registry" else ["--policy-file", tmp_path]
    code, _, err = run(capsys, *argv)
    assert code == 2 and str(tmp_path) in err and err.count("\n") == 1
    assert not (tmp_path / "o.png").exists()


def test_a_frame_without_depth_warns_in_one_line_naming_its_file(
    capsys, tmp_path, sample_path, scene_models
):
    """No valid depth: the frame is still segmented (SLIC only, the camera's up axis), the
    user is told that the depth holds nothing, and each warning is one ``rlseg: warning:`` line
    naming the depth file; ``--debug`` keeps Python's warnings with their origin."""
    depth = tmp_path / "empty.png"
    cv2.imwrite(str(depth), np.zeros((240, 320), np.uint16))
    argv = ["segment", "--rgb", sample_path / "rgb" / "0060.jpg", "--depth", depth]
    argv += ["--models", scene_models, "--labels", "wall,floor", "-o", tmp_path / "o.png"]
    code, _, err = run(capsys, *argv)
    lines = err.splitlines()
    assert code == 0 and (tmp_path / "o.png").exists()
    assert any(f"rlseg: warning: {depth}: depth holds no valid value" in line for line in lines)
    assert f"rlseg: warning: {depth}: too little valid depth for planes; using SLIC only" in lines
    assert any(f"rlseg: warning: {depth}: no floor or wall surfaces" in line for line in lines)
    assert all(line.startswith("rlseg: warning: ") for line in lines)
    with pytest.warns(RuntimeWarning) as caught:
        assert main([str(a) for a in [*argv, "--debug"]]) == 0
    assert {str(w.message).split(": ")[1] for w in caught} == {
        "depth holds no valid value (every pixel is 0 or NaN, missing)",
        "too little valid depth for planes; using SLIC only",
        "no floor or wall surfaces found to estimate gravity; using the camera's up axis",
    }
    assert "rlseg: warning" not in capsys.readouterr().err


def test_frames_without_depth_warn_in_one_line_from_parallel_workers_too(
    capsys, tmp_path, sample_path
):
    folder = copy_sample(sample_path, tmp_path, frames=("0003", "0060"))
    for fid in ("0003", "0060"):
        cv2.imwrite(str(folder / "depth" / f"{fid}.png"), np.zeros((240, 320), np.uint16))
    argv = ["features", folder, "--cache", tmp_path / "cache", "--jobs", "2"]
    code, _, err = run(capsys, *argv)
    warned = [line for line in err.splitlines() if "warning" in line]
    assert code == 0 and len(warned) == 6  # three warnings for each frame
    for fid in ("0003", "0060"):
        assert f"rlseg: warning: {folder / 'rgb' / fid}.jpg: too little valid depth" in err
    assert all(line.startswith("rlseg: warning: ") for line in warned)
    assert "RuntimeWarning" not in err


def test_data_info_reports_missing_and_mis_sized_files(capsys, tmp_path, sample_path):
    root = copy_sample(sample_path, tmp_path)
    (root / "depth" / "0003.png").unlink()
    cv2.imwrite(str(root / "label40" / "0060.png"), np.zeros((10, 10), np.uint8))
    code, out, _ = run(capsys, "data", "info", root)
    assert code == 1
    assert "frame 0003: depth file" in out and "is missing" in out
    assert "frame 0060: label is 10x10 but rgb is 320x240" in out


def test_cache_is_keyed_by_content_not_by_frame_id(tmp_path, sample_path, registry):
    """Other pixels under a cached frame id get their own features; a renamed frame the same
    ones."""
    extractor = make_extractor(registry)
    root = copy_sample(sample_path, tmp_path / "a", frames=("0060",))
    cache = FeatureCache(tmp_path / "cache", extractor)
    first = cache.load_all(open_dataset(root, registry.host), progress=False)[0]
    for sub, ext in (("rgb", "jpg"), ("depth", "png"), ("label40", "png")):  # other pixels, same id
        (root / sub / f"0060.{ext}").write_bytes((sample_path / sub / f"0003.{ext}").read_bytes())
    other = cache.load_all(open_dataset(root, registry.host), progress=False)[0]
    assert other.content_key != first.content_key and other.frame_id == first.frame_id == "0060"
    fresh = extractor.extract(open_dataset(root, registry.host)[0])
    assert np.array_equal(other.regions, fresh.regions) and np.array_equal(other.X, fresh.X)


def test_renaming_a_frame_changes_no_result(tmp_path, sample_path, registry):
    extractor = make_extractor(registry)
    a = open_dataset(copy_sample(sample_path, tmp_path / "a", frames=("0060",)), registry.host)[0]
    b = open_dataset(
        copy_sample(sample_path, tmp_path / "b", frames=("0060",), rename={"0060": "0999"}),
        registry.host,
    )[0]
    assert a.frame_id != b.frame_id
    fa, fb = extractor.extract(a), extractor.extract(b)
    assert np.array_equal(fa.regions, fb.regions) and np.array_equal(fa.X, fb.X)


def test_ctrl_c_exits_130_with_one_line_and_no_leftovers(tmp_path, sample_path):
    cache = tmp_path / "cache"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rlseg_core.cli",
            "features",
            str(sample_path),
            "--cache",
            str(cache),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline and not list(
        cache.rglob("*.npz")
    ):  # interrupt once work is under way
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert (
        err.count("rlseg:") == 1
        and "rlseg: interrupted; finished outputs are kept, nothing half-written was left\n" in err
    )
    assert "Traceback" not in err
    assert not [p for p in cache.rglob(".*") if p.is_file()]  # no temporary file left
    for entry in cache.rglob("*.npz"):
        with np.load(entry, allow_pickle=False) as data:
            assert "X" in data.files


def test_registry_errors_name_the_key_for_json_like_junk(tmp_path, capsys):
    path = tmp_path / "r.yaml"
    path.write_text(
        json.dumps(
            {
                "dataset": {"classes": ["wall"]},
                "background": ["wall"],
                "categories": {
                    "wall": {"class": "wall", "segmenter": "boosted_crf", "params": [1]}
                },
                "scenes": {},
            }
        )
    )
    code, _, err = run(capsys, "plugins", "--registry", path)
    assert code == 2 and "categories.wall.params" in err
