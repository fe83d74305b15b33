"""Files and frames from strangers, one class of attack each: every run ends within a time and
memory cap with a one-line error or a correct result, and no input file is ever changed.

The runs that could crash or exhaust a process (a signal from native code, memory, a hang) go
through the ``rlseg`` command in a child process limited to 3 GB of address space and 60 s."""

import io
import json
import os
import resource
import shutil
import socket
import subprocess
import sys
import time
import zipfile

import cv2
import numpy as np
import pytest
from PIL import Image

from rlseg_core.cli import main
from rlseg_core.combine.policy import load_policy
from rlseg_core.config.registry import default_registry_path, load_config
from rlseg_core.errors import CacheError, FrameError, ModelError, RegistryError, printable
from rlseg_core.io.frame import read_depth, read_rgb
from rlseg_core.io.label_images import is_label_map_png
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions import frame_store
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.segmenter import crf
from rlseg_core.segmenter.model_store import sha256
from rlseg_core.segmenter.pack import installed_pack_path
from rlseg_core.segmenter.trees import TreeEnsemble, native_walk

PACK = installed_pack_path()
CAP_SECONDS, CAP_BYTES = 60, 3 * 2**30


def _limits():
    resource.setrlimit(resource.RLIMIT_AS, (CAP_BYTES, CAP_BYTES))


def rlseg(*argv, cwd=None):
    """``rlseg ARGV`` in a child process capped at 3 GB and 60 s: (exit code, stdout, stderr)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "rlseg_core.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=CAP_SECONDS,
        preexec_fn=_limits,
        env=env,
        cwd=cwd,
    )
    assert time.monotonic() - start < CAP_SECONDS
    return done.returncode, done.stdout, done.stderr


def one_line_error(code, err, *words):
    """A clean refusal: exit 2 and one line naming ``words`` (no traceback, no signal)."""
    lines = err.strip().splitlines()
    assert code == 2, err[-2000:]
    assert len(lines) == 1 and lines[0].startswith("rlseg: error: "), err[-2000:]
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture
def models(tmp_path):
    """A models folder with the pack's wall, floor, ceiling and chair models."""
    folder = tmp_path / "models"
    for name in ("wall", "floor", "ceiling", "chair"):
        shutil.copytree(PACK / name, folder / name)
    return folder


@pytest.fixture
def frame_files(tmp_path, sample_path):
    rgb, depth = tmp_path / "in.png", tmp_path / "in_depth.png"
    cv2.imwrite(str(rgb), cv2.imread(str(sample_path / "rgb" / "0060.jpg")))
    shutil.copy(sample_path / "depth" / "0060.png", depth)
    return rgb, depth


