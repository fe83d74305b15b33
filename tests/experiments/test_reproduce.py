import json
import shutil
from dataclasses import replace

import pytest
from helpers import SCENE_MODEL_CATEGORIES, registry_file

from rlseg_core.config.registry import Registry
from rlseg_core.errors import RlsegError
from rlseg_core.experiments.paper import paper_table
from rlseg_core.experiments.reproduce import ReproduceConfig, Reproduction


def test_paper_table_matches_the_papers_cells():
    table = paper_table()
    assert table["bed"]["bedroom"] == 41.5 and table["bed"]["gupta_eccv14"] == 60.5
    assert table["ceiling"]["home_office"] == 0.0 and table["sofa"]["bedroom"] is None
    assert len(table) == 29


def test_interrupted_reproduction_resumes_without_redoing_finished_steps(
    tmp_path, sample, cache, scene_models, monkeypatch
):
    # the living room of the scene models' categories, whose up-to-date models are reused
    objects = [n for n in SCENE_MODEL_CATEGORIES if n not in ("wall", "floor", "ceiling")]
    registry = Registry(
        registry_file(
            tmp_path, keep=SCENE_MODEL_CATEGORIES, scenes={"living_room": objects}, rounds=None
        )
    )
    shutil.copytree(scene_models, tmp_path / "models")
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "models").rglob("*")}
    config = ReproduceConfig(
        scenes=["living_room"],
        folds=2,
        control_sets=False,
        qualitative_frames=2,
        policy_frames="scene",
    )
    out = tmp_path / "run"

    def interrupted(self, *args):
        raise KeyboardInterrupt

    monkeypatch.setattr(Reproduction, "_cross_validate", interrupted)
    run = Reproduction(
        registry, sample, out, config, cache_dir=cache.folder.parent, models_dir=tmp_path / "models"
    )
    with pytest.raises(KeyboardInterrupt):
        run.run()
    assert run.ran == ["features", "models"]
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "models").rglob("*")} == stamps
    models_record = (out / "steps" / "models.json").read_bytes()
    monkeypatch.undo()

    resumed = Reproduction(
        registry, sample, out, config, cache_dir=cache.folder.parent, models_dir=tmp_path / "models"
    )
    results = resumed.run()
    assert resumed.skipped == ["features", "models"] and resumed.ran == ["scene-living_room"]
    assert (out / "steps" / "models.json").read_bytes() == models_record
    for name in (
        "curves.png",
        "jaccard.md",
        "jaccard.csv",
        "results.json",
        "report.md",
        "qualitative.png",
        "lspi_weights.png",
    ):
        assert (out / name).is_file(), name
    saved = json.loads((out / "results.json").read_text())
    curve = saved["scenes"]["living_room"]["policies"]["lspi"]["curve"]
    assert len(curve) == len(results["scenes"]["living_room"]["actions"]) + 1 and all(
        0 <= v <= 1 for v in curve
    )
    # step 0: background only
    assert (
        len(
            {
                saved["scenes"]["living_room"]["policies"][p]["curve"][0]
                for p in ("lspi", "fixed", "random")
            }
        )
        == 1
    )
    table = (out / "jaccard.md").read_text()
    assert "| living_room | wall |" in table and "90% interval" in table
    wall = next(
        r
        for r in json.loads((out / "results.json").read_text())["jaccard"]
        if (r["scene"], r["class"]) == ("living_room", "wall")
    )
    assert 0 <= wall["ours_low"] <= wall["ours_high"] <= 100
    report = (out / "report.md").read_text()
    assert "cells as point estimates" in report and "the rest within noise" in report

    again = Reproduction(
        registry, sample, out, config, cache_dir=cache.folder.parent, models_dir=tmp_path / "models"
    )
    again.run()
    assert again.ran == []

    def rerun(**changes) -> Reproduction:
        run = Reproduction(
            registry,
            sample,
            out,
            replace(config, **changes),
            cache_dir=cache.folder.parent,
            models_dir=tmp_path / "models",
        )
        run.run()
        return run

    # another overlap rule is another experiment: the scene step runs again, features and
    # models are reused
    other = rerun(overlap="size_ratio")
    assert other.ran == ["scene-living_room"] and other.skipped == ["features", "models"]

    # policies learned from the train frames: another experiment, reported as such
    learned = rerun(policy_frames="train")
    assert learned.ran == ["scene-living_room"]
    assert (
        "learn from every train frame (as those segmenters see them)"
        in (out / "report.md").read_text()
    )
    assert not (out / "fold-models").exists()


