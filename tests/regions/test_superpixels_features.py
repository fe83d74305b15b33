import warnings

import numpy as np
import pytest

from rlseg_core.errors import FrameError, RlsegError
from rlseg_core.geometry.gravity import compute_geometry
from rlseg_core.geometry.planes import find_planes
from rlseg_core.io.frame import RGBDFrame
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.regions.superpixels import PLANE, _dense_ids, region_adjacency


def achievable_accuracy(regions, label):
    lab = label.ravel().astype(np.int64)
    reg = regions.ravel().astype(np.int64)
    hist = np.bincount(reg * 41 + lab, minlength=(reg.max() + 1) * 41).reshape(-1, 41)
    hist[:, 0] = 0
    pred = hist.argmax(1)[reg]
    m = lab > 0
    return (pred[m] == lab[m]).mean()


def test_gravity_points_up_on_real_frames(sample):
    frame = sample.frame("0060")
    g = compute_geometry(frame)
    assert g.up_source == "surfaces"
    assert g.up @ np.array([0, -1, 0]) > np.cos(np.radians(30))
    floor = frame.label == 2
    assert np.nanmedian(g.height[floor]) < 0.15 < np.nanmedian(g.height[frame.label == 1])


def test_variegated_superpixels_on_real_frames(registry, sample):
    extractor = make_extractor(registry)
    accs = []
    for fid in ("0060", "0154", "1201"):
        frame = sample.frame(fid)
        _, sp = extractor.superpixels(frame)
        assert set(np.unique(sp.labels)) == set(range(sp.n_regions))
        assert (sp.kinds == PLANE).any(), "real indoor frames have dominant planes"
        assert np.all(sp.edges[:, 0] < sp.edges[:, 1]) and len(sp.edges) == len(
            np.unique(sp.edges, axis=0)
        )
        accs.append(achievable_accuracy(sp.labels, frame.label))
    assert np.mean(accs) > 0.88


@pytest.mark.parametrize("low, high", [(0, 500), (0, 5), (-3, 40), (0, 10**9)])
def test_dense_ids_equal_np_unique(low, high):
    labels = np.random.default_rng(high).integers(low, high, 3000)
    uniq, inverse = _dense_ids(labels)
    expected_uniq, expected_inverse = np.unique(labels, return_inverse=True)
    assert np.array_equal(uniq, expected_uniq) and np.array_equal(inverse, expected_inverse)


def test_region_adjacency_counts_shared_boundary():
    labels = np.array([[0, 0, 1], [0, 0, 1], [2, 2, 1]])
    edges, boundary = region_adjacency(labels, 3)
    assert edges.tolist() == [[0, 1], [0, 2], [1, 2]]
    assert boundary.tolist() == [2, 2, 1]


def test_same_frame_and_seed_give_identical_regions_and_features(registry, sample):
    frame = sample.frame("0154")
    a, b = make_extractor(registry).extract(frame), make_extractor(registry).extract(frame)
    assert np.array_equal(a.regions, b.regions) and np.array_equal(a.X, b.X)
    c = make_extractor(registry, seed=5).extract(frame)
    assert make_extractor(registry, seed=5).config_hash != make_extractor(registry).config_hash
    assert c.X.shape[1] == a.X.shape[1]


def test_feature_schema(registry, train_features, cache):
    names = cache.extractor.feature_names
    assert len(names) == len(set(names)) == train_features[0].X.shape[1]
    assert sum(n.startswith("texture.") for n in names) == 240
    assert {
        "geometry.height",
        "geometry.angle_to_up",
        "perspective.vp_entropy",
        "colour.hue0",
    } <= set(names)
    for f in train_features:
        assert np.isfinite(f.X).all()
        assert f.label_hist.sum() == f.regions.size


def test_cache_is_reused_and_keyed_by_config(tmp_path, registry, sample):
    subset = sample.subset(ids=["0003", "0060"])
    cache = FeatureCache(tmp_path, make_extractor(registry))
    assert cache.fill(subset, progress=False) == 2
    assert cache.fill(subset, progress=False) == 0
    other = FeatureCache(tmp_path, make_extractor(registry, superpixelizer="slic"))
    assert other.folder != cache.folder and other.fill(subset, progress=False) == 2
    cache.path("0003").write_bytes(b"not a zip")
    with pytest.raises(RlsegError, match=r"0003\.npz: corrupt feature-cache entry"):
        cache.load("0003")
    # a frame where its content key belongs, or a key that is a path, is named as such
    frame = subset[0]
    with pytest.raises(RlsegError, match=r"content key.*got RGBDFrame; FeatureCache\.get\(frame\)"):
        cache.load(frame)
    for key in ("../0003", "", "a\\b"):
        with pytest.raises(RlsegError, match="a feature-cache key is a frame's content key"):
            cache.path(key)
    assert cache.load(frame.content_hash, frame.frame_id).frame_id == "0003"


