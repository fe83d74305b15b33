import importlib.metadata
import json
import subprocess
import sys
import textwrap
import types

import pytest
from helpers import install_plugin, registry_file

from rlseg_core.combine.mdp import observe
from rlseg_core.combine.play import play_policy
from rlseg_core.combine.policy import make_policy
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.config.registry import Registry
from rlseg_core.errors import PluginError
from rlseg_core.metrics import pooled_jaccard
from rlseg_core.plugin.manager import PluginHost
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.training.categories import train_categories

THIRD_PARTY = """
from rlseg_core.plugin.spec import hookimpl
from rlseg_core.config.registry import Category

@hookimpl
def rlseg_register_categories(register, config):
    register(Category(name="whiteboard", class_id=config.class_id("whiteboard"),
    segmenter="boosted_crf"))
"""


def module(name, source):
    mod = types.ModuleType(name)
    exec(textwrap.dedent(source), mod.__dict__)
    return mod


def test_builtins_are_registered_in_code_and_no_entry_point_names_them():
    host = PluginHost()
    names = {p["name"]: p for p in host.plugins()}
    assert {
        "builtin_datasets",
        "builtin_superpixelizers",
        "builtin_features",
        "builtin_categories",
    } <= set(names)
    assert names["builtin_datasets"]["distribution"] == "rlseg"
    listed = importlib.metadata.entry_points(group="rlseg")
    assert not [ep for ep in listed if ep.value.startswith("rlseg_plugins")]
    assert sorted(host.tables["superpixelizers"]) == ["slic", "variegated"]


