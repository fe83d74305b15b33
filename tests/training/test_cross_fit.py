"""Cross-fitted observations on the bundled sample: seeded folds, models that never saw the
frames they observe, reuse of up-to-date fold models, categories a fold cannot train."""

import json

import pytest

from rlseg_core.errors import ParameterError
from rlseg_core.segmenter.loading import training_fingerprint
from rlseg_core.training.cross_fit import (
    cross_fitted_observations,
    kfold_frames,
    observing_all,
)

pytestmark = pytest.mark.slow  # trains two categories per fold on the sample


def test_kfold_frames_partition_the_frames_in_order_and_follow_the_seed(train_features):
    splits = kfold_frames(train_features, 3, seed=0)
    ids = [f.frame_id for f in train_features]
    held = [[f.frame_id for f in h] for _, h in splits]
    assert sorted(i for part in held for i in part) == sorted(ids)
    for (fit, held_out), part in zip(splits, held, strict=True):
        assert {f.frame_id for f in fit}.isdisjoint(part)
        assert len(fit) + len(held_out) == len(ids)
        assert [f.frame_id for f in fit] == [i for i in ids if i not in part]
        assert part == [i for i in ids if i in part]
    again = [[f.frame_id for f in h] for _, h in kfold_frames(train_features, 3, seed=0)]
    other = [[f.frame_id for f in h] for _, h in kfold_frames(train_features, 3, seed=1)]
    assert again == held and other != held
    with pytest.raises(ParameterError, match="cannot make 1 folds of 24 frames"):
        kfold_frames(train_features, 1)


def test_each_frame_is_observed_by_models_trained_without_it(
    tmp_path, light_registry, cache, train_features
):
    registry = light_registry
    bed = registry.category("bed").class_id
    with_bed = [f for f in train_features if f.label_hist[:, bed].sum() > 0]
    without_bed = [f for f in train_features if f.label_hist[:, bed].sum() == 0]
    assert with_bed and without_bed
    # the second split's fitting frames hold no bed: bed cannot be trained there
    splits = [(without_bed, with_bed), (with_bed, without_bed)]
    names = ["wall", "bed"]
    obs = cross_fitted_observations(registry, cache, splits, names, tmp_path)
    assert [o.features.frame_id for o in obs] == [f.frame_id for f in with_bed + without_bed]
    for k, (fit, _) in enumerate(splits):
        manifest = json.loads((tmp_path / f"fold{k}" / "wall" / "manifest.json").read_text())
        assert manifest["training_fingerprint"] == training_fingerprint(fit)
    assert not (tmp_path / "fold0" / "bed").exists() and (tmp_path / "fold1" / "bed").is_dir()
    assert all(set(o.masks) == {"wall"} for o in obs[: len(with_bed)])
    assert all(set(o.masks) == {"wall", "bed"} for o in obs[len(with_bed) :])
    assert observing_all(obs, names) == obs[len(with_bed) :]

    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*.npz")}
    again = cross_fitted_observations(
        registry, cache, splits, names, tmp_path, read_only=True, progress=False
    )
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*.npz")} == stamps
    for a, b in zip(obs, again, strict=True):
        assert all((a.masks[n] == b.masks[n]).all() for n in a.masks)
