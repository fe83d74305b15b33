import textwrap

import numpy as np
import pytest

from rlseg_core.config.registry import Registry, load_config
from rlseg_core.errors import RegistryError


def write(tmp_path, text):
    path = tmp_path / "registry.yaml"
    path.write_text(textwrap.dedent(text))
    return path


MINIMAL = """\
dataset:
  classes: [wall, floor, chair, ceiling]
background: [wall, floor, ceiling]
categories:
  wall: {class: wall, segmenter: boosted_crf}
  floor: {class: floor, segmenter: boosted_crf}
  ceiling: {class: ceiling, segmenter: boosted_crf}
  chair: {class: chair, segmenter: boosted_crf}
scenes:
  office: [chair]
"""


def test_default_registry_has_the_papers_scenes(registry):
    assert registry.class_names[0] == "wall" and len(registry.class_names) == 40
    assert registry.background == ["wall", "floor", "ceiling"]
    assert registry.scene_objects("living_room") == [
        "sofa",
        "table",
        "chair",
        "cabinet",
        "pillow",
        "lamp",
        "bag",
        "television",
        "books",
    ]
    assert len(registry.config.scenes) == 9
    assert registry.category("night stand").class_id == 32
    # the paper's tables: the background and the 26 distinct objects of the 9 scenes
    every = registry.scene_categories()
    assert len(every) == len(set(every)) == 29 and every[:4] == [
        "wall",
        "floor",
        "ceiling",
        "cabinet",
    ]
    assert set(every) == {"wall", "floor", "ceiling"}.union(
        *(registry.scene_objects(s) for s in registry.config.scenes)
    )


def test_label_subset_keeps_only_selected_classes(registry):
    names = registry.select("chair, table")
    assert names == ["chair", "table"]
    label = np.array([[5, 7, 1], [0, 4, 5]], np.uint8)
    assert registry.restrict_labels(label, names).tolist() == [[5, 7, 0], [0, 0, 5]]


def test_label_subset_unknown_name(registry):
    with pytest.raises(
        RegistryError, match=r"unknown category 'chiar' in the label subset \(did you mean 'chair'"
    ):
        registry.select("chair,chiar")
    with pytest.raises(
        RegistryError,
        match=r"categories 'tabel', 'unicorn' in the label subset \(did you mean "
        r"'table'\?\); known: bag,",
    ):
        registry.select("tabel,unicorn")
    with pytest.raises(RegistryError, match=r"scene 'living room' \(did you mean 'living_room'"):
        registry.scene_objects("living room")
    with pytest.raises(
        RegistryError,
        match=r"categories 'Chair', 'TABLE', 'night_stand' in the label subset \(did you mean "
        r"'chair', 'table', 'night stand'\?\)",
    ):
        registry.select("Chair,TABLE,night_stand")


def test_every_trained_category_comes_in_the_registry_order(registry):
    trained = ["sofa", "floor", "mug", "wall"]  # as a models folder lists them, and one unknown
    assert registry.choose(trained=trained) == ["wall", "floor", "sofa", "mug"]
    # "all" lays what no labels lays: the unknown one too, for loading it to refuse it
    assert registry.choose(labels="all", trained=trained) == ["wall", "floor", "sofa", "mug"]


def test_minimal_registry_loads(tmp_path):
    reg = Registry(write(tmp_path, MINIMAL))
    assert sorted(reg.categories) == ["ceiling", "chair", "floor", "wall"]


def test_unknown_category_in_scene_names_key_and_line(tmp_path):
    path = write(tmp_path, MINIMAL.replace("office: [chair]", "office: [chair, sofa]"))
    with pytest.raises(
        RegistryError, match=r"key 'scenes\.office\.1' \(line 10\): unknown category 'sofa'"
    ):
        Registry(path)


def test_unknown_segmenter_plugin(tmp_path):
    path = write(
        tmp_path,
        MINIMAL.replace(
            "chair: {class: chair, segmenter: boosted_crf}",
            "chair: {class: chair, segmenter: deep_magic}",
        ),
    )
    with pytest.raises(
        RegistryError,
        match=r"categories\.chair\.segmenter' \(line 8\).*unknown segmenter plugin 'deep_magic'",
    ):
        Registry(path)


