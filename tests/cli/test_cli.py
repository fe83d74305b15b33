import argparse
import json

import cv2
import numpy as np
import pytest

from rlseg_core.cli import build_parser, main
from rlseg_core.cli import reproduce as reproduce_cli


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_demo_runs_on_every_available_core_and_other_commands_on_one(monkeypatch):
    monkeypatch.setattr(reproduce_cli, "available_cores", lambda: 3)
    parser = build_parser()
    assert reproduce_cli.demo_config(parser.parse_args(["demo"])).jobs == 3
    assert reproduce_cli.demo_config(parser.parse_args(["demo", "--jobs", "1"])).jobs == 1
    assert parser.parse_args(["train", "--models", "M"]).jobs == 1
    assert parser.parse_args(["features"]).jobs == 1


def _options(parser, command=("rlseg",)):
    """``(command, action)`` of every option of ``parser`` and of its sub-commands."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, (*command, name))
        else:
            yield command, action


def test_help_states_every_option_default_and_version_is_the_packages(capsys):
    from rlseg_core import __version__

    unstated = [
        (" ".join(command), action.option_strings)
        for command, action in _options(build_parser())
        if action.default not in (None, False, argparse.SUPPRESS)
        and "default" not in (action.help or "")
    ]
    assert unstated == []
    for argv, shown in (
        (["--version"], f"rlseg {__version__}"),
        (["train", "--help"], "(default: loky)"),
    ):
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 0 and shown in capsys.readouterr().out


def test_plugins_json(capsys):
    code, out, _ = run(capsys, "plugins", "--json")
    plugins = {p["name"]: p for p in json.loads(out)}
    assert code == 0
    assert "wall" in plugins["builtin_categories"]["provides"]["categories"]
    assert plugins["builtin_categories"]["provides"]["segmenters"] == ["boosted_crf"]


def test_data_info_json(capsys, sample_path):
    code, out, _ = run(capsys, "data", "info", sample_path, "--json")
    info = json.loads(out)
    assert code == 0 and info["frames"] == 40 and info["splits"] == {"test": 16, "train": 24}
    code, alone, _ = run(capsys, "data")  # alone: `data info` of the bundled sample
    assert code == 0 and alone == run(capsys, "data", "info")[1]
    assert alone.startswith(f"{sample_path}: 40 frames (40 labelled)")


def test_data_show_and_superpixels_write_pictures(capsys, sample_path, tmp_path):
    for command in ("data show", "superpixels"):
        out_png = tmp_path / f"{command.replace(' ', '_')}.png"
        code, out, _ = run(capsys, *command.split(), sample_path, "--index", 60, "-o", out_png)
        assert code == 0 and out.strip() == str(out_png)
        image = cv2.imread(str(out_png))
        assert image is not None and image.shape[1] > 300
        # by id, as a camera folder's frames (file stems) are named
        by_id = tmp_path / "by_id.png"
        code, _, _ = run(capsys, *command.split(), sample_path, "--frame", "0060", "-o", by_id)
        assert code == 0 and np.array_equal(cv2.imread(str(by_id)), image)


def test_bad_input_exits_2_with_a_message(capsys, tmp_path, sample_path):
    code, _, err = run(capsys, "data", "info", tmp_path / "missing")
    assert code == 2 and "no such file or folder" in err
    code, _, err = run(
        capsys, "data", "show", sample_path, "--index", 9999, "-o", tmp_path / "x.png"
    )
    assert code == 2 and "no frame with index 9999 (its 40 frames: 0003, 0004, " in err
    code, _, err = run(capsys, "superpixels", sample_path, "--frame", "60", "-o", tmp_path / "x")
    assert code == 2 and "no frame '60' (its 40 frames: 0003, 0004, " in err
    code, _, err = run(
        capsys, "train", sample_path, "--models", tmp_path, "--categories", "chair,unicorn"
    )
    assert code == 2 and "unknown category 'unicorn'" in err


def test_train_and_eval_binary_choose_categories_as_segment_does(
    capsys, sample_path, tmp_path, cache
):
    """--labels (or its other name --categories), 'all' or --scene, on every command."""
    from helpers import registry_file

    keep = ["wall", "floor", "ceiling", "chair", "otherprop"]  # otherprop: no train pixel
    registry = registry_file(tmp_path, keep=keep, scenes={"office": ["chair"]})
    train = ["train", sample_path, "--registry", registry, "--models", tmp_path / "m"]
    train += ["--cache", cache.folder.parent]
    code, every, _ = run(capsys, *train, "--all")
    assert code == 0 and "otherprop: skipped, no training region" in every
    code, out, _ = run(capsys, *train, "--labels", "all")  # the same categories, all kept
    assert code == 0 and "otherprop: skipped, no training region" in out
    assert out.count("up to date") == every.count("negative regions") == 4
    evaluate = ["eval-binary", sample_path, "--json"]  # the installed pack
    evaluate += ["--cache", cache.folder.parent]
    living_room = ["sofa", "table", "chair", "cabinet", "pillow", "lamp", "bag", "television"]
    for choice, names in (
        (["--labels", "chair,wall"], ["chair", "wall"]),
        (["--categories", "sofa"], ["sofa"]),
        (["--scene", "living_room"], ["wall", "floor", "ceiling", *living_room, "books"]),
    ):
        code, out, _ = run(capsys, *evaluate, *choice)
        assert code == 0 and [r["category"] for r in json.loads(out)["categories"]] == names
    with pytest.raises(SystemExit):
        run(capsys, *evaluate, "--labels", "chair", "--scene", "living_room")
    assert "argument --scene: not allowed with argument --labels" in capsys.readouterr().err


def test_train_and_eval_binary(capsys, sample_path, tmp_path, cache, light_registry_path):
    code, out, _ = run(
        capsys,
        "train",
        sample_path,
        "--registry",
        light_registry_path,
        "--models",
        tmp_path / "m",
        "--cache",
        cache.folder.parent,
        "--categories",
        "floor",
    )
    assert code == 0 and "floor" in out
    code, out, _ = run(
        capsys,
        "eval-binary",
        sample_path,
        "--models",
        tmp_path / "m",
        "--cache",
        cache.folder.parent,
        "--json",
    )
    result = json.loads(out)
    assert code == 0 and result["frames"] == 16
    assert (
        result["categories"][0]["category"] == "floor"
        and 40 < result["categories"][0]["jaccard_crf"] <= 100  # percent, trained on the sample
    )
    assert result["units"] == "percent"
    assert abs(result["mean"]["jaccard_crf"] - result["categories"][0]["jaccard_crf"]) < 1e-9


def test_train_refuses_a_bad_category_parameter_before_any_feature_work(tmp_path, capsys):
    import yaml
    from helpers import registry_file

    path = registry_file(tmp_path)
    data = yaml.safe_load(path.read_text())
    data["categories"]["chair"]["params"] = {"n_estimators": 0}
    path.write_text(yaml.safe_dump(data))
    cache = tmp_path / "cache"
    argv = ["train", "--registry", path, "--labels", "wall,chair", "--cache", cache]
    code = main([str(a) for a in [*argv, "--models", tmp_path / "m"]])
    err = capsys.readouterr().err
    assert code == 2 and "n_estimators" in err and "chair" in err, err
    assert not list(cache.rglob("*.npz"))  # no frame's features were made
