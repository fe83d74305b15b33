"""The Python API: load once, segment numpy frames of any size."""

import json
import re
import shutil
import warnings

import cv2
import numpy as np
import pytest
from helpers import frame_args

import rlseg_core
from rlseg_core import FrameError, ParameterError, Registry, Segmenter
from rlseg_core.errors import MissingModelError, RlsegError
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.frame import Intrinsics


@pytest.fixture(scope="module")
def frame(sample):
    return sample.frame("0060")


def test_public_api_is_exported():
    assert set(rlseg_core.__all__) >= {
        "Segmenter",
        "Registry",
        "Category",
        "hookimpl",
        "Policy",
        "RGBDFrame",
        "RlsegError",
    }
    for name in rlseg_core.__all__:
        assert hasattr(rlseg_core, name)


def test_segment_numpy_frame_in_metres_and_millimetres(scene_models, frame):
    seg = Segmenter.load(scene_models, labels="wall,floor,ceiling,sofa,table,chair")
    result = seg.segment(frame.rgb, frame.depth)
    assert result.label.shape == (240, 320) and result.label.dtype == np.uint8
    assert result.order[:3] == ["wall", "floor", "ceiling"] and set(result.order[3:]) == {
        "sofa",
        "table",
        "chair",
    }
    assert len(result.steps) == 3 and np.array_equal(result.steps[-1], result.label)
    assert set(result.probabilities) == {"wall", "floor", "ceiling", "sofa", "table", "chair"}
    # the map holds laid classes only, the wall among them (models trained on 24 sample
    # frames: on this frame the sofa's mask takes most of the rest)
    laid = set(np.unique(result.label).tolist()) - {0}
    ids = {seg.registry.category(n).class_id for n in result.order}
    assert result.class_names[0] == "wall" and 1 in laid and laid <= ids and len(laid) >= 2
    millimetres = np.nan_to_num(frame.depth * 1000).round().astype(np.uint16)
    again = seg.segment(frame.rgb, millimetres, depth_scale=1000)
    assert (again.label == result.label).mean() > 0.95  # the same frame up to millimetre rounding


def test_fill_labels_every_pixel_with_a_laid_category(scene_models, frame):
    # models trained on 24 sample frames: on this frame the wall and the table claim some
    # regions and the floor and the chair none, so most pixels are left for the fill
    seg = Segmenter.load(scene_models, labels="wall,floor,table,chair")
    plain, filled = (
        seg.segment(frame.rgb, frame.depth),
        seg.segment(frame.rgb, frame.depth, fill=True),
    )
    laid = {seg.registry.category(n).class_id for n in plain.order}
    assert (plain.label == 0).any() and not (filled.label == 0).any()
    assert set(np.unique(filled.label)) <= laid
    kept = plain.label > 0
    assert np.array_equal(filled.label[kept], plain.label[kept])
    assert np.array_equal(filled.steps[-1], plain.label)  # the steps are the maps before the fill


def test_every_trained_category_gives_a_complete_map_by_default(scene_models, frame):
    # loaded without labels (or with "all"), the map is filled unless asked not to be; with
    # the background alone laid (steps=0), the regions of the frame's objects are left over
    for seg in (Segmenter.load(scene_models), Segmenter.load(scene_models, labels="all")):
        assert seg.complete and len(seg.run.scenario.names) == 7
        complete, holes = (
            seg.segment(frame.rgb, frame.depth, steps=0),
            seg.segment(frame.rgb, frame.depth, steps=0, fill=False),
        )
        assert not (complete.label == 0).any() and (holes.label == 0).any()
        kept = holes.label > 0
        assert np.array_equal(complete.label[kept], holes.label[kept])
    assert not Segmenter.load(scene_models, labels="wall,floor,sofa").complete


def test_every_trained_category_is_laid_in_the_order_labels_all_lays_them(frame):
    # the installed pack: objects by training frequency, ties in the registry's order either way
    default, every = Segmenter.load(), Segmenter.load(labels="all")
    assert default.run.scenario.names == every.run.scenario.names
    assert len(default.run.scenario.names) == 39
    assert (
        default.segment(frame.rgb, frame.depth).order == every.segment(frame.rgb, frame.depth).order
    )


