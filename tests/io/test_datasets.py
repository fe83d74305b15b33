import json
import re
import shutil
import warnings

import cv2
import numpy as np
import pytest
from helpers import copy_sample, write_official_mat
from PIL import Image
from rlseg_plugins.datasets import NYUFolder, NYUMat
from scipy.io import savemat

from rlseg_core import Segmenter, segment_dataset
from rlseg_core.errors import DatasetError, FrameError
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.frame import Intrinsics, RGBDFrame, read_depth, read_rgb
from rlseg_core.pipeline.features import make_extractor

K = Intrinsics(259.4, 259.7, 162.8, 126.9)


def test_sample_folder(sample):
    assert len(sample) == 40
    assert len(sample.subset("train")) == 24 and len(sample.subset("test")) == 16
    assert len(sample.subset("test", scenes="bedroom")) == 8
    frame = sample.frame("0060")
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.dtype == np.float32 and 0.5 < np.nanmedian(frame.depth) < 10
    assert frame.scene == "bedroom" and frame.label.max() <= 40
    info = sample.info()
    assert info["splits"] == {"test": 16, "train": 24}
    assert info["scenes"] == {"bedroom": 8, "living_room": 8}
    assert info["class_pixels"]["bed"] > 0


def test_missing_rgb_file_is_named(sample_path, tmp_path):
    root = copy_sample(sample_path, tmp_path)
    (root / "rgb" / "0060.jpg").unlink()
    with pytest.raises(FrameError, match=r"rgb/0060\.jpg: rgb file not found"):
        NYUFolder(root).frame("0060")
    with pytest.raises(FrameError, match=r"rgb: is a folder; expected the rgb file"):
        read_rgb(root / "rgb")
    for name in ("depth.png", "depth.npy"):
        (root / name).mkdir()
        with pytest.raises(FrameError, match=rf"{name}: is a folder; expected the depth file"):
            read_depth(root / name)