@pytest.mark.slow
def test_cross_fitted_policies_learn_from_frames_the_models_of_other_folds_observe(
    tmp_path, small_registry, sample, cache
):
    from rlseg_core.segmenter.loading import training_fingerprint
    from rlseg_core.training.categories import trainable_categories
    from rlseg_core.training.cross_fit import kfold_frames

    registry = Registry(small_registry)
    config = ReproduceConfig(scenes=["bedroom"], folds=2, control_sets=False, qualitative_frames=1)
    assert config.policy_frames == "cross-fitted"

    def run(**changes) -> tuple[Reproduction, list]:
        reproduction = Reproduction(
            registry, sample, tmp_path / "run", replace(config, **changes), cache.folder.parent
        )
        reproduction.run()
        saved = json.loads((tmp_path / "run" / "results.json").read_text())
        return reproduction, saved["scenes"]["bedroom"]["policies"]["lspi"]["weights"]

    crossed, crossed_weights = run()
    assert crossed.ran == ["features", "models", "scene-bedroom"]
    report = (tmp_path / "run" / "report.md").read_text()
    assert "as models trained on the other folds of a 2-fold split" in report
    fits = [fit for fit, _ in kfold_frames(crossed.features("train"), 2)]
    names = crossed.cache.extractor.feature_names
    for k, fit in enumerate(fits):
        folder = tmp_path / "run" / "fold-models" / f"fold{k}"
        # the categories this fold's fitting frames can train (a half may lack some objects)
        expected, _ = trainable_categories(registry, fit, crossed.trained, names)
        trained = {p.name for p in folder.iterdir() if (p / "manifest.json").is_file()}
        assert trained == set(expected) >= {"wall", "floor"}
        manifest = json.loads((folder / "wall" / "manifest.json").read_text())
        assert manifest["training_fingerprint"] == training_fingerprint(fit)

    in_sample, in_sample_weights = run(policy_frames="train")
    assert in_sample.ran == ["scene-bedroom"] and in_sample_weights != crossed_weights


def test_reproduction_never_retrains_the_installed_pack(tmp_path, registry, sample, cache):
    from rlseg_core.errors import ModelError
    from rlseg_core.segmenter.pack import installed_pack_path

    pack = installed_pack_path()
    before = {p: p.stat().st_mtime_ns for p in pack.rglob("*")}
    config = ReproduceConfig(scenes=["living_room"], folds=2, control_sets=False)
    run = Reproduction(
        registry, sample, tmp_path / "run", config, cache_dir=cache.folder.parent, models_dir=pack
    )
    # the pack was trained on all of NYUv2's train frames, not the sample's
    with pytest.raises(ModelError, match="would retrain wall, floor, ceiling"):
        run.run()
    assert run.ran == ["features"]
    assert {p: p.stat().st_mtime_ns for p in pack.rglob("*")} == before


def test_unknown_policy_frames_are_refused(tmp_path, registry, sample):
    from rlseg_core.errors import ParameterError

    with pytest.raises(
        ParameterError, match="unknown policy_frames 'test'; expected cross-fitted, scene, train"
    ):
        Reproduction(registry, sample, tmp_path, ReproduceConfig(policy_frames="test"))


def test_a_run_is_not_written_into_a_folder_of_other_things(tmp_path, registry, sample):
    out = tmp_path / "project"
    out.mkdir()
    (out / "report.md").write_text("my own report")
    with pytest.raises(RlsegError, match="project: holds 'report.md' and no earlier run"):
        Reproduction(registry, sample, out)
    assert [p.name for p in out.iterdir()] == ["report.md"]
    with pytest.raises(RlsegError, match="report.md: is a file"):
        Reproduction(registry, sample, out / "report.md")
    # an earlier run, or one stopped while making its features, is resumed
    (out / "steps").mkdir()
    Reproduction(registry, sample, out)
    (tmp_path / "stopped" / "cache").mkdir(parents=True)
    Reproduction(registry, sample, tmp_path / "stopped")


def test_a_class_absent_from_a_scenes_test_frames_has_no_interval():
    import json

    from rlseg_core.experiments.report import jaccard_rows

    # bed: 1 of 2 and 2 of 3 pixels in two frames, pooled 3 / 5; toilet in neither frame
    scene = {
        "policies": {"lspi": {"jaccard": {"bed": 0.6, "toilet": float("nan")}}},
        "jaccard_counts": {"bed": [[1, 2], [2, 3]], "toilet": [[0, 0], [0, 0]]},
    }
    rows = {r["class"]: r for r in jaccard_rows(None, {"scenes": {"bathroom": scene}})}
    assert rows["toilet"]["ours"] is None
    assert rows["toilet"]["ours_low"] is None and rows["toilet"]["ours_high"] is None
    assert rows["bed"]["ours"] == pytest.approx(60.0)
    assert 50.0 <= rows["bed"]["ours_low"] <= 60.0 <= rows["bed"]["ours_high"] <= 200 / 3
    json.dumps(list(rows.values()), allow_nan=False)  # the report's JSON holds no NaN