def test_probability_overlap_rule_keeps_the_likelier_category(scene_models, sample):
    labels = "wall,floor,ceiling,sofa,table,chair"
    size_ratio = Segmenter.load(scene_models, labels=labels, overlap="size_ratio")
    seg = Segmenter.load(scene_models, labels=labels, overlap="probability")
    assert Segmenter.load(scene_models, labels=labels).run.scenario.overlap == "posterior"
    assert (
        seg.run.scenario.overlap == "probability"
        and size_ratio.run.scenario.overlap == "size_ratio"
    )
    names = {seg.registry.category(n).class_id: n for n in seg.run.scenario.names}
    disagreements = 0
    for frame in sample.subset("test"):
        by_size, by_prob = (s.segment(frame.rgb, frame.depth) for s in (size_ratio, seg))
        # the same pixels are covered; where the rules disagree, the probability rule's pick is
        # the likelier one
        assert np.array_equal(by_size.label > 0, by_prob.label > 0)
        differ = np.flatnonzero((by_size.label != by_prob.label).ravel())
        disagreements += differ.size
        probs = {c: by_prob.probabilities[n].ravel()[differ] for c, n in names.items()}

        picked = [
            np.array([probs[c][i] for i, c in enumerate(r.label.ravel()[differ])])
            for r in (by_prob, by_size)
        ]
        assert (picked[0] >= picked[1]).all()
    assert disagreements > 0


def test_presence_threshold_leaves_unlaid_only_pixels_the_plain_map_gave_a_class(
    scene_models, sample
):
    labels = "wall,floor,ceiling,sofa,table,chair"
    plain = Segmenter.load(scene_models, labels=labels)
    strict = Segmenter.load(scene_models, labels=labels, presence_threshold=0.55)
    assert (
        plain.run.scenario.presence_threshold == 0
        and strict.run.scenario.presence_threshold == 0.55
    )
    dropped = 0
    for frame in sample.subset("test"):
        a, b = (s.segment(frame.rgb, frame.depth, fill=False) for s in (plain, strict))
        # nothing is laid that the plain map does not lay: a threshold only leaves components out
        assert not ((a.label == 0) & (b.label > 0)).any()
        dropped += int(((a.label > 0) & (b.label == 0)).sum())
    assert dropped > 0
    with pytest.raises(ParameterError, match="presence threshold must be a number in"):
        Segmenter.load(scene_models, labels=labels, presence_threshold=1.0)


def test_frames_of_another_size_come_back_at_their_size(scene_models, frame):
    seg = Segmenter.load(scene_models, labels="wall,floor")
    big_rgb = cv2.resize(frame.rgb, (640, 480), interpolation=cv2.INTER_LINEAR)
    big_depth = cv2.resize(frame.depth, (640, 480), interpolation=cv2.INTER_NEAREST)
    big = seg.segment(big_rgb, big_depth)
    small = seg.segment(frame.rgb, frame.depth)
    assert big.label.shape == (480, 640) and big.probabilities["wall"].shape == (480, 640)
    assert (
        cv2.resize(big.label, (320, 240), interpolation=cv2.INTER_NEAREST) == small.label
    ).mean() > 0.8


def test_steps_and_bad_arrays(scene_models, frame):
    seg = Segmenter.load(scene_models, labels="wall,floor,sofa,chair")
    assert seg.segment(frame.rgb, frame.depth, steps=0).order == ["wall", "floor"]
    with pytest.raises(ParameterError, match="parameter 'steps' must be an integer >= 0, or null"):
        seg.segment(frame.rgb, frame.depth, steps=-1)
    with pytest.raises(ParameterError, match="parameter 'fill' must be true or false, or null"):
        seg.segment(frame.rgb, frame.depth, fill="yes")
    with pytest.raises(FrameError, match="rgb must be an HxWx3 uint8 array, got float32"):
        seg.segment(frame.rgb.astype(np.float32), frame.depth)
    with pytest.raises(FrameError, match=r"floats in \[0, 1\]\? use \(rgb \* 255\)"):
        seg.segment(frame.rgb / 255.0, frame.depth)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused before any numpy warning on empty arrays
        with pytest.raises(FrameError, match=r"rgb holds no pixels \(shape \(0, 5, 3\)\)"):
            seg.segment(np.zeros((0, 5, 3), np.uint8), np.zeros((0, 5), np.uint16))
    with pytest.raises(
        FrameError, match="median depth .* outside the plausible .*: divide millimetres by 1000"
    ):
        seg.segment(frame.rgb, frame.depth * 1000)
    millimetres = np.round(np.nan_to_num(frame.depth) * 1000).astype(np.uint16)
    with pytest.raises(FrameError, match="metres per unit .* use --depth-scale 1000 "):
        seg.segment(frame.rgb, millimetres, depth_scale=0.001)  # RealSense's metres per unit
    with pytest.raises(ParameterError, match="give labels or a scene, not both"):
        Segmenter.load(scene_models, labels="wall", scene="bedroom")
    with pytest.raises(ParameterError, match="give a policy or a policy file, not both"):
        Segmenter.load(scene_models, policy="fixed", policy_file="p.json")