def test_size_mismatch_is_named(sample_path, tmp_path):
    root = copy_sample(sample_path, tmp_path)
    depth = cv2.imread(str(root / "depth" / "0003.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(root / "depth" / "0003.png"), depth[:200, :300])
    with pytest.raises(
        FrameError, match=r"depth/0003\.png: depth is 300x200 but 0003\.jpg is 320x240"
    ):
        NYUFolder(root).frame("0003")


def test_wrong_depth_dtype_is_named(sample_path, tmp_path):
    root = copy_sample(sample_path, tmp_path)
    cv2.imwrite(str(root / "depth" / "0003.png"), np.full((240, 320), 80, np.uint8))
    with pytest.raises(
        FrameError,
        match=r"0003\.png: depth must be 16-bit integers \(1000 per metre\) or float metres, "
        r"got uint8",
    ):
        NYUFolder(root).frame("0003")


def test_bad_frames_csv(sample_path, tmp_path):
    root = copy_sample(sample_path, tmp_path)
    (root / "frames.csv").write_text("index,split\n3,validation\n")
    with pytest.raises(
        DatasetError,
        match=r"frames\.csv, line 2: field 'split' must be train or test, got 'validation'",
    ):
        NYUFolder(root)


def test_millimetres_passed_as_metres():
    depth = np.full((10, 12), 2500.0, np.float32)
    with pytest.raises(FrameError, match="looks like millimetres"):
        RGBDFrame(np.zeros((10, 12, 3), np.uint8), depth, K)


def test_frame_validation_messages():
    rgb, depth = np.zeros((10, 12, 3), np.uint8), np.ones((10, 12), np.float32)
    with pytest.raises(FrameError, match=r"rgb has 4 channel\(s\); expected 3 \(RGBA\?"):
        RGBDFrame(np.zeros((10, 12, 4), np.uint8), depth, K)
    with pytest.raises(FrameError, match=r"rgb has 1 channel\(s\); expected 3 \(grayscale\?"):
        RGBDFrame(np.zeros((10, 12), np.uint8), depth, K)
    with pytest.raises(FrameError, match=r"uint8, got uint16 \(16-bit colour\? use \(rgb >> 8\)"):
        RGBDFrame(np.zeros((10, 12, 3), np.uint16), depth, K)
    with pytest.raises(FrameError, match=r"rgb holds no pixels \(12x0\)"):
        RGBDFrame(np.zeros((0, 12, 3), np.uint8), np.ones((0, 12), np.float32), K)
    with pytest.raises(FrameError, match="depth is 11x10 but rgb is 12x10"):
        RGBDFrame(rgb, np.ones((10, 11), np.float32), K)
    with pytest.raises(FrameError, match="infinite"):
        RGBDFrame(rgb, np.where(np.eye(10, 12) > 0, np.inf, 1.0).astype(np.float32), K)
    with pytest.raises(FrameError, match="float metres, got uint16"):
        RGBDFrame(rgb, np.ones((10, 12), np.uint16), K)


def test_a_frame_without_valid_depth_is_warned_of():
    rgb = np.zeros((10, 12, 3), np.uint8)
    for missing in (np.full((10, 12), np.nan, np.float32), np.zeros((10, 12), np.float32)):
        with pytest.warns(RuntimeWarning, match=r"<arrays>: depth holds no valid value"):
            RGBDFrame(rgb, missing, K)
    some = np.zeros((10, 12), np.float32)
    some[4, 5] = 1.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        RGBDFrame(rgb, some, K)
    seg = Segmenter.load(labels="chair")
    with warnings.catch_warnings(record=True) as caught:  # besides gravity's and the planes'
        warnings.simplefilter("always")
        seg.segment(rgb, np.zeros((10, 12), np.uint16))
    assert any("is this the frame's depth image" in str(w.message) for w in caught)


def test_official_mat_file(tmp_path):
    images, depths, labels = write_official_mat(tmp_path / "nyu.mat", (24, 32))
    mapping = np.array([[1, 2, 5, 5, 40]])  # raw class k -> mapping[k-1]
    savemat(tmp_path / "classMapping40.mat", {"mapClass": mapping})
    from rlseg_core.plugin.manager import PluginHost

    ds = open_dataset(
        tmp_path / "nyu.mat", PluginHost(), class_mapping=tmp_path / "classMapping40.mat"
    )
    assert isinstance(ds, NYUMat) and len(ds) == 3
    frame = ds[1]
    assert frame.rgb.shape == (24, 32, 3)
    assert np.array_equal(frame.rgb, images[1].transpose(2, 1, 0))
    assert np.allclose(frame.depth, depths[1].T)
    raw = labels[1].T
    expected = np.concatenate([[0], mapping.ravel()])[raw]
    assert np.array_equal(frame.label, expected)
    assert [r.scene for r in ds.records] == ["kitchen", "bedroom", "office"]


def test_official_mat_without_mapping_warns_and_has_no_labels(tmp_path, caplog):
    write_official_mat(tmp_path / "nyu.mat", (8, 10))
    ds = NYUMat(tmp_path / "nyu.mat")
    assert ds[0].label is None
    assert "no class_mapping given" in caplog.text


def test_official_mat_bad_mapping(tmp_path):
    write_official_mat(tmp_path / "nyu.mat", (8, 10))
    savemat(tmp_path / "m.mat", {"other": np.ones(3)})
    with pytest.raises(DatasetError, match="missing field 'mapClass'"):
        NYUMat(tmp_path / "nyu.mat", class_mapping=tmp_path / "m.mat")


def test_unrecognised_dataset(tmp_path):
    from rlseg_core.plugin.manager import PluginHost

    (tmp_path / "empty").mkdir()
    with pytest.raises(
        DatasetError, match="not a dataset layout any installed reader recognises"
    ) as error:
        open_dataset(tmp_path / "empty", PluginHost())
    # the message says what each reader looks for
    for reader, layout in [
        ("nyuv2-folder", "frames.csv"),
        ("nyuv2-mat", "nyu_depth_v2_labeled.mat"),
        ("rgbd-folder", "intrinsics.json (or camera_info.yaml), depth/ and rgb/ or color/"),
    ]:
        assert f"{reader}: " in str(error.value) and layout in str(error.value)


def _camera_folder(sample_path, tmp_path, frames=("0060", "0154"), splits=None):
    """A folder of 640x480 colour images and depth (16-bit PNG and millimetre .npy) with the
    camera's intrinsics, as an RGB-D camera's tools would write it; with ``splits`` (a split per
    frame), also their labels (``label/``) and ``splits.csv``."""
    root = tmp_path / "camera"
    (root / "color").mkdir(parents=True)
    (root / "depth").mkdir()
    if splits is not None:
        (root / "label").mkdir()
        rows = [f"frame{i},{split}," for i, split in enumerate(splits)]
        (root / "splits.csv").write_text("\n".join(["frame,split,scene", *rows]) + "\n")
        for i, fid in enumerate(frames):
            label = cv2.imread(str(sample_path / "label40" / f"{fid}.png"), cv2.IMREAD_UNCHANGED)
            label = cv2.resize(label, (640, 480), interpolation=cv2.INTER_NEAREST)
            cv2.imwrite(str(root / "label" / f"frame{i}.png"), label)
    k = json.loads((sample_path / "intrinsics.json").read_text())
    (root / "intrinsics.json").write_text(
        json.dumps({**{f: 2 * k[f] for f in ("fx", "fy", "cx", "cy")}, "depth_scale": 1000})
    )
    for i, fid in enumerate(frames):
        rgb = cv2.resize(cv2.imread(str(sample_path / "rgb" / f"{fid}.jpg")), (640, 480))
        mm = cv2.imread(str(sample_path / "depth" / f"{fid}.png"), cv2.IMREAD_UNCHANGED)
        mm = cv2.resize(mm, (640, 480), interpolation=cv2.INTER_NEAREST)
        cv2.imwrite(str(root / "color" / f"frame{i}.png"), rgb)
        if i == 0:
            cv2.imwrite(str(root / "depth" / f"frame{i}.png"), mm)
        else:
            np.save(root / "depth" / f"frame{i}.npy", mm)
    return root


@pytest.mark.parametrize("scale", ["mm", -1, True, 0])
def test_camera_folder_depth_scale_is_checked(sample_path, tmp_path, registry, scale):
    root = _camera_folder(sample_path, tmp_path)
    k = json.loads((root / "intrinsics.json").read_text())
    (root / "intrinsics.json").write_text(json.dumps({**k, "depth_scale": scale}))
    message = (
        f"intrinsics.json: field 'depth_scale' must be a positive number of depth units per "
        f"metre, got {scale!r}"
    )
    with pytest.raises(DatasetError, match=re.escape(message)):
        open_dataset(root, registry.host)


def test_camera_folder_is_read_at_the_working_width(sample_path, tmp_path, registry):
    root = _camera_folder(sample_path, tmp_path)
    dataset = open_dataset(root, registry.host)
    assert type(dataset).__name__ == "RGBDFolder" and dataset.ids == ["frame0", "frame1"]
    frame = dataset.frame("frame1")
    assert frame.rgb.shape == (240, 320, 3) and frame.label is None
    k = json.loads((sample_path / "intrinsics.json").read_text())
    assert frame.intrinsics.fx == pytest.approx(k["fx"])
    reference = open_dataset(sample_path, registry.host).frame("0154")
    both = np.isfinite(frame.depth) & np.isfinite(reference.depth)
    assert both.mean() > 0.9 and np.allclose(frame.depth[both], reference.depth[both], atol=0.05)


def test_camera_folder_with_labels_and_splits(sample_path, tmp_path, registry, capsys):
    from rlseg_core.cli import main

    root = _camera_folder(sample_path, tmp_path, splits=["test", "train"])
    dataset = open_dataset(root, registry.host)
    assert dataset.subset("train").ids == ["frame1"] and dataset.subset("test").ids == ["frame0"]
    frame = dataset.frame("frame1")
    reference = open_dataset(sample_path, registry.host).frame("0154")
    assert frame.label.shape == (240, 320) and np.array_equal(frame.label, reference.label)
    info = dataset.info(registry.class_names)  # a camera folder names no classes of its own
    assert info["labelled_frames"] == 2 and info["class_pixels"]["wall"] > 0
    label = root / "label" / "frame0.png"
    cv2.imwrite(str(label), np.full((480, 640), 41, np.uint8))  # a class of another label space
    with pytest.raises(FrameError, match=r"frame0\.png: label 41 is outside the label space's 40"):
        make_extractor(registry).extract(dataset.frame("frame0"))
    assert (
        main(["data", "show", str(root), "--frame", "frame0", "-o", str(tmp_path / "s.png")]) == 2
    )
    assert "frame0.png: label 41 is outside the label space's 40" in capsys.readouterr().err
    f = dataset.frame("frame1")
    negative = RGBDFrame(f.rgb, f.depth, f.intrinsics, f.label.astype(np.int16) - 1, source="neg")
    with pytest.raises(FrameError, match="neg: label -1 is outside the label space's 40 classes"):
        make_extractor(registry).extract(negative)
    cv2.imwrite(str(label), np.zeros((100, 100), np.uint8))
    wrong_size = r"frame0\.png: label is 100x100 but frame0\.png is 640x480"
    with pytest.raises(FrameError, match=wrong_size):
        dataset.frame("frame0")
    info = dataset.info(registry.class_names)  # found from the files' headers, before loading
    assert info["problems"] == ["frame frame0: label is 100x100 but rgb is 640x480"]
    assert info["labelled_frames"] == 1
    np.save(root / "depth" / "frame1.npy", np.zeros((480, 640, 3), np.uint16))
    assert dataset.info()["problems"][1].endswith(
        "depth must be an HxW array, got shape (480, 640, 3)"
    )
    (root / "splits.csv").write_text("frame,split\nframe0,validation\n")
    bad_split = r"splits\.csv, line 2: field 'split' must be train or test"
    with pytest.raises(DatasetError, match=bad_split):
        open_dataset(root, registry.host)
    (root / "splits.csv").write_text("frame,split\nframe7,train\n")
    with pytest.raises(DatasetError, match=r"splits\.csv: frame\(s\) frame7 have no colour image"):
        open_dataset(root, registry.host)


def test_work_that_needs_labels_refuses_an_unlabelled_folder_first(sample_path, tmp_path, capsys):
    from rlseg_core.cli import main

    root = _camera_folder(sample_path, tmp_path, splits=["test", "train"])
    shutil.rmtree(root / "label")
    (root / "splits.csv").write_text("frame,split,scene\nframe0,test,bedroom\nframe1,train,\n")
    cache = tmp_path / "cache"
    common = [str(root), "--cache", str(cache)]
    for argv, split, purpose in [
        (
            ["train", *common, "--categories", "wall", "--models", str(tmp_path / "m")],
            "1",
            "training",
        ),
        (["evaluate", *common, "--labels", "wall"], "0", "scoring"),
        (["eval-binary", *common], "0", "scoring"),
        (
            ["train-policy", *common, "--scene", "bedroom", "-o", str(tmp_path / "p.json")],
            "0",
            "learning a policy",
        ),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"frame frame{split} has no label map, and {purpose} needs labelled frames" in err
    assert not list(cache.rglob("*.npz"))  # refused before any frame's features were made


@pytest.mark.slow
def test_a_category_trains_on_a_labelled_camera_folder(
    sample_path, tmp_path, capsys, light_registry_path
):
    from rlseg_core.cli import main

    train = ["0003", "0004", "0005", "0006", "0007", "0008", "0010", "0011"]
    root = _camera_folder(sample_path, tmp_path, (*train, "0060"), [*["train"] * 8, "test"])
    models, cache = tmp_path / "models", str(tmp_path / "cache")
    argv = ["train", str(root), "--registry", str(light_registry_path), "--cache", cache]
    assert main([*argv, "--categories", "wall,floor", "--models", str(models)]) == 0
    manifest = json.loads((models / "wall" / "manifest.json").read_text())
    assert manifest["metrics"]["fit_frames"] + manifest["metrics"]["holdout_frames"] == 8
    capsys.readouterr()
    argv = ["evaluate", str(root), "--registry", str(light_registry_path), "--cache", cache]
    assert main([*argv, "--models", str(models), "--labels", "wall,floor", "--json"]) == 0
    scores = json.loads(capsys.readouterr().out)
    assert scores["frames"] == 1 and scores["per_class_iou"]["wall"] > 50


@pytest.mark.slow
def test_camera_folder_problems_and_segmentation(
    sample_path, tmp_path, capsys, light_registry_path
):
    from rlseg_core.cli import main

    root = _camera_folder(sample_path, tmp_path)
    cv2.imwrite(str(root / "color" / "orphan.png"), np.zeros((480, 640, 3), np.uint8))
    assert main(["data", "info", str(root)]) == 1
    assert "frame orphan: no depth image depth/orphan" in capsys.readouterr().out
    (root / "color" / "orphan.png").unlink()
    assert main(["data", "info", str(root)]) == 0
    assert "pixels per class: none (no frame has labels)" in capsys.readouterr().out
    out = tmp_path / "maps"
    models = tmp_path / "models"
    assert (
        main(
            [
                "train",
                str(sample_path),
                "--registry",
                str(light_registry_path),
                "--categories",
                "wall,floor",
                "--models",
                str(models),
                "--cache",
                str(tmp_path / "cache"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "segment",
                str(root),
                "--models",
                str(models),
                "--cache",
                str(tmp_path / "cache"),
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert sorted(p.name for p in out.glob("*_legend.json")) == [
        "frame0_legend.json",
        "frame1_legend.json",
    ]
    # the maps come back at the camera's 640x480, as the single-frame API returns them
    seg = Segmenter.load(models, registry=light_registry_path)
    camera = Intrinsics.from_json(root / "intrinsics.json")
    via_api = tmp_path / "api_maps"
    segment_dataset(
        seg.run, open_dataset(root, seg.registry.host), via_api, seg.run.cache(tmp_path / "cache")
    )
    for i, depth in enumerate(
        [
            cv2.imread(str(root / "depth" / "frame0.png"), cv2.IMREAD_UNCHANGED),
            np.load(root / "depth" / "frame1.npy"),
        ]
    ):
        rgb = cv2.cvtColor(cv2.imread(str(root / "color" / f"frame{i}.png")), cv2.COLOR_BGR2RGB)
        written = np.asarray(Image.open(out / f"frame{i}.png"))
        assert written.shape == (480, 640)
        assert np.array_equal(written, seg.segment(rgb, depth, camera).label)
        assert np.array_equal(written, np.asarray(Image.open(via_api / f"frame{i}.png")))


def test_an_empty_selection_says_what_the_dataset_holds(sample_path, tmp_path, capsys):
    from rlseg_core.cli import main

    root = _camera_folder(sample_path, tmp_path)
    assert main(["evaluate", str(root), "--labels", "wall"]) == 2
    assert "camera: no test frames (its frames: 2 no split); see --split" in capsys.readouterr().err
    argv = ["evaluate", str(sample_path), "--labels", "wall", "--scene-filter", "kitchen"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert (
        "no test frames of scene kitchen (the scenes of its test frames: bedroom, living_room)"
        in err
    )
    # segmenting a dataset shares the check
    argv = ["segment", str(sample_path), "--labels", "wall", "--scene-filter", "kitchen"]
    assert main([*argv, "-o", str(tmp_path / "maps")]) == 2
    assert "no test frames of scene kitchen" in capsys.readouterr().err
