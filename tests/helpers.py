"""Helpers shared by the test modules: copies of the bundled sample, test registries, plugin
installs."""

import os
from pathlib import Path

import h5py
import numpy as np
import yaml

from rlseg_core.config.registry import default_registry_path
from rlseg_core.regions.features import FrameFeatures

#: Boosting rounds of the test registries: tests check what training does, not how well the
#: built-in 300 rounds fit, and on the sample's 24 frames most of a fit's time is spent per tree.
TEST_ROUNDS = 40

#: The categories of the ``scene_models`` fixture (trained with the built-in settings): the
#: background and four living-room objects.
SCENE_MODEL_CATEGORIES = ["wall", "floor", "ceiling", "sofa", "table", "chair", "pillow"]


#: The paper's example selection: regions more than 80% the class, one negative per positive
#: from the frames holding the class (the tests of example drawing use it).
PAPER_EXAMPLES = dict(
    positive_fraction=0.8,
    negative_ratio=1.0,
    min_negatives=0,
    max_positives=None,
    negative_frames="with_class",
)


def paper_pairs(frames, class_id, cooc, rng, **selection):
    """:func:`~rlseg_core.segmenter.examples.example_pairs` drawn with :data:`PAPER_EXAMPLES`
    updated by ``selection``."""
    from rlseg_core.segmenter.examples import example_pairs

    return example_pairs(frames, class_id, cooc, rng, **{**PAPER_EXAMPLES, **selection})


def region_examples(frames, class_id, cooc, rng, design=None, dtype=np.float32, **selection):
    """``(X, y)`` of :func:`paper_pairs`."""
    return paper_pairs(frames, class_id, cooc, rng, **selection).examples(frames, design, dtype)


def registry_file(folder: Path, keep=None, scenes=None, drop=(), rounds=TEST_ROUNDS) -> Path:
    """The built-in registry with ``rounds`` boosting rounds (None: the built-in ones), cut to
    the categories ``keep`` and the ``scenes`` if given and without the categories ``drop``,
    written to ``folder/registry.yaml``."""
    data = yaml.safe_load(default_registry_path().read_text())
    if rounds is not None:
        data["defaults"]["segmenter_params"]["n_estimators"] = rounds
    data["categories"] = {
        k: v for k, v in data["categories"].items() if (keep is None or k in keep) and k not in drop
    }
    if scenes is not None:
        data["scenes"] = scenes
    path = folder / "registry.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def copy_sample(sample_path, tmp_path, frames=("0003", "0060"), rename=None):
    """A NYUv2 folder under ``tmp_path`` holding ``frames`` of the sample (ids mapped by
    ``rename``)."""
    rename = rename or {}
    dst = tmp_path / "nyu"
    for sub in ("rgb", "depth", "label40"):
        (dst / sub).mkdir(parents=True)
    for name in ("intrinsics.json", "classes40.txt"):
        (dst / name).write_bytes((sample_path / name).read_bytes())
    lines = ["index,split,scene"]
    for fid in frames:
        new = rename.get(fid, fid)
        for sub, ext in (("rgb", "jpg"), ("depth", "png"), ("label40", "png")):
            (dst / sub / f"{new}.{ext}").write_bytes(
                (sample_path / sub / f"{fid}.{ext}").read_bytes()
            )
        lines.append(f"{int(new)},train,")
    (dst / "frames.csv").write_text("\n".join(lines) + "\n")
    return dst


def install_plugin(folder: Path, module: str, source: str, distribution: str, version: str) -> dict:
    """Install a plugin module as a distribution with an ``rlseg`` entry point under ``folder``;
    returns the environment that makes a subprocess see it."""
    (folder / f"{module}.py").write_text(source)
    info = folder / f"{distribution.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {distribution}\nVersion: {version}\n"
    )
    (info / "entry_points.txt").write_text(f"[rlseg]\n{module.removeprefix('rlseg_')} = {module}\n")
    paths = [
        str(folder),
        str(Path(__file__).resolve().parent.parent),
        os.environ.get("PYTHONPATH", ""),
    ]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}


def chain_features(gt, sizes=None, frame_id="f"):
    """Regions 0..R-1 in a row (one pixel row each column block), with ground-truth class per
    region."""
    gt = np.asarray(gt)
    r = gt.size
    sizes = np.full(r, 100) if sizes is None else np.asarray(sizes)
    hist = np.zeros((r, 41), np.int32)
    hist[np.arange(r), gt] = sizes
    edges = np.stack([np.arange(r - 1), np.arange(1, r)], 1).astype(np.int32)
    return FrameFeatures(
        frame_id,
        "h",
        np.arange(r, dtype=np.int32)[None, :],
        np.zeros(r, np.uint8),
        edges,
        np.ones(r - 1, np.int32),
        np.zeros((r, 1), np.float32),
        sizes.astype(np.int32),
        np.zeros((r, 3), np.float32),
        np.zeros((r, 3), np.float32),
        np.array([0, -1.0, 0]),
        hist,
    )


def mask(r, idx):
    m = np.zeros(r, bool)
    m[list(idx)] = True
    return m


def write_official_mat(path, frames, n_raw_classes=5):
    """A small file laid out like nyu_depth_v2_labeled.mat as h5py sees MATLAB v7.3 arrays."""
    rng = np.random.default_rng(0)
    h, w = frames
    images = rng.integers(0, 255, (3, 3, w, h), dtype=np.uint8)  # (N, 3, W, H)
    depths = rng.uniform(1, 4, (3, w, h)).astype(np.float32)
    labels = rng.integers(0, n_raw_classes + 1, (3, w, h)).astype(np.uint16)
    with h5py.File(path, "w") as f:
        f["images"], f["depths"], f["labels"] = images, depths, labels
        refs = []
        for k, name in enumerate(["kitchen", "bedroom", "office"]):
            ds = f.create_dataset(
                f"#refs#/s{k}", data=np.array([[ord(c)] for c in name], np.uint16)
            )
            refs.append(ds.ref)
        f.create_dataset("sceneTypes", data=np.array([refs], dtype=h5py.ref_dtype))
    return images, depths, labels


def frame_args(sample_path, frame_id="0060"):
    """``--rgb`` and ``--depth`` of one frame of the bundled sample, as CLI arguments."""
    return [
        "--rgb",
        str(sample_path / "rgb" / f"{frame_id}.jpg"),
        "--depth",
        str(sample_path / "depth" / f"{frame_id}.png"),
    ]


def damaged(data: bytes, rng) -> bytes:
    """``data`` with one of: a run of random bytes written over it, a cut, bytes appended, or a
    run of bytes removed."""
    data = bytearray(data)
    at = int(rng.integers(len(data)))
    kind = rng.integers(4)
    if kind == 0:
        n = int(rng.integers(1, 64))
        data[at : at + n] = rng.integers(0, 256, min(n, len(data) - at), dtype=np.uint8).tobytes()
    elif kind == 1:
        del data[at:]
    elif kind == 2:
        data += rng.integers(0, 256, int(rng.integers(1, 512)), dtype=np.uint8).tobytes()
    else:
        del data[at : at + int(rng.integers(1, 256))]
    return bytes(data)