def _resign(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    for entry in manifest["files"].values():
        entry["sha256"] = sha256(folder / entry["file"])
    (folder / "manifest.json").write_text(json.dumps(manifest))


def _arrays(path):
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


# -- memory safety ---------------------------------------------------------------------------
def test_a_leaf_with_an_out_of_range_feature_is_refused_not_a_signal(models, frame_files, tmp_path):
    arrays = _arrays(models / "chair" / "unary.npz")
    leaf = arrays["left"] == np.arange(arrays["left"].shape[1])
    feature = arrays["feature"].copy()
    feature[leaf] = 10**6  # far past the row: the compiled walk would read outside it
    np.savez(models / "chair" / "unary.npz", **{**arrays, "feature": feature})
    _resign(models / "chair")
    rgb, depth = frame_files
    out = tmp_path / "out.png"
    code, _, err = rlseg(
        "segment", "--models", models, "--labels", "wall,floor,chair",
        "--rgb", rgb, "--depth", depth, "-o", out,
    )  # fmt: skip
    one_line_error(code, err, "unary.npz", "split features must lie in [0, 661)")
    assert not out.exists()


def test_the_compiled_walk_checks_feature_indices_itself():
    walk = native_walk()
    if walk is None:
        pytest.skip("the compiled walk was not built")
    X = np.zeros((3, 4))  # feature-major: 3 columns of 4 rows
    out = np.zeros(4)
    threshold, missing, leaf = np.zeros(1), np.zeros(1, np.uint8), np.array([1.0, 2.0])
    for feature, status in ((np.array([2], np.int64), 0), (np.array([3], np.int64), 1)):
        args = [X.ctypes.data, 4, 3, feature.ctypes.data, threshold.ctypes.data]
        args += [missing.ctypes.data, leaf.ctypes.data, 1, 1, 0.5, out.ctypes.data]
        assert walk(*args) == status
    # the valid call: 0 <= 0 goes left to the first leaf, plus the bias
    assert out.tolist() == [1.5] * 4


# -- hangs -----------------------------------------------------------------------------------
def test_huge_crf_weights_are_refused_and_the_cut_never_sees_infinity(
    models, frame_files, tmp_path
):
    manifest = json.loads((models / "chair" / "manifest.json").read_text())
    manifest["crf_weights"]["colour"] = 1e308
    (models / "chair" / "manifest.json").write_text(json.dumps(manifest))
    rgb, depth = frame_files
    code, _, err = rlseg(
        "segment", "--models", models, "--labels", "wall,floor,chair",
        "--rgb", rgb, "--depth", depth, "-o", tmp_path / "o.png",
    )  # fmt: skip
    one_line_error(code, err, "crf_weights", "within +-1e+06")
    graph = crf.RegionGraph(np.array([[0, 1]]), np.array([np.inf]), np.array([0.0]))
    with pytest.raises(ModelError, match="non-finite edge capacities"):
        crf.solve(np.array([0.5, 0.5]), graph, crf.CRFWeights(colour=1.0))
    # by hand: p = 0.9 and 0.2, no pairwise term: the first is object, the second not
    graph = crf.RegionGraph(np.array([[0, 1]]), np.array([1.0]), np.array([0.0]))
    assert crf.solve(np.array([0.9, 0.2]), graph, crf.CRFWeights()).tolist() == [True, False]


# -- cost out of proportion to the file ------------------------------------------------------
def _chain(nodes):
    """One tree that is a chain of ``nodes`` nodes: each inner node's right child is a leaf."""
    left, right = np.arange(nodes), np.arange(nodes)
    inner = np.arange(0, nodes - 2, 2)
    left[inner], right[inner] = inner + 2, inner + 1
    shape = (1, nodes)
    return dict(
        feature=np.zeros(shape, np.int32),
        threshold=np.zeros(shape),
        left=left[None].astype(np.int32),
        right=right[None].astype(np.int32),
        missing_left=np.zeros(shape, bool),
        value=np.where(np.isin(np.arange(nodes), inner), 0.0, 1.0)[None],
        bias=0.0,
        n_features=1,
    )


def test_tree_checks_are_linear_in_the_nodes():
    start = time.monotonic()
    with pytest.raises(ModelError, match="deeper than 64 levels"):
        TreeEnsemble(**_chain(64_001))
    # a chain of 64 levels is a valid tree; its walk ends on the deepest leaf
    e = TreeEnsemble(**_chain(129))
    assert e.depth == 64 and e.decision_function(np.array([[-1.0]])).tolist() == [1.0]
    assert time.monotonic() - start < 5


def test_a_tree_file_that_inflates_to_gigabytes_is_refused_unread(tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<f8", "fortran_order": False, "shape": (2**26,)}
        )
        with z.open("value.npy", "w", force_zip64=True) as member:
            member.write(header.getvalue())
            zeros = bytes(2**24)
            for _ in range(2**29 // len(zeros)):
                member.write(zeros)
    assert path.stat().st_size < 2**20
    start = time.monotonic()
    with pytest.raises(ModelError, match="member 'value' inflates to 5368"):
        TreeEnsemble.load(path)
    assert time.monotonic() - start < 5


def test_an_npy_header_declaring_a_huge_array_is_refused_before_allocation(tmp_path):
    path = tmp_path / "depth.npy"
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<u2", "fortran_order": False, "shape": (200_000, 200_000)}
        )
        f.write(bytes(1000))
    with pytest.raises(FrameError, match=r"declares an array of 80000000000 bytes"):
        read_depth(path)


def test_a_registry_of_nested_aliases_is_refused_from_its_events(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 12)]
    path = tmp_path / "registry.yaml"
    path.write_text("\n".join(lines) + "\n")
    start = time.monotonic()
    with pytest.raises(RegistryError, match=r"line 2: YAML alias \*a0"):
        load_config(path)
    assert time.monotonic() - start < 5


