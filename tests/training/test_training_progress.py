"""Training a category: native threads capped per job, each stage shown."""

from threadpoolctl import threadpool_info

from rlseg_core.segmenter import boosted_crf
from rlseg_core.training.categories import train_categories, training_threads


def test_training_caps_native_threads_and_names_each_stage(
    monkeypatch, light_registry, cache, train_features, tmp_path, capsys
):
    seen = {}
    original = boosted_crf.BoostedCRFSegmenter.fit

    def spy(self, frames, cooc, progress=None):
        seen["threads"] = {pool["num_threads"] for pool in threadpool_info()}
        stages = []

        def both(stage):
            stages.append(stage)
            progress(stage)

        result = original(self, frames, cooc, progress=both)
        seen["stages"] = stages
        return result

    monkeypatch.setattr(boosted_crf.BoostedCRFSegmenter, "fit", spy)
    train_categories(light_registry, cache, train_features, ["wall"], tmp_path, threads=1)
    assert seen["threads"] == {1}
    assert seen["stages"] == ["examples", "unary", "calibration", "crf search", "presence"]
    assert "wall" in capsys.readouterr().err  # the stage bar names the category


def test_the_cores_are_shared_out_among_the_jobs_within_omp_num_threads(monkeypatch):
    import joblib

    monkeypatch.setattr(joblib, "cpu_count", lambda: 8)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert [training_threads(j) for j in (1, 2, 3, 8, 16)] == [8, 4, 2, 1, 1]
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert [training_threads(j) for j in (1, 2, 3, 8)] == [3, 3, 2, 1]
    monkeypatch.setenv("OMP_NUM_THREADS", "lots")  # not a count: ignored
    assert training_threads(1) == 8
