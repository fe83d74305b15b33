"""The model pack installed with rlseg, and the validation of pack manifests."""

import json
import shutil

import pytest
import yaml

from rlseg_core import Registry, Segmenter
from rlseg_core.cli import main
from rlseg_core.config.registry import default_registry_path
from rlseg_core.errors import MissingModelError, ModelError
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.segmenter.loading import keys_fingerprint, make_segmenter
from rlseg_core.segmenter.model_store import category_folder
from rlseg_core.segmenter.pack import PACK_FILE, installed_pack_path, read_pack
from rlseg_core.training.categories import is_current

installed = pytest.mark.skipif(
    not (installed_pack_path() / PACK_FILE).is_file(), reason="no pack installed"
)


@installed
def test_installed_pack_covers_every_trainable_class_and_scene(registry):
    info = read_pack(installed_pack_path())
    assert len(info.manifest["categories"]) == 39 and info.manifest["untrainable"] == ["otherprop"]
    assert info.manifest["train_frames"] == 795
    assert set(info.manifest["policies"]) == set(registry.config.scenes)
    assert info.manifest["policy_frames"] == "cross-fitted"
    size = sum(p.stat().st_size for p in installed_pack_path().rglob("*") if p.is_file())
    assert size <= 15 * 2**20


@installed
def test_installed_pack_lists_the_frames_it_was_trained_on(registry, sample, cache):
    info = read_pack(installed_pack_path())
    keys = info.manifest["train_frame_keys"]
    assert len(keys) == info.manifest["train_frames"]
    # the list is what the fingerprint its models record was made of
    assert (
        keys_fingerprint(keys, make_extractor(registry).config_hash)
        == (info.manifest["data_fingerprint"])
    )
    train, test = sample.subset("train"), sample.subset("test")
    assert info.trained_on(cache.load_all(train, progress=False)) == train.ids
    assert info.trained_on(cache.load_all(test, progress=False)) == []


@installed
def test_scores_of_the_packs_own_training_frames_are_said_to_be_in_sample(
    sample_path, sample, tmp_path, capsys
):
    for argv in (
        ["evaluate", sample_path, "--labels", "chair"],
        ["eval-binary", sample_path, "--labels", "chair"],
        ["segment", sample_path, "--labels", "chair", "-o", tmp_path / "maps"],
    ):
        argv = [str(a) for a in argv] + ["--cache", str(tmp_path / "cache")]
        assert main(argv + ["--split", "train"]) == 0
        err = capsys.readouterr().err
        said = (
            "rlseg: warning: 24 of the 24 frames scored (0003, 0004, 0005, 0006, 0007, ...) are "
            f"among the frames the models of {installed_pack_path()} were trained on: their "
            "scores are in-sample, not held out"
        )
        assert said in err
        assert main(argv + ["--split", "test"]) == 0
        assert "in-sample" not in capsys.readouterr().err
        if argv[0] != "segment":  # the JSON of the scores says which frames, too
            for split, expected in (("train", sample.subset("train").ids), ("test", [])):
                assert main(argv + ["--split", split, "--json"]) == 0
                assert json.loads(capsys.readouterr().out)["in_sample_frames"] == expected


@installed
def test_installed_pack_is_trained_with_the_registrys_settings(registry):
    """A category's settings changed in registry.yaml come with its model rebuilt."""
    extractor = make_extractor(registry)
    info = read_pack(installed_pack_path())
    assert info.manifest["feature_hash"] == extractor.feature_hash
    stale = [
        name
        for name in info.manifest["categories"]
        if not is_current(
            category_folder(installed_pack_path(), name),
            make_segmenter(registry, name, extractor.feature_names),
            extractor.feature_hash,
            info.manifest["data_fingerprint"],
        )
    ]
    assert stale == []


