"""Building a model pack on the bundled sample: categories, scene policies, the manifest, and
runs that use them without naming a models folder or a policy."""

import json

import pytest

from rlseg_core.cli import main
from rlseg_core.config.registry import Registry
from rlseg_core.pipeline import RunOptions, prepare_run
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.segmenter.pack import read_pack
from rlseg_core.training.pack import build_pack

pytestmark = pytest.mark.slow  # trains six categories on the sample


@pytest.fixture(scope="module")
def pack(tmp_path_factory, small_registry, sample):
    out = tmp_path_factory.mktemp("pack")
    cache = tmp_path_factory.mktemp("pack_cache")
    manifest = build_pack(Registry(small_registry), sample, out, cache_dir=cache)
    return out, manifest


def test_pack_manifest_records_data_features_and_scores(pack, sample, small_registry, tmp_path):
    out, manifest = pack
    info = read_pack(out)
    assert info.manifest == manifest
    assert manifest["train_frames"] == len(sample.subset("train"))
    assert manifest["data"] == "<bundled NYUv2 sample>" and len(manifest["data_fingerprint"]) == 16
    train = sample.subset("train")
    assert manifest["train_frame_keys"] == sorted(f.content_hash for f in train)
    both = sample.subset(ids=["0003", "0060"])  # a train frame and a test frame
    cache = FeatureCache(tmp_path, make_extractor(Registry(small_registry)))
    assert info.trained_on(cache.load_all(both, progress=False)) == ["0003"]
    assert set(manifest["categories"]) == {"wall", "floor", "ceiling", "bed", "pillow", "chair"}
    assert manifest["policies"] == {"bedroom": "policies/bedroom.json"}
    # the policies learn from each train frame as the models of the other fold see it
    assert manifest["policy_frames"] == "cross-fitted" and manifest["cross_fit_folds"] == 2
    for k in (0, 1):
        fold = out / ".fold-models" / f"fold{k}"
        assert {p.name for p in fold.iterdir() if (p / "manifest.json").is_file()} <= set(
            manifest["categories"]
        )
    assert info.class_frames["wall"] >= info.class_frames["bed"] > 0
    policy = json.loads((out / "policies" / "bedroom.json").read_text())
    assert policy["policy"] == "lspi" and policy["actions"] == ["bed", "pillow", "chair"]


def test_a_scene_plays_the_packs_learned_policy_and_labels_the_frequency_order(
    pack, small_registry
):
    out, manifest = pack
    registry = Registry(small_registry)
    scene = prepare_run(RunOptions(out, scene="bedroom"), registry)
    assert scene.policy.name == "lspi" and scene.played.actions == ["bed", "pillow", "chair"]
    subset = prepare_run(RunOptions(out, labels="chair,wall,pillow,bed"), registry)
    frames = {n: manifest["categories"][n]["frames_with_class"] for n in ("chair", "pillow", "bed")}
    expected = sorted(frames, key=lambda n: -frames[n])
    assert subset.policy.name == "fixed"
    assert subset.scenario.background == ["wall"] and subset.scenario.actions == expected


def test_a_scenes_policy_file_is_read_once_and_only_when_it_is_asked_for(
    pack, small_registry, monkeypatch
):
    from rlseg_core.combine import policy
    from rlseg_core.pipeline import run

    out, _ = pack
    registry = Registry(small_registry)
    reads, original = [], policy.load_policy

    def counted(path, *args, **kwargs):
        reads.append(path)
        return original(path, *args, **kwargs)

    monkeypatch.setattr(run, "load_policy", counted)
    monkeypatch.setattr(policy, "load_policy", counted)
    chosen = prepare_run(RunOptions(out, scene="bedroom", policy="lspi"), registry)
    assert chosen.policy.name == "lspi"
    assert reads == [out / "policies" / "bedroom.json"]
    reads.clear()
    chosen = prepare_run(RunOptions(out, scene="bedroom", policy="fixed"), registry)
    assert chosen.policy.name == "fixed"
    assert reads == []


def test_models_list_shows_each_category_with_its_held_out_score(pack, small_registry, capsys):
    out, _ = pack
    assert main(["models", "list", "--models", str(out), "--registry", str(small_registry)]) == 0
    text = capsys.readouterr().out
    assert "pack trained on 24 frames of <bundled NYUv2 sample>" in text
    assert "learned policies for scenes: bedroom" in text
    assert (
        main(["models", "list", "--models", str(out), "--registry", str(small_registry), "--json"])
        == 0
    )
    rows = json.loads(capsys.readouterr().out)["categories"]
    assert {r["category"] for r in rows} == {"wall", "floor", "ceiling", "bed", "pillow", "chair"}
    assert all(0 <= r["holdout_jaccard_crf"] <= 100 for r in rows)


def test_rebuilding_keeps_up_to_date_categories_byte_identical(pack, small_registry, sample_path):
    out, manifest = pack
    before = {p: p.read_bytes() for p in out.rglob("unary.npz")}
    assert any(".fold-models" in p.parts for p in before)
    stale = out / "policies" / "kitchen.json"  # as an earlier build with a kitchen would leave
    stale.write_text((out / "policies" / "bedroom.json").read_text())
    # the command line, with another feature cache and the fold models named
    argv = [
        "models",
        "build",
        str(sample_path),
        "--out",
        str(out),
        "--cache",
        str(out.parent / "c2"),
    ]
    argv += ["--fold-models", str(out / ".fold-models"), "--registry", str(small_registry)]
    assert main(argv) == 0
    assert {p: p.read_bytes() for p in out.rglob("unary.npz")} == before
    assert not stale.exists() and (out / "policies" / "bedroom.json").is_file()
    again = read_pack(out).manifest
    assert again["data_fingerprint"] == manifest["data_fingerprint"]