def test_a_sliver_of_a_frame_is_refused_from_its_header(tmp_path, sample_path):
    rgb, depth = tmp_path / "sliver.png", tmp_path / "sliver_depth.png"
    cv2.imwrite(str(rgb), np.zeros((240, 1, 3), np.uint8))
    cv2.imwrite(str(depth), np.full((240, 1), 2000, np.uint16))
    code, _, err = rlseg("segment", "--rgb", rgb, "--depth", depth, "-o", tmp_path / "o.png")
    one_line_error(code, err, "sliver.png", "1x240 pixels", "factor of 4")


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_manifest_that_is_no_regular_file_is_refused_without_reading(models, kind):
    manifest = models / "chair" / "manifest.json"
    manifest.unlink()
    if kind == "fifo":
        os.mkfifo(manifest)
    else:
        manifest.symlink_to("/dev/zero")
    code, _, err = rlseg("models", "list", "--models", models)
    one_line_error(code, err, "manifest.json", "is not a regular file")


# -- internal errors become one-line errors --------------------------------------------------
def test_overlong_numbers_in_policy_and_registry_files_are_refused(tmp_path, registry):
    policy = json.loads((PACK / "policies" / "bedroom.json").read_text())
    text = json.dumps(policy).replace('"seed": 0', '"seed": ' + "9" * 401)
    assert text != json.dumps(policy)
    (tmp_path / "p.json").write_text(text)
    with pytest.raises(ModelError, match="integer of 401 digits"):
        load_policy(tmp_path / "p.json", registry)
    (tmp_path / "q.json").write_text(json.dumps(policy).replace("0.", "1e400, 0.", 1))
    with pytest.raises(ModelError, match="overflows; every number must be finite"):
        load_policy(tmp_path / "q.json", registry)
    source = default_registry_path().read_text()
    big = source.replace("seed: 0", "seed: " + "7" * 5000, 1)
    assert big != source
    (tmp_path / "r.yaml").write_text(big)
    with pytest.raises(RegistryError, match="integer of more than 18 digits"):
        load_config(tmp_path / "r.yaml")


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("metrics", [1, 2], "key 'metrics' must be an object"),
        ("metrics", {"holdout_jaccard_crf": "high"}, "metrics.holdout_jaccard_crf"),
        ("segmenter", None, "key 'segmenter' must be a name"),
        ("class_id", "5", "key 'class_id' must be an integer"),
    ],
)
def test_models_list_names_a_manifest_field_of_the_wrong_type(models, capsys, field, value, words):
    path = models / "chair" / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest[field] = value
    path.write_text(json.dumps(manifest))
    code = main(["models", "list", "--models", str(models)])
    err = capsys.readouterr().err
    one_line_error(code, err, "chair/manifest.json", words)


def test_a_pack_without_its_frame_count_is_refused(tmp_path, capsys):
    folder = tmp_path / "pack"
    shutil.copytree(PACK / "chair", folder / "chair")
    pack = json.loads((PACK / "pack.json").read_text())
    del pack["train_frames"]
    (folder / "pack.json").write_text(json.dumps(pack))
    code = main(["models", "list", "--models", str(folder)])
    one_line_error(code, capsys.readouterr().err, "pack.json", "key 'train_frames'")