@pytest.mark.parametrize(
    "given, message",
    [
        ({"fx": 500, "fy": 500, "cx": 160}, "intrinsics: missing intrinsics field(s) cy"),
        ({"fx": "500", "fy": 500, "cx": 160, "cy": 120}, "field 'fx' must be a number of pixels"),
        ({"fx": 500, "fy": True, "cx": 160, "cy": 120}, "field 'fy' must be a number of pixels"),
        ({"fx": 500, "fy": 500, "cx": np.nan, "cy": 120}, "field 'cx' must be finite"),
        ({"fx": -5, "fy": 500, "cx": 160, "cy": 120}, "field 'fx' must be a positive number"),
    ],
)
def test_bad_intrinsics_name_the_field(scene_models, frame, tmp_path, given, message):
    seg = Segmenter.load(scene_models, labels="wall,floor")
    with pytest.raises(FrameError, match=re.escape(message)):
        seg.segment(frame.rgb, frame.depth, intrinsics=given)
    path = tmp_path / "k.json"
    in_file = {k: v for k, v in given.items() if v == v}  # JSON has no NaN: left out
    path.write_text(json.dumps(in_file))
    if in_file != given:
        message = "missing intrinsics field(s) cx"
    expected = re.escape(f"{path}: ") + ".*" + re.escape(message.removeprefix("intrinsics: "))
    with pytest.raises(FrameError, match=expected):
        Intrinsics.from_json(path)
    path.write_text("[500, 500, 160, 120]")
    with pytest.raises(FrameError, match="holds a JSON object with fx, fy, cx, cy"):
        Intrinsics.from_json(path)


def test_a_models_folder_without_models_says_so(tmp_path):
    (tmp_path / "notes").mkdir()  # a folder, but no manifest in it
    for labels in (None, "wall,floor"):
        with pytest.raises(MissingModelError, match=f"{tmp_path}: no category models"):
            Segmenter.load(tmp_path, labels=labels)


def test_cli_label_png_comes_with_a_legend(tmp_path, sample_path, scene_models):
    import json

    from rlseg_core.cli import main

    out = tmp_path / "o.png"
    code = main(
        [
            "segment",
            *frame_args(sample_path),
            "--models",
            str(scene_models),
            "--labels",
            "wall,floor,chair",
            "--policy",
            "fixed",
            "-o",
            str(out),
        ]
    )
    legend = json.loads((tmp_path / "o_legend.json").read_text())
    from PIL import Image

    label = np.array(Image.open(out))
    assert code == 0 and {int(k) for k in legend} == set(np.unique(label).tolist())
    assert legend["1"]["name"] == "wall" and len(legend["1"]["rgb"]) == 3
    frame = open_dataset(sample_path, Registry().host).frame("0060")
    seg = Segmenter.load(scene_models, labels="wall,floor,chair", policy="fixed")
    result = seg.segment(frame.rgb, frame.depth)
    written = result.save(tmp_path / "api.png", frame.rgb)  # the same files as the command's
    assert [p.name for p in written] == ["api.png", "api_overlay.png", "api_legend.json"]
    assert np.array_equal(np.array(Image.open(written[0])), label)
    assert json.loads(written[2].read_text()) == legend
    assert Image.open(written[1]).size[1] == 240
    assert result.save(tmp_path / "api.png", frame.rgb) == written  # an earlier map: replaced
    with pytest.raises(FrameError, match="rgb must be the segmented frame's 240x320x3 uint8"):
        result.save(tmp_path / "other.png", frame.rgb[:100])
    own = tmp_path / "0060.jpg"  # a copy: a failing guard must not replace the sample's file
    own.write_bytes((sample_path / "rgb" / "0060.jpg").read_bytes())
    with pytest.raises(RlsegError, match="exists and is no label map"):
        result.save(own, frame.rgb)
    assert own.read_bytes() == (sample_path / "rgb" / "0060.jpg").read_bytes()