def frame_with(sample, **changes):
    f = sample.frame("0060")
    fields = dict(rgb=f.rgb, depth=f.depth, intrinsics=f.intrinsics, label=f.label, frame_id="x")
    fields.update(changes)
    return RGBDFrame(**fields)


def test_all_missing_depth_falls_back_to_slic_with_warning(registry, sample):
    with pytest.warns(RuntimeWarning) as caught:
        frame = frame_with(sample, depth=np.full((240, 320), np.nan, np.float32))
        features = make_extractor(registry).extract(frame)
    messages = [str(w.message) for w in caught]
    assert any("depth holds no valid value" in m for m in messages)
    assert any("too little valid depth for planes; using SLIC only" in m for m in messages)
    assert any("no floor or wall surfaces found to estimate gravity" in m for m in messages)
    assert (features.kinds != PLANE).all() and np.isfinite(features.X).all()


def test_constant_depth_is_one_fronto_parallel_plane(registry, sample):
    frame = frame_with(sample, depth=np.full((240, 320), 2.0, np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no floor/wall: camera up is used
        features = make_extractor(registry).extract(frame)
    assert (features.kinds == PLANE).mean() > 0.5
    assert np.isfinite(features.X).all()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        planes = find_planes(compute_geometry(frame), np.random.default_rng(0))
    assert len(planes) == 1
    plane, support = planes[0]
    normal = plane[:3] / np.linalg.norm(plane[:3])
    assert np.degrees(np.arccos(abs(normal[2]))) < 3.0  # facing the camera: along its optical axis
    assert abs(plane[3] / np.linalg.norm(plane[:3])) == pytest.approx(2.0, abs=0.05)  # 2 m away
    assert support.mean() > 0.9


def test_frame_smaller_than_the_slic_grid(registry, sample):
    f = sample.frame("0060")
    tiny = RGBDFrame(
        f.rgb[:20, :20].copy(),
        f.depth[:20, :20].copy(),
        f.intrinsics,
        frame_id="tiny",
        source="tiny.png",
    )
    with (
        pytest.warns(RuntimeWarning, match="tiny.png: no floor or wall surfaces found"),
        pytest.raises(
            FrameError, match=r"tiny\.png: frame of 20x20 pixels is too small for 400 SLIC segments"
        ),
    ):
        make_extractor(registry).extract(tiny)


def test_normals_face_the_camera(sample):
    g = compute_geometry(sample.frame("0154"))
    towards = np.sum(g.normals * g.points, axis=-1)[g.valid]
    assert g.valid.mean() > 0.9 and (towards <= 0).all()


def test_normal_arithmetic_equals_numpys_cross_and_sum(sample):
    from rlseg_core.geometry.gravity import backproject
    from rlseg_core.geometry.vectors import cross, dot

    frame = sample.frame("0154")
    points = backproject(frame.depth, frame.intrinsics)
    shifted = np.roll(points, 3, axis=1)
    np.testing.assert_array_equal(cross(points, shifted), np.cross(points, shifted))
    np.testing.assert_array_equal(dot(points, shifted), np.sum(points * shifted, axis=-1))
    np.testing.assert_array_equal(np.sqrt(dot(points, points)), np.linalg.norm(points, axis=-1))


@pytest.mark.parametrize("n_regions", [3, 400, 5000])  # pair codes counted, or sorted
def test_region_adjacency_equals_unique_pairs_of_neighbouring_pixels(n_regions):
    labels = np.random.default_rng(n_regions).integers(0, n_regions, (60, 80))
    labels = np.unique(labels, return_inverse=True)[1].reshape(labels.shape)  # dense
    n = int(labels.max()) + 1
    pairs = [
        (min(p, q), max(p, q))
        for p, q in zip(
            np.r_[labels[:, :-1].ravel(), labels[:-1].ravel()],
            np.r_[labels[:, 1:].ravel(), labels[1:].ravel()],
            strict=True,
        )
        if p != q
    ]
    expected, counts = np.unique(np.array(pairs), axis=0, return_counts=True)
    edges, boundary = region_adjacency(labels, n)
    assert np.array_equal(edges, expected) and np.array_equal(boundary, counts)