def test_duplicated_class(tmp_path):
    path = write(
        tmp_path,
        MINIMAL.replace(
            "classes: [wall, floor, chair, ceiling]", "classes: [wall, floor, chair, floor]"
        ),
    )
    with pytest.raises(RegistryError, match=r"class 'floor' is listed twice \(ids 2 and 4\)"):
        load_config(path)


def test_duplicated_class_id_between_categories(tmp_path):
    path = write(tmp_path, MINIMAL + "categories_extra: 1\n")
    with pytest.raises(RegistryError, match="unknown section 'categories_extra'"):
        load_config(path)
    path = write(tmp_path, MINIMAL.replace("chair: {class: chair", "chair: {class: 1"))
    with pytest.raises(RegistryError, match="class id 1 is already used by category 'wall'"):
        load_config(path)


def test_wrong_type(tmp_path):
    path = write(tmp_path, MINIMAL.replace("office: [chair]", "office: chair"))
    with pytest.raises(
        RegistryError, match=r"key 'scenes\.office' \(line 10\): must be a list, got str"
    ):
        load_config(path)
    path = write(tmp_path, MINIMAL + "defaults:\n  seed: zero\n")
    with pytest.raises(RegistryError, match=r"defaults\.seed.*must be of type int, got str"):
        load_config(path)


def test_yaml_syntax_error(tmp_path):
    path = write(tmp_path, MINIMAL.replace("office: [chair]", "office: [chair"))
    with pytest.raises(RegistryError, match="not valid YAML"):
        load_config(path)


def test_missing_file(tmp_path):
    with pytest.raises(RegistryError, match="registry file not found"):
        load_config(tmp_path / "nope.yaml")


def test_policy_params_reach_the_policy_and_are_checked(tmp_path):
    from rlseg_core.combine.policy import make_policy
    from rlseg_core.combine.scenario import scenario_for
    from rlseg_core.errors import ParameterError

    settings = "defaults:\n  policy_params: {lspi: {gamma: 0.9, ridge: 0.01}}\n"
    registry = Registry(write(tmp_path, MINIMAL + settings))
    scenario = scenario_for(registry, ["wall", "floor", "ceiling", "chair"])
    lspi = make_policy(registry, "lspi", scenario)
    assert lspi.params["gamma"] == 0.9 and lspi.params["ridge"] == 0.01
    assert make_policy(registry, "lspi", scenario, {"gamma": 0.2}).params["gamma"] == 0.2
    assert make_policy(registry, "fixed", scenario).params == {"by_frequency": False}
    bad = Registry(write(tmp_path, MINIMAL + "defaults:\n  policy_params: {lspi: {gama: 1}}\n"))
    with pytest.raises(
        ParameterError,
        match=r"key 'defaults\.policy_params\.lspi\.gama' \(line \d+\): lspi policy: unknown "
        r"parameter 'gama'",
    ):
        make_policy(bad, "lspi", scenario_for(bad, ["wall", "floor", "ceiling", "chair"]))
    path = write(tmp_path, MINIMAL + "defaults:\n  policy_params: {lspi: 0.9}\n")
    with pytest.raises(RegistryError, match=r"defaults\.policy_params\.lspi.*must map a policy"):
        load_config(path)


def test_feature_block_params_reach_the_block_and_are_checked(tmp_path):
    from rlseg_core.errors import ParameterError
    from rlseg_core.pipeline.features import make_extractor

    blocks = "defaults:\n  feature_blocks: [colour, texture]\n  feature_block_params: "
    registry = Registry(write(tmp_path, MINIMAL + blocks + "{colour: {hue_bins: 4}}\n"))
    extractor = make_extractor(registry)
    assert dict(extractor.blocks)["colour"].bins == (4, 6, 6)
    assert (
        extractor.config_hash
        != make_extractor(Registry(write(tmp_path, MINIMAL + blocks + "{}\n"))).config_hash
    )
    bad = Registry(write(tmp_path, MINIMAL + blocks + "{colour: {hue: 4}}\n"))
    with pytest.raises(
        ParameterError,
        match=r"key 'defaults\.feature_block_params\.colour\.hue' \(line \d+\): feature block "
        r"'colour': unknown parameter 'hue'; known: hue_bins, sat_bins, val_bins",
    ):
        make_extractor(bad)
    path = write(tmp_path, MINIMAL + blocks + "{colour: 4}\n")
    with pytest.raises(
        RegistryError, match=r"feature_block_params\.colour.*must map a feature block"
    ):
        load_config(path)