@installed
def test_segment_works_out_of_the_box(tmp_path, sample_path, capsys):
    out = tmp_path / "out.png"
    rgb, depth = sample_path / "rgb" / "0060.jpg", sample_path / "depth" / "0060.png"
    assert (
        main(
            [
                "segment",
                "--rgb",
                str(rgb),
                "--depth",
                str(depth),
                "--scene",
                "bedroom",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert out.is_file() and (tmp_path / "out_legend.json").is_file()
    assert capsys.readouterr().out.startswith(f"{out}: wall > floor > ceiling > ")


@installed
def test_models_alone_lists_the_installed_pack(capsys):
    assert main(["models"]) == 0
    listed = capsys.readouterr().out
    assert main(["models", "list"]) == 0
    assert capsys.readouterr().out == listed
    assert listed.startswith(f"{installed_pack_path()}: pack trained on 795 frames")
    assert "scenes: bathroom, bedroom" in listed
    assert main(["models", "list", "--json"]) == 0
    pack = json.loads(capsys.readouterr().out)["pack"]
    assert pack["train_frames"] == 795 and "train_frame_keys" not in pack


@installed
def test_api_loads_the_pack_and_its_scene_policy(sample):
    seg = Segmenter.load(scene="bedroom")
    assert seg.run.policy.name == "lspi" and len(seg.run.models) == 12
    frame = sample.frame("0060")
    result = seg.segment(frame.rgb, frame.depth)
    assert result.label.shape == frame.depth.shape and len(result.order) == 12
    # naming the learned policy plays the same file; naming another plays that one
    named = Segmenter.load(scene="bedroom", policy="lspi")
    assert named.segment(frame.rgb, frame.depth).order == result.order
    assert Segmenter.load(scene="bedroom", policy="fixed").run.policy.name == "fixed"


@installed
def test_a_class_added_to_the_label_space_leaves_the_pack_usable(tmp_path, sample):
    """A new class (and its category) appended to the registry changes the feature cache's key
    (the label histograms widen) but not the features, so the pack's models still load."""
    data = yaml.safe_load(default_registry_path().read_text())
    data["dataset"]["classes"].append("mug")
    data["categories"]["mug"] = {"class": "mug", "segmenter": "boosted_crf"}
    path = tmp_path / "registry.yaml"
    path.write_text(yaml.safe_dump(data))
    wider = make_extractor(Registry(path))
    assert wider.config_hash != make_extractor(Registry()).config_hash
    seg = Segmenter.load(labels="wall,floor,chair", registry=Registry(path))
    frame = sample.frame("0060")
    assert seg.segment(frame.rgb, frame.depth).order == ["wall", "floor", "chair"]


@installed
def test_a_class_the_pack_could_not_train_says_why():
    with pytest.raises(
        MissingModelError, match="pack has no model of category 'otherprop': its training frames"
    ):
        Segmenter.load(labels="wall,otherprop")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: m.update(format="other"), "not a pack manifest"),
        (lambda m: m.update(data_fingerprint=3), "key 'data_fingerprint' must be a string"),
        (lambda m: m["categories"]["wall"].update(frames_with_class=-1), "frames_with_class"),
        (lambda m: m.update(policies={"bedroom": "../x.json"}), "key 'policies'"),
        (lambda m: m.update(untrainable="otherprop"), "key 'untrainable' must be a list"),
        (lambda m: m.update(train_frame_keys=["../x"]), "key 'train_frame_keys' must be a list"),
        (lambda m: m.pop("train_frames"), "key 'train_frames' must be a non-negative integer"),
    ],
)
def test_tampered_pack_manifest_is_refused(tmp_path, change, message):
    manifest = {
        "format": "rlseg-pack/1",
        "feature_hash": "x",
        "data_fingerprint": "y",
        "data": "z",
        "train_frames": 5,
        "categories": {"wall": {"class_id": 1, "frames_with_class": 3}},
        "policies": {"bedroom": "policies/bedroom.json"},
    }
    assert read_pack(tmp_path) is None
    (tmp_path / PACK_FILE).write_text(json.dumps(manifest))
    assert read_pack(tmp_path).class_frames == {"wall": 3}
    change(manifest)
    (tmp_path / PACK_FILE).write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match=message):
        read_pack(tmp_path)


def test_no_models_and_no_pack_is_one_clear_error(monkeypatch, tmp_path, capsys):
    import rlseg_core.segmenter.pack as pack

    monkeypatch.setattr(pack, "installed_pack_path", lambda: tmp_path / "none")
    assert main(["models", "list"]) == 2
    assert "no model pack is installed" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["models", "list", "--models", str(tmp_path / "empty")]) == 2
    assert "empty: no category models" in capsys.readouterr().err
    shutil.rmtree(tmp_path, ignore_errors=True)