def test_installed_third_party_plugin_adds_a_category(tmp_path):
    """A plugin installed as a distribution (dist-info + entry point) shows up in `rlseg
    plugins`."""
    env = install_plugin(tmp_path, "rlseg_whiteboard", THIRD_PARTY, "rlseg-whiteboard", "1.2")
    env["RLSEG_REGISTRY"] = str(registry_file(tmp_path, drop=["whiteboard"]))
    out = subprocess.run(
        [sys.executable, "-m", "rlseg_core.cli", "plugins", "--json"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    plugins = {p["name"]: p for p in json.loads(out.stdout)}
    assert plugins["whiteboard"]["distribution"] == "rlseg-whiteboard"
    assert plugins["whiteboard"]["version"] == "1.2"
    assert plugins["whiteboard"]["provides"]["categories"] == ["whiteboard"]
    blocked = subprocess.run(
        [sys.executable, "-m", "rlseg_core.cli", "plugins", "--json"],
        env={**env, "RLSEG_BLOCK_PLUGINS": "whiteboard"},
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    assert "whiteboard" not in {p["name"] for p in json.loads(blocked.stdout)}


@pytest.mark.slow
def test_third_party_category_is_trained_and_segmented(tmp_path, train_features, cache):
    registry = Registry(
        registry_file(tmp_path, drop=["whiteboard"]),
        extra_plugins=[module("rlseg_whiteboard", THIRD_PARTY)],
    )
    cat = registry.category("whiteboard")
    assert (cat.class_id, cat.plugin) == (30, "rlseg_whiteboard")
    assert registry.select("whiteboard,chair") == ["whiteboard", "chair"]
    models = tmp_path / "models"
    train_categories(
        registry, cache, train_features, ["wall", "whiteboard"], models, progress=False
    )
    model = load_segmenter(registry, models, "whiteboard", cache.extractor)
    with_board = [f for f in train_features if f.label_hist[:, 30].sum() > 0]
    masks = [model.segment(f)[0] for f in with_board]
    assert pooled_jaccard(with_board, masks, 30) > 0.2
    scenario = scenario_for(registry, registry.choose(labels="wall,whiteboard"))
    wall = load_segmenter(registry, models, "wall", cache.extractor)
    episode, order = play_policy(
        observe(with_board[0], {"wall": wall, "whiteboard": model}),
        make_policy(registry, "fixed", scenario),
        scenario,
    )
    assert order == ["whiteboard"] and (episode.canvas.pixels() == 30).any()


def test_duplicate_category_names_both_plugins():
    dup = module(
        "dup_plugin",
        """
    from rlseg_core.plugin.spec import hookimpl
    from rlseg_core.config.registry import Category
    @hookimpl
    def rlseg_register_categories(register, config):
        register(Category(name="chair", class_id=31, segmenter="boosted_crf"))
    """,
    )
    with pytest.raises(
        PluginError,
        match="category 'chair' registered by both plugin 'builtin_categories' and plugin "
        "'dup_plugin'",
    ):
        Registry(extra_plugins=[dup])


def test_unknown_hook_argument():
    bad = module(
        "bad_args",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl
    def rlseg_register_policies(register, colour):
        pass
    """,
    )
    with pytest.raises(PluginError, match="bad_args"):
        PluginHost(extra_plugins=[bad])


def test_unknown_hook_is_rejected():
    bad = module(
        "typo_plugin",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl
    def rlseg_register_combinerz(register):
        pass
    """,
    )
    with pytest.raises(PluginError, match="plugin 'typo_plugin' implements an unknown hook"):
        PluginHost(extra_plugins=[bad])


def test_hook_that_raises_is_reported_with_its_plugin():
    boom = module(
        "boom_plugin",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl
    def rlseg_register_superpixelizers(register):
        raise RuntimeError("cannot find my weights")
    """,
    )
    with pytest.raises(
        PluginError,
        match="plugin 'boom_plugin' raised in rlseg_register_superpixelizers: RuntimeError: cannot "
        "find my weights",
    ):
        PluginHost(extra_plugins=[boom])


def test_duplicate_superpixelizer_name():
    dup = module(
        "dup_sp",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl
    def rlseg_register_superpixelizers(register):
        register("slic", object)
    """,
    )
    with pytest.raises(
        PluginError,
        match="'slic' registered by both plugin 'builtin_superpixelizers' and plugin 'dup_sp'",
    ):
        PluginHost(extra_plugins=[dup])


def test_blocking_a_builtin_removes_what_it_registers(monkeypatch):
    monkeypatch.setenv("RLSEG_BLOCK_PLUGINS", "builtin_policies")
    host = PluginHost()
    assert "lspi" not in host.tables["policies"]
    assert "builtin_policies" not in {p["name"] for p in host.plugins()}


def test_hooks_run_in_pluggy_order_with_wrappers_and_each_item_is_attributed():
    """tryfirst, trylast and a wrapper behave as pluggy documents; what each plugin registers is
    attributed to it, including what a wrapper registers after the others ran."""
    calls = []
    first = module(
        "first_plugin",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl(trylast=True)
    def rlseg_register_superpixelizers(register):
        CALLS.append("trylast")
        register("late-sp", object)
    """,
    )
    second = module(
        "second_plugin",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl(tryfirst=True)
    def rlseg_register_superpixelizers(register):
        CALLS.append("tryfirst")
        register("early-sp", object)
    """,
    )
    wrapper = module(
        "wrapping_plugin",
        """
    from rlseg_core.plugin.spec import hookimpl
    @hookimpl(wrapper=True)
    def rlseg_register_superpixelizers(register):
        CALLS.append("wrapper before")
        result = yield
        CALLS.append("wrapper after")
        register("wrapped-sp", object)
        return result
    """,
    )
    for m in (first, second, wrapper):
        m.CALLS = calls
    host = PluginHost(extra_plugins=[first, second, wrapper])
    assert calls[0] == "wrapper before" and calls[-1] == "wrapper after"
    assert calls.index("tryfirst") < calls.index("trylast")
    table = host.tables["superpixelizers"]
    assert (table["early-sp"].plugin, table["late-sp"].plugin) == ("second_plugin", "first_plugin")
    assert table["wrapped-sp"].plugin == "wrapping_plugin"
    assert table["variegated"].plugin == "builtin_superpixelizers"


def test_errors_are_also_the_matching_builtin_exceptions(tmp_path, registry):
    from rlseg_core.segmenter.loading import trained_categories

    with pytest.raises(KeyError):
        registry.category("no-such-category")
    with pytest.raises(KeyError):
        registry.config.class_id("no-such-class")
    with pytest.raises(ValueError):
        registry.select("")
    with pytest.raises(KeyError):
        registry.host.get("policies", "no-such-policy")
    with pytest.raises(FileNotFoundError):
        trained_categories(tmp_path / "missing")
    with pytest.raises(FileNotFoundError):
        Registry(tmp_path / "missing.yaml")
    from rlseg_core.combine.policy import make_policy
    from rlseg_core.combine.scenario import Scenario

    with pytest.raises(ValueError, match="optimal policy: parameter .objective. must be one of"):
        make_policy(registry, "optimal", Scenario([], ["sofa"]), {"objective": "best"})
    try:
        registry.category("no-such-category")
    except KeyError as exc:
        assert str(exc).startswith("unknown category 'no-such-category'")  # not quoted as KeyError