@pytest.mark.parametrize("suffix", [".png", ".tiff", ".npy", "-metres.tiff", "-metres.npy"])
def test_cli_segments_a_frame_of_another_size_from_any_depth_format(
    tmp_path, sample_path, scene_models, suffix
):
    """A 640x480 frame with its own intrinsics, depth as 16-bit or float metres, PNG/TIFF/npy:
    the label map comes back at 640x480, the same map whatever the depth file type."""
    import cv2
    from PIL import Image

    from rlseg_core.cli import main

    rgb = cv2.imread(str(sample_path / "rgb" / "0060.jpg"))
    mm = cv2.imread(str(sample_path / "depth" / "0060.png"), cv2.IMREAD_UNCHANGED)
    big_rgb = cv2.resize(rgb, (640, 480), interpolation=cv2.INTER_LINEAR)
    big_mm = cv2.resize(mm, (640, 480), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(tmp_path / "c.png"), big_rgb)
    depth = tmp_path / f"d{suffix}"
    metres = np.where(big_mm > 0, big_mm / 1000.0, 0).astype(np.float32)
    if suffix == ".npy":
        np.save(depth, big_mm)
    elif suffix == "-metres.npy":
        np.save(depth, metres)
    elif suffix == "-metres.tiff":
        cv2.imwrite(str(depth), metres)
    else:
        cv2.imwrite(str(depth), big_mm)
    out = tmp_path / "out.png"
    argv = [
        "segment",
        "--rgb",
        str(tmp_path / "c.png"),
        "--depth",
        str(depth),
        "--models",
        str(scene_models),
        "--labels",
        "wall,floor,sofa,chair",
        "-o",
        str(out),
    ]
    camera = ["--fx", "518.86", "--fy", "519.47", "--cx", "325.58", "--cy", "253.74"]
    assert main(argv + camera) == 0
    label = np.asarray(Image.open(out))  # class ids of the palette PNG
    assert label.shape == (480, 640) and set(np.unique(label)) <= {0, 1, 2, 5, 6}
    reference = tmp_path / "reference.png"
    if not reference.exists():
        cv2.imwrite(str(tmp_path / "d-ref.png"), big_mm)
        ref_argv = argv[:4] + [str(tmp_path / "d-ref.png")] + argv[5:-1] + [str(reference)]
        assert main(ref_argv + camera) == 0
    assert np.array_equal(label, np.asarray(Image.open(reference)))


def test_camera_options_must_come_together(tmp_path, sample_path, scene_models, capsys):
    from rlseg_core.cli import main

    argv = [
        "segment",
        *frame_args(sample_path),
        "--models",
        str(scene_models),
        "-o",
        str(tmp_path / "o.png"),
    ]
    assert main(argv + ["--fx", "500"]) == 2
    assert "give all of --fx --fy --cx --cy" in capsys.readouterr().err
    assert main(argv + ["--fx", "500", "--intrinsics", "k.json"]) == 2
    assert "not both" in capsys.readouterr().err


@pytest.mark.parametrize("policy", ["oracle", "optimal"])
def test_a_policy_that_needs_ground_truth_is_refused_before_any_frame(
    tmp_path, sample_path, scene_models, capsys, policy
):
    from rlseg_core.cli import main

    with pytest.raises(ParameterError, match=f"policy '{policy}' needs each frame's ground-truth"):
        Segmenter.load(scene_models, labels="wall,floor,chair", policy=policy)
    out = tmp_path / "o.png"
    argv = ["segment", *frame_args(sample_path), "--models", str(scene_models)]
    assert main(argv + ["--labels", "chair", "--policy", policy, "-o", str(out)]) == 2
    assert f"rlseg evaluate DATA --policy {policy}" in capsys.readouterr().err
    assert not out.exists()
    # on a labelled dataset the policy plays
    maps = tmp_path / "maps"
    argv = ["segment", str(sample_path), "--models", str(scene_models), "--split", "test"]
    assert main(argv + ["--labels", "chair", "--policy", policy, "-o", str(maps)]) == 0
    assert len(list(maps.glob("*_legend.json"))) == len(list(maps.glob("*_overlay.png"))) > 0


def test_a_frame_narrower_than_the_working_width_comes_back_at_its_own_size(frame):
    """Frames are segmented at 320 wide; a 160x120 one is scaled up for that and its maps
    are scaled back down to 160x120."""
    from rlseg_core.segmenter.pack import PACK_FILE, installed_pack_path

    if not (installed_pack_path() / PACK_FILE).is_file():
        pytest.skip("no pack installed")
    small_rgb = cv2.resize(frame.rgb, (160, 120), interpolation=cv2.INTER_AREA)
    small_depth = cv2.resize(frame.depth, (160, 120), interpolation=cv2.INTER_NEAREST)
    seg = Segmenter.load(labels="wall,floor,chair", policy="fixed")
    result = seg.segment(small_rgb, small_depth, intrinsics=frame.intrinsics.scaled(0.5))
    assert result.label.shape == (120, 160)
    assert all(m.shape == (120, 160) for m in result.steps)
    assert result.probabilities["wall"].shape == (120, 160)


