"""A models folder carries the label space it was trained in: a class added there needs no
registry of its own afterwards, and a registry that disagrees is refused with both named."""

import json
import shutil

import cv2
import numpy as np
import pytest
import yaml
from helpers import default_registry_path

from rlseg_core import Registry, RegistryError, Segmenter
from rlseg_core.cli import main
from rlseg_core.segmenter.label_space import LABEL_SPACE_FILE

TRAIN = ["0218", "0398", "0420", "0423", "0980", "0003"]
TEST = ["1247", "1262"]


def _registry_with(tmp_path, new_class: str):
    """The built-in registry with ``new_class`` appended to the label space (id 41) and a
    category for it, as a user adding an object writes it."""
    data = yaml.safe_load(default_registry_path().read_text())
    data["dataset"]["classes"].append(new_class)
    data["categories"][new_class] = {"class": new_class, "segmenter": "boosted_crf"}
    path = tmp_path / f"registry_{new_class}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _screen_folder(sample_path, tmp_path):
    """A camera folder of sample frames whose televisions are labelled class 41, 'screen'."""
    root = tmp_path / "screens"
    for sub in ("rgb", "depth", "label"):
        (root / sub).mkdir(parents=True)
    shutil.copy(sample_path / "intrinsics.json", root / "intrinsics.json")
    for fid in TRAIN + TEST:
        shutil.copy(sample_path / "rgb" / f"{fid}.jpg", root / "rgb" / f"{fid}.jpg")
        shutil.copy(sample_path / "depth" / f"{fid}.png", root / "depth" / f"{fid}.png")
        label = cv2.imread(str(sample_path / "label40" / f"{fid}.png"), cv2.IMREAD_UNCHANGED)
        label[label == 25] = 41
        cv2.imwrite(str(root / "label" / f"{fid}.png"), label)
    rows = [f"{f},train," for f in TRAIN] + [f"{f},test," for f in TEST]
    (root / "splits.csv").write_text("\n".join(["frame,split,scene", *rows]) + "\n")
    return root


@pytest.mark.slow
def test_a_class_added_to_a_models_folder_needs_no_registry_afterwards(
    tmp_path, sample_path, scene_models, capsys
):
    models = tmp_path / "models"
    shutil.copytree(scene_models, models)
    before = {p.name: p.read_bytes() for p in (models / "wall").iterdir()}
    data = _screen_folder(sample_path, tmp_path)
    argv = ["train", str(data), "--labels", "screen", "--models", str(models)]
    argv += ["--registry", str(_registry_with(tmp_path, "screen")), "--cache", str(tmp_path / "c")]
    assert main(argv) == 0
    recorded = json.loads((models / LABEL_SPACE_FILE).read_text())
    builtin = Registry()
    assert recorded["classes"] == [*builtin.class_names, "screen"]
    assert recorded["categories"]["screen"] == {
        "class": "screen",
        "segmenter": "boosted_crf",
        "params": {},
    }
    assert set(recorded["categories"]) >= {"wall", "sofa", "screen"}
    assert {p.name: p.read_bytes() for p in (models / "wall").iterdir()} == before
    # without the registry: the models folder's label space is used
    seg = Segmenter.load(models)
    assert "screen" in seg.run.scenario.names and seg.registry.class_names[40] == "screen"
    every = Segmenter.load(models, labels="all")
    assert every.run.scenario.names == seg.run.scenario.names
    capsys.readouterr()
    argv = ["evaluate", str(data), "--models", str(models), "--labels", "wall,screen"]
    assert main([*argv, "--cache", str(tmp_path / "c"), "--json"]) == 0
    scores = json.loads(capsys.readouterr().out)
    assert set(scores["per_class_iou"]) == {"wall", "screen"}
    assert scores["per_class_iou"]["screen"] is not None
    # a registry whose class 41 is another class is refused, both named
    other = Registry(_registry_with(tmp_path, "monitor"))
    with pytest.raises(RegistryError, match="class 41 is 'screen' there but 'monitor'"):
        Segmenter.load(models, registry=other)


def test_a_label_space_file_of_another_shape_is_refused(tmp_path, scene_models):
    models = tmp_path / "models"
    shutil.copytree(scene_models, models)
    (models / LABEL_SPACE_FILE).write_text(json.dumps({"classes": ["wall"], "extra": 1}))
    with pytest.raises(RegistryError, match="holds 'classes' and 'categories' only"):
        Segmenter.load(models)
    (models / LABEL_SPACE_FILE).write_text(json.dumps({"classes": ["floor"], "categories": {}}))
    with pytest.raises(RegistryError, match="class 1 is 'floor' there but 'wall'"):
        Segmenter.load(models)
    labels = np.array(Registry().class_names)  # the folder's own label space is accepted
    space = {"classes": labels.tolist(), "categories": {}}
    (models / LABEL_SPACE_FILE).write_text(json.dumps(space))
    assert Segmenter.load(models, labels="wall").registry.class_names == labels.tolist()