def test_a_corrupt_cache_entry_is_refused_on_load_and_recomputed_by_features(
    tmp_path, registry, sample, capsys
):
    cache = FeatureCache(tmp_path / "cache", make_extractor(registry))
    subset = sample.subset(ids=["0003"])
    assert cache.fill(subset, progress=False) == 1
    path = next(cache.folder.glob("*.npz"))
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(64)  # inside a deflate stream: zlib's error, or a bad CRC
    path.write_bytes(bytes(data))
    with pytest.raises(CacheError, match="corrupt feature-cache entry"):
        cache.load(path.stem)
    with pytest.warns(RuntimeWarning, match="corrupt feature-cache entry .*; recomputed"):
        assert cache.fill(subset, progress=False) == 1
    assert cache.load(path.stem).frame_id == "0003"


# -- data loss -------------------------------------------------------------------------------
def test_a_stray_legend_never_lets_a_run_replace_its_input(models, frame_files, tmp_path):
    rgb, depth = frame_files
    before = rgb.read_bytes()
    (tmp_path / "in_legend.json").write_text("{}")
    code, _, err = rlseg(
        "segment", "--models", models, "--labels", "wall,floor,chair",
        "--rgb", rgb, "--depth", depth, "-o", rgb,
    )  # fmt: skip
    one_line_error(code, err, "in.png", "is no label map")
    assert rgb.read_bytes() == before


def test_a_failed_write_leaves_none_of_a_frames_outputs(monkeypatch, frame_files, tmp_path):
    from rlseg_core.io import label_images

    rgb = read_rgb(frame_files[0])
    label = np.zeros(rgb.shape[:2], np.uint8)
    label[:, :100] = 1
    names = ["wall", "floor"]
    out = tmp_path / "map.png"
    saves = []
    real_save = Image.Image.save

    def full_disk(self, fp, *args, **kwargs):
        saves.append(fp)
        if len(saves) == 2:
            raise OSError(28, "No space left on device")
        return real_save(self, fp, *args, **kwargs)

    monkeypatch.setattr(Image.Image, "save", full_disk)
    with pytest.raises(OSError, match="No space left"):
        label_images.write_label_png(out, label, rgb, names)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.png", "in_depth.png"]
    monkeypatch.setattr(Image.Image, "save", real_save)
    label_images.check_overwritable([out])
    label_images.write_label_png(out, label, rgb, names)
    assert is_label_map_png(out) and is_label_map_png(tmp_path / "map_overlay.png")
    assert np.array_equal(np.array(Image.open(out)), label)
    label_images.check_overwritable([out])  # the run's own files may be replaced
    assert not is_label_map_png(frame_files[0])