def test_an_unknown_trained_category_gets_one_answer_whatever_the_selection(
    scene_models, tmp_path, capsys
):
    from rlseg_core.cli import main

    models = tmp_path / "models"
    shutil.copytree(scene_models, models)
    # a class added to a copied registry, its model left in the folder
    shutil.copytree(models / "sofa", models / "hammock")
    for labels in (None, "all"):
        with pytest.raises(RlsegError, match="unknown category 'hammock'"):
            Segmenter.load(models, labels=labels)
    for extra in ([], ["--labels", "all"]):
        argv = ["evaluate", "--models", str(models), "--split", "test", *extra]
        assert main(argv) == 2
        assert "rlseg: error: unknown category 'hammock'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("given", "field"),
    [
        ({"steps": -1}, "steps"),
        ({"fill": "yes"}, "fill"),
        ({"overlap": "largest"}, "overlap"),
        ({"presence_threshold": 1.0}, "presence_threshold"),
        ({"flip_average": 1}, "flip_average"),
        ({"labels": "wall", "scene": "bedroom"}, "labels"),
        ({"policy": "fixed", "policy_file": "p.json"}, "policy"),
    ],
)
def test_run_options_are_refused_when_made_naming_the_field(given, field):
    from rlseg_core import RunOptions

    with pytest.raises(ParameterError) as refused:
        RunOptions(models="no-such-folder", **given)
    assert refused.value.parameter == field


def test_segmenter_load_refuses_an_option_it_does_not_know():
    with pytest.raises(ParameterError, match="unknown option 'labls'; known: models, registry"):
        Segmenter.load(labls="wall")


def test_evaluate_scores_are_the_pixels_of_the_written_maps(scene_models, sample, tmp_path):
    """The API's scores of a complete run are what counting the label maps it writes against
    the frames' labels pixel by pixel gives."""
    from PIL import Image

    from rlseg_core import RunOptions, evaluate, prepare_run, segment_dataset

    run = prepare_run(RunOptions(scene_models))
    test = sample.subset("test", scenes="living_room")
    cache = run.cache(tmp_path / "cache")
    measured = evaluate(run, test, cache)
    written = segment_dataset(run, test, tmp_path / "maps", cache)
    hit = total = 0
    for i, fid in enumerate(test.ids):
        truth = test[i].label
        label = np.asarray(Image.open(tmp_path / "maps" / f"{fid}.png"))
        hit += int(((label == truth) & (truth > 0)).sum())
        total += int((truth > 0).sum())
    assert measured.frames == written.frames == len(test) > 0
    assert measured.pixel_accuracy == pytest.approx(100 * hit / total)
    assert measured.as_dict() == written.as_dict()
    assert set(measured.per_class_iou) == set(run.registry.class_names)


def test_the_mean_iou_interval_is_the_bootstrap_over_the_frames(scene_models, sample):
    """Pinned against resampling the frames' maps by hand: each draw's pooled IoU per class,
    averaged over the classes labelled in the frames."""
    from rlseg_core import RunOptions, evaluate, prepare_run
    from rlseg_core.metrics import region_confusion

    run = prepare_run(RunOptions(scene_models, labels="wall,floor,sofa"))
    test = sample.subset("test")
    measured = evaluate(run, test, run.cache())
    n = len(run.registry.class_names)
    confusions = [
        region_confusion(o.features.label_hist, run.play(o)[0].canvas.label, n)
        for o in run.observe_all(run.cache().load_all(test, progress=False))
    ]
    ids = [1, 2, 6]
    draws = np.random.default_rng(0).multinomial(len(test), np.full(len(test), 1 / len(test)), 1000)
    means = []
    for w in draws:
        conf = sum(k * c for k, c in zip(w, confusions, strict=True))
        hit = conf[ids, ids]
        union = conf[ids, :].sum(axis=1) + conf[1:, ids].sum(axis=0) - hit
        means.append(np.nanmean(np.where(union > 0, 100 * hit / np.maximum(union, 1), np.nan)))
    low, high = measured.mean_iou_interval
    assert (low, high) == pytest.approx(tuple(np.percentile(means, [5, 95])))
    assert low <= measured.mean_iou <= high
