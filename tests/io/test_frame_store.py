"""The shared training-frame store: the same frames as the cache gives, a path in every job."""

import pickle
import re

import numpy as np
import pytest

from rlseg_core.errors import CacheError
from rlseg_core.regions.frame_store import EDGE_ARRAYS, REGION_ARRAYS, FrameStore, release_pages
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter
from rlseg_core.segmenter.examples import cooccurrence
from rlseg_core.segmenter.loading import make_segmenter
from rlseg_core.training.categories import shared_input_rows


def test_store_gives_back_the_frames_and_pickles_as_a_path(tmp_path, train_features):
    with FrameStore.temporary(train_features, tmp_path) as store:
        assert len(store) == len(train_features)
        sent = pickle.dumps(store)
        assert len(sent) < 500  # a job receives the folder, not the arrays
        received = pickle.loads(sent)
        for original, stored in zip(train_features, received, strict=True):
            assert (stored.frame_id, stored.scene, stored.content_key, stored.config_hash) == (
                original.frame_id,
                original.scene,
                original.content_key,
                original.config_hash,
            )
            for name in REGION_ARRAYS + EDGE_ARRAYS + ("up",):
                assert np.array_equal(getattr(stored, name), getattr(original, name)), name
            assert not stored.X.flags.writeable
        folder = store.folder
        assert folder.parent == tmp_path
    assert not folder.exists()  # removed after the block


def test_released_pages_leave_the_resident_set_and_read_back_the_same(tmp_path, train_features):
    psutil = pytest.importorskip("psutil")

    def resident_mb(path):
        maps = psutil.Process().memory_maps(grouped=True)
        return sum(m.rss for m in maps if m.path == str(path)) / 2**20

    assert release_pages(train_features) == 0  # frames held in memory: nothing to release
    with FrameStore.temporary(train_features, tmp_path) as store:
        frames = list(store)
        total = sum(float(f.X.sum()) for f in frames)  # every page of X read
        assert resident_mb(store.folder / "X.npy") > 1
        assert release_pages(frames) == len(REGION_ARRAYS + EDGE_ARRAYS)
        assert resident_mb(store.folder / "X.npy") == 0
        assert sum(float(f.X.sum()) for f in frames) == total


def test_training_from_the_store_equals_training_from_the_frames(
    tmp_path, registry, cache, train_features, test_features
):
    names = cache.extractor.feature_names
    cooc = cooccurrence(train_features, 40)

    def fit(frames):
        return BoostedCRFSegmenter(registry.category("floor"), names, n_estimators=10).fit(
            frames, cooc
        )

    direct = fit(train_features)
    with FrameStore.temporary(train_features, tmp_path) as store:
        stored = fit(store)
    assert stored.crf_weights_ == direct.crf_weights_ and stored.sigmoid_ == direct.sigmoid_
    for f in test_features[:4]:
        assert np.array_equal(stored.segment(f)[0], direct.segment(f)[0])


def test_stored_rows_are_computed_once_and_read_by_the_segmenters(
    tmp_path, registry, cache, train_features
):
    names = cache.extractor.feature_names
    chair, pillow = (
        make_segmenter(registry, n, names) for n in ("chair", "pillow")
    )  # the same columns and context: the same input rows
    key, rows_of = chair.input_rows
    assert pillow.input_rows[0] == key
    assert list(shared_input_rows([chair, pillow])) == [key]
    assert shared_input_rows([chair]) == {}  # read by one model: nothing to share
    calls = []

    def counted(frame):
        calls.append(frame.frame_id)
        return rows_of(frame)

    with FrameStore.temporary(train_features, tmp_path, {key: counted}) as store:
        assert calls == [f.frame_id for f in train_features]
        frames = list(pickle.loads(pickle.dumps(store)))
        for original, stored in zip(train_features, frames, strict=True):
            rows = stored.design_rows[key]
            assert rows.dtype == np.float32 and not rows.flags.writeable
            assert np.array_equal(rows, rows_of(original))
            assert pillow.design(stored) is rows  # read, not computed again
        assert release_pages(frames) == len(REGION_ARRAYS + EDGE_ARRAYS) + 1


def test_stored_rows_of_the_wrong_shape_are_refused(tmp_path, train_features):
    first = train_features[0]

    def one_row_short(frame):
        return np.zeros((frame.n_regions - 1, 3))

    def wider_later(frame):
        return np.zeros((frame.n_regions, 3 if frame is first else 4))

    for rows_of, where in ((one_row_short, first), (wider_later, train_features[1])):
        with pytest.raises(
            CacheError, match=re.escape(f"rows 'k' of frame {where.frame_id}: shape")
        ):
            with FrameStore.temporary(train_features[:2], tmp_path, {"k": rows_of}):
                pass
    assert not list(tmp_path.iterdir())  # nothing left behind


def test_a_worker_that_cannot_read_the_store_says_so(tmp_path, train_features):
    with FrameStore.temporary(train_features[:2], tmp_path) as store:
        sent = pickle.dumps(store)
    with pytest.raises(CacheError, match="not reachable from this worker.*shared folder"):
        pickle.loads(sent)


def test_a_worker_without_the_cache_or_models_folder_says_so(tmp_path, registry, cache, sample):
    from rlseg_core.regions.cache import _ExtractInto
    from rlseg_core.segmenter.loading import make_segmenter
    from rlseg_core.training.categories import _TrainOne

    job = _TrainOne(tmp_path / "not-mounted", [], None, cache.extractor.feature_hash, 1, False)
    model = make_segmenter(registry, "chair", cache.extractor.feature_names)
    with pytest.raises(CacheError, match="not-mounted: the models folder is not reachable"):
        job(model)
    elsewhere = type(cache).__new__(type(cache))
    elsewhere.extractor, elsewhere.folder = cache.extractor, tmp_path / "no-cache"
    with pytest.raises(CacheError, match="no-cache: the feature cache is not reachable"):
        _ExtractInto(elsewhere, sample)(0)


def test_store_refuses_unlabelled_frames(tmp_path, test_features):
    from dataclasses import replace

    with pytest.raises(CacheError, match="labelled frames"):
        with FrameStore.temporary([replace(test_features[0], label_hist=None)], tmp_path):
            pass


def test_training_frames_load_without_their_region_maps(cache, sample, train_features):
    train = sample.subset("train")
    light = cache.load_all(train, progress=False, region_maps=False)
    for full, frame in zip(train_features, light, strict=True):
        assert frame.regions.shape == (0, 0) and full.regions.shape == (240, 320)
        for name in REGION_ARRAYS + EDGE_ARRAYS + ("up",):
            assert np.array_equal(getattr(frame, name), getattr(full, name)), name