# -- silently wrong results ------------------------------------------------------------------
def test_depth_in_centimetres_is_refused_with_the_fix_named(tmp_path, sample_path):
    millimetres = cv2.imread(str(sample_path / "depth" / "0060.png"), cv2.IMREAD_UNCHANGED)
    path = tmp_path / "cm.png"
    cv2.imwrite(str(path), (millimetres // 10).astype(np.uint16))
    with pytest.raises(
        FrameError, match=r"cm\.png: 99% of the depth .* --depth-scale 100 \(depth_scale=100 in"
    ):
        read_depth(path)
    metres = read_depth(path, depth_scale=100)
    expected = (millimetres // 10).astype(np.float32) / 100
    assert np.allclose(metres, np.where(expected > 0, expected, np.nan), equal_nan=True)


def _with_exif_orientation(rgb_path, out, orientation):
    image = Image.open(rgb_path).convert("RGB")
    exif = Image.Exif()
    exif[0x0112] = orientation
    image.save(out, format="JPEG", quality=95, exif=exif.tobytes())


def test_exif_orientation_is_ignored_and_warned_of(tmp_path, frame_files):
    square = tmp_path / "square.png"
    cv2.imwrite(str(square), cv2.imread(str(frame_files[0]))[:, :240])
    plain, turned = tmp_path / "plain.jpg", tmp_path / "turned.jpg"
    _with_exif_orientation(square, plain, 1)
    _with_exif_orientation(square, turned, 6)  # "rotate 90 degrees" to a viewer
    reference = read_rgb(plain)
    with pytest.warns(RuntimeWarning, match=r"turned\.jpg: EXIF orientation 6 ignored"):
        as_stored = read_rgb(turned)
    assert np.array_equal(as_stored, reference)


def test_a_damaged_jpeg_is_warned_of_and_trailing_bytes_are_accepted(tmp_path, frame_files):
    good = tmp_path / "good.jpg"
    Image.open(frame_files[0]).save(good, format="JPEG", quality=92)
    data = good.read_bytes()
    damaged = tmp_path / "damaged.jpg"
    damaged.write_bytes(data[:8000] + bytes(2000) + data[10000:])
    with pytest.warns(RuntimeWarning, match=r"damaged\.jpg: the rgb image is damaged \(Corrupt"):
        read_rgb(damaged)
    trailing = tmp_path / "trailing.jpg"
    trailing.write_bytes(data + b"\x00 appended by a camera app" * 4)
    assert np.array_equal(read_rgb(trailing), read_rgb(good))


# -- terminal escapes ------------------------------------------------------------------------
def test_names_from_files_are_printed_escaped_and_cut(models, capsys):
    path = models / "chair" / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["segmenter"] = "boosted_crf\x1b[2J\nnext"
    path.write_text(json.dumps(manifest))
    assert main(["models", "list", "--models", str(models)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "boosted_crf\\x1b[2J\\nnext" in out
    code = main(["segment", "--models", str(models), "--labels", "x" * 200_000, "-o", "o.png"])
    err = capsys.readouterr().err
    assert code == 2 and len(err) < 2100 and "(200" in err and "characters in all)" in err
    assert printable("a\tb\x07") == "a\\tb\\x07"


# -- leftovers -------------------------------------------------------------------------------
def test_stores_left_by_killed_runs_are_removed(tmp_path):
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], stdout=-1)
    dead = int(done.stdout)
    host = socket.gethostname()
    abandoned = tmp_path / f".train-frames-{host}-{dead}-abcd"
    running = tmp_path / f".train-frames-{host}-{os.getpid()}-efgh"
    elsewhere = tmp_path / f".train-frames-otherhost-{dead}-ijkl"
    for folder in (abandoned, running, elsewhere):
        folder.mkdir()
    assert frame_store.remove_abandoned(tmp_path) == [abandoned]
    assert not abandoned.exists() and running.exists() and elsewhere.exists()


# -- the command on damaged files --------------------------------------------------------------
@pytest.mark.parametrize("which", ["unary", "rgb", "depth"])
def test_segment_on_damaged_files_ends_with_a_map_or_one_error(
    models, frame_files, tmp_path, which
):
    from helpers import damaged

    rgb, depth = frame_files
    target = {"unary": models / "chair" / "unary.npz", "rgb": rgb, "depth": depth}[which]
    valid = target.read_bytes()
    rng = np.random.default_rng(len(which))
    for k in range(2):
        target.write_bytes(damaged(valid, rng))
        if which == "unary":
            _resign(models / "chair")  # as a stranger would ship it: the hashes match
        out = tmp_path / f"out{k}.png"
        code, _, err = rlseg(
            "segment", "--models", models, "--labels", "wall,floor,chair",
            "--rgb", rgb, "--depth", depth, "-o", out,
        )  # fmt: skip
        lines = [line for line in err.strip().splitlines() if "warning" not in line]
        if code == 0:
            assert is_label_map_png(out) and not lines, err[-2000:]
        else:
            one_line_error(code, "\n".join(lines), str(target.name))
