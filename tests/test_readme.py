"""README: at most 150 lines, its set-up commands are the ones CI runs, and its Python example
runs as written on the installed pack."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from rlseg_core.segmenter.pack import PACK_FILE, installed_pack_path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


def _blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", README.read_text(), re.S)


def test_readme_is_short_and_starts_with_the_commands_ci_runs():
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    install, tests = _blocks("bash")[:2]
    ci = (ROOT / ".ci" / "run").read_text()
    assert install.strip() in ci and tests.strip() in ci


@pytest.mark.skipif(not (installed_pack_path() / PACK_FILE).is_file(), reason="no pack installed")
def test_readme_python_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the example's feature cache goes to the working folder
    namespace = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        exec(_blocks("python")[0], namespace)
    result, seg, scores = namespace["result"], namespace["seg"], namespace["scores"]
    assert result.order[:3] == ["wall", "floor", "ceiling"] and len(result.order) == 12
    assert result.label.shape == namespace["frame"].depth.shape
    laid = {m.category.class_id for m in seg.run.models.values()}
    assert set(np.unique(result.label).tolist()) <= {0} | laid
    assert scores.frames == 16 and set(scores.per_class_iou) == {"wall", "floor", "bed"}
    assert 0 < scores.mean_iou < 100
