"""The README's Python example runs as written, on the installed pack and a user's models."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from rlseg_core.segmenter.pack import PACK_FILE, installed_pack_path

README = Path(__file__).resolve().parent.parent / "README.md"


def python_example() -> str:
    """The first ``python`` code block of the README's "Python API" section."""
    section = README.read_text().split("\n## Python API\n", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.skipif(not (installed_pack_path() / PACK_FILE).is_file(), reason="no pack installed")
def test_readme_python_example_runs(scene_models):
    code = python_example()
    assert '"rlseg-demo/models"' in code  # the demo's models: here the tests' own
    namespace = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        exec(code.replace('"rlseg-demo/models"', repr(str(scene_models))), namespace)
    result, seg, mine = namespace["result"], namespace["seg"], namespace["mine"]
    assert result.order[:3] == ["wall", "floor", "ceiling"] and len(result.order) == 12
    assert result.label.shape == namespace["frame"].depth.shape
    laid = {m.category.class_id for m in seg.run.models.values()}
    assert set(np.unique(result.label).tolist()) <= {0} | laid
    assert set(mine.run.models) == {"wall", "floor", "ceiling", "sofa", "table", "chair"}
