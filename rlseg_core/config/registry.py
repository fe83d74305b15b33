"""``registry.yaml``: the label space, the categories, the scenes and the run defaults.

:func:`load_config` parses and checks the file on its own; :class:`Registry` joins it with
the loaded plugins (which may add categories) and checks every cross-reference.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rlseg_core.errors import (
    ParameterError,
    PluginError,
    RegistryError,
    UnknownNameError,
    did_you_mean,
)
from rlseg_core.io.bounded import (
    MAX_TEXT_BYTES,
    SAFE_YAML_LOADER,
    read_regular_bytes,
    refuse_costly_yaml,
)
from rlseg_core.plugin.manager import PluginHost

#: Environment variable naming the registry file to use when none is given.
REGISTRY_ENV = "RLSEG_REGISTRY"

_DEFAULTS = {
    "superpixelizer": "variegated",
    "superpixelizer_params": {},
    "segmenter_params": {},
    "feature_blocks": ["colour", "texture", "geometry", "perspective"],
    "feature_block_params": {},
    "policy": "lspi",
    "policy_params": {},
    "seed": 0,
    "models_dir": "models",
    "cache_dir": ".rlseg_cache",
}


def name_problem(name) -> str | None:
    """Why ``name`` cannot name a category (it becomes a folder name), or None if it can."""
    if not isinstance(name, str) or not name.strip():
        return "a category name must be a non-empty string"
    if name != name.strip() or len(name) > 100:
        return "a category name must have no leading or trailing space and at most 100 characters"
    if name.startswith(".") or any(c in name for c in "/\\:") or any(ord(c) < 32 for c in name):
        return (
            "a category name must be a plain name: no path separators, colons or control "
            "characters, no leading dot"
        )
    return None


@dataclass(frozen=True)
class Category:
    """One binary object/background category.

    Attributes
    ----------
    name : str
        Category name (unique).
    class_id : int
        Dataset class id the segmenter separates from everything else.
    segmenter : str
        Name of the registered segmenter plugin that serves this category.
    params : dict
        Parameters passed to the segmenter, overriding its defaults.
    plugin : str
        Plugin that registered the category (filled in by the registry).
    """

    name: str
    class_id: int
    segmenter: str
    params: dict = field(default_factory=dict)
    plugin: str = ""


@dataclass
class RegistryConfig:
    """The parsed, structurally valid content of a registry file."""

    path: str
    classes: list[str]
    background: list[str]
    categories: dict[str, Category]
    scenes: dict[str, list[str]]
    defaults: dict[str, Any]
    blocked_plugins: list[str]
    lines: dict[tuple, int] = field(default_factory=dict, repr=False)

    def where(self, *key) -> str:
        """``"registry.yaml, key a.b (line N)"`` for error messages."""
        line = self.lines.get(tuple(key))
        dotted = ".".join(str(k) for k in key)
        return f"{self.path}, key '{dotted}'" + (f" (line {line})" if line else "")

    def locate(self, error: ParameterError, *prefix) -> ParameterError:
        """``error`` prefixed with the key under ``prefix`` that gave its parameter (or
        ``prefix`` itself when it names none), where this file holds that key; else
        ``error`` as it is (a value set in code or by a plugin)."""
        key = prefix + ((error.parameter,) if error.parameter else ())
        if key not in self.lines:
            return error
        return ParameterError(f"{self.where(*key)}: {error}", error.parameter)

    def class_id(self, name: str) -> int:
        """Id of the class called ``name`` (1-based); an unknown name is a
        :class:`RegistryError`."""
        if name not in self.classes:
            raise UnknownNameError(
                f"{self.path}: unknown class {name!r}{did_you_mean([name], self.classes)}; "
                f"classes are {', '.join(self.classes)}"
            )
        return self.classes.index(name) + 1


def default_registry_path() -> Path:
    """The registry to use: ``$RLSEG_REGISTRY`` if set, else the one shipped with rlseg."""
    env = os.environ.get(REGISTRY_ENV)
    if env:
        return Path(env)
    return Path(str(resources.files("rlseg_core").joinpath("registry.yaml")))


def load_config(path: str | os.PathLike | None = None) -> RegistryConfig:
    """Read and check a registry file.

    Raises
    ------
    RegistryError
        On a YAML syntax error, a missing section, a wrong type, a duplicated class, a
        category naming an unknown class, or a scene naming an unknown category. The message
        names the file, the key and its line.
    """
    path = Path(path) if path is not None else default_registry_path()
    raw = read_regular_bytes(path, "registry file", RegistryError, MAX_TEXT_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RegistryError(f"{path}: not UTF-8 text ({exc})") from None
    try:
        refuse_costly_yaml(text, path, RegistryError, "a registry")
        node = yaml.compose(text, Loader=SAFE_YAML_LOADER)
        data = yaml.load(text, Loader=SAFE_YAML_LOADER)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        raise RegistryError(f"{path}: not valid YAML: {exc}") from None
    except (ValueError, RecursionError) as exc:  # e.g. a number the constructor cannot build
        raise RegistryError(f"{path}: unreadable value ({exc})") from None
    lines = _key_lines(node, path)
    return _parse(data, str(path), lines)


def config_from_dict(data: dict, name: str = "<dict>") -> RegistryConfig:
    """Check a registry given as a dict (same schema as the file)."""
    return _parse(data, name, {})


def _key_lines(node, path: Path, prefix=()) -> dict[tuple, int]:
    """Map each key path of a composed YAML document to its 1-based line number, refusing a
    key given twice in one mapping (YAML would keep the last silently)."""
    out: dict[tuple, int] = {}
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = prefix + (key_node.value,)
            line = key_node.start_mark.line + 1
            if key in out:
                dotted = ".".join(str(k) for k in key)
                first = "on the same line" if out[key] == line else f"first at line {out[key]}"
                raise RegistryError(f"{path}, key '{dotted}' (line {line}): given twice ({first})")
            out[key] = line
            out.update(_key_lines(value_node, path, key))
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out[prefix + (i,)] = item.start_mark.line + 1
            out.update(_key_lines(item, path, prefix + (i,)))
    return out


SECTIONS = ("dataset", "background", "categories", "scenes", "defaults", "plugins")
REQUIRED_SECTIONS = ("dataset", "background", "categories", "scenes")


def _parse(data: Any, path: str, lines: dict) -> RegistryConfig:
    """Check a parsed registry section by section; the first problem is a :class:`RegistryError`
    naming the file, the key and its line."""
    return _Parser(path, lines).parse(data)


class _Parser:
    """Reads one registry document into a :class:`RegistryConfig`, one section at a time."""

    def __init__(self, path: str, lines: dict):
        self.path = path
        self.cfg = RegistryConfig(path, [], [], {}, {}, dict(_DEFAULTS), [], lines)

    def fail(self, msg: str, *key) -> RegistryError:
        """The error for ``msg`` at ``key`` (or at the file)."""
        return RegistryError(f"{self.cfg.where(*key)}: {msg}" if key else f"{self.path}: {msg}")

    def expect(self, value, typ, *key):
        """``value``, refused unless it is a ``typ`` (dict or list)."""
        if not isinstance(value, typ):
            kind = {dict: "a mapping", list: "a list"}[typ]
            raise self.fail(f"must be {kind}, got {type(value).__name__}", *key)
        return value

    def parse(self, data: Any) -> RegistryConfig:
        if not isinstance(data, dict):
            raise self.fail(
                "the registry must be a mapping with sections "
                "dataset, background, categories, scenes"
            )
        unknown = sorted(set(data) - set(SECTIONS))
        if unknown:
            raise self.fail(f"unknown section '{unknown[0]}'", unknown[0])
        for section in REQUIRED_SECTIONS:
            if section not in data:
                raise self.fail(f"missing section '{section}'")
        self.classes(self.expect(data["dataset"], dict, "dataset"))
        self.background(self.expect(data["background"], list, "background"))
        seen_ids: dict[int, str] = {}
        for name, spec in self.expect(data["categories"], dict, "categories").items():
            category = self.category(name, spec, seen_ids)
            seen_ids[category.class_id] = name
            self.cfg.categories[name] = category
        for scene, objects in self.expect(data["scenes"], dict, "scenes").items():
            self.cfg.scenes[scene] = self.scene(scene, objects)
        self.defaults(self.expect(data.get("defaults", {}) or {}, dict, "defaults"))
        plugins = self.expect(data.get("plugins", {}) or {}, dict, "plugins")
        blocked = self.expect(plugins.get("block", []) or [], list, "plugins", "block")
        self.cfg.blocked_plugins = [str(p) for p in blocked]
        return self.cfg

    def classes(self, dataset: dict) -> None:
        classes = self.expect(dataset.get("classes"), list, "dataset", "classes")
        for i, name in enumerate(classes):
            where = ("dataset", "classes", i)
            if not isinstance(name, str) or not name.strip():
                raise self.fail(f"class {i + 1} must be a non-empty string, got {name!r}", *where)
            if name in classes[:i]:
                first = classes.index(name) + 1
                raise self.fail(f"class '{name}' is listed twice (ids {first} and {i + 1})", *where)
        self.cfg.classes = list(classes)

    def background(self, background: list) -> None:
        for i, name in enumerate(background):
            if name not in self.cfg.classes:
                raise self.fail(f"unknown class '{name}'", "background", i)
        self.cfg.background = list(background)

    def category(self, name, spec, seen_ids: dict[int, str]) -> Category:
        problem = name_problem(name)
        if problem:
            raise self.fail(f"{problem}, got {name!r}", "categories", name)
        spec = self.expect(spec, dict, "categories", name)
        extra = sorted(set(spec) - {"class", "segmenter", "params"})
        if extra:
            raise self.fail(
                f"unknown field '{extra[0]}' (expected class, segmenter, params)",
                "categories",
                name,
            )
        class_id = self.class_of(name, spec.get("class"))
        if class_id in seen_ids:
            raise self.fail(
                f"class id {class_id} is already used by category '{seen_ids[class_id]}'",
                "categories",
                name,
                "class",
            )
        segmenter = spec.get("segmenter")
        if not isinstance(segmenter, str):
            raise self.fail(
                f"field 'segmenter' must be a plugin name (string), got {segmenter!r}",
                "categories",
                name,
                "segmenter",
            )
        params = self.expect(spec.get("params", {}) or {}, dict, "categories", name, "params")
        return Category(name, class_id, segmenter, dict(params))

    def class_of(self, name: str, cls) -> int:
        """The class id a category's ``class`` field (a class name or id) names."""
        where = ("categories", name, "class")
        if isinstance(cls, bool) or not isinstance(cls, (str, int)):
            raise self.fail(f"field 'class' must be a class name or id, got {cls!r}", *where)
        if isinstance(cls, int):
            if not 1 <= cls <= len(self.cfg.classes):
                raise self.fail(f"class id {cls} is outside 1..{len(self.cfg.classes)}", *where)
            return cls
        if cls not in self.cfg.classes:
            raise self.fail(f"unknown class '{cls}'", *where)
        return self.cfg.class_id(cls)

    def scene(self, scene, objects) -> list[str]:
        objects = self.expect(objects, list, "scenes", scene)
        for i, obj in enumerate(objects):
            if not isinstance(obj, str):
                raise self.fail(
                    f"scene objects must be category names, got {obj!r}", "scenes", scene, i
                )
        if len(set(objects)) != len(objects):
            raise self.fail("a category is listed twice", "scenes", scene)
        return list(objects)

    def defaults(self, defaults: dict) -> None:
        for key, value in defaults.items():
            if key not in _DEFAULTS:
                raise self.fail(
                    f"unknown default '{key}' (known: {', '.join(_DEFAULTS)})", "defaults", key
                )
            expected = type(_DEFAULTS[key])
            if not isinstance(value, expected) or isinstance(value, bool) and expected is int:
                raise self.fail(
                    f"must be of type {expected.__name__}, got {type(value).__name__}",
                    "defaults",
                    key,
                )
            if key in ("policy_params", "feature_block_params"):
                what = key.split("_params")[0].replace("_", " ")
                for name, params in value.items():
                    if not isinstance(params, dict):
                        raise self.fail(
                            f"must map a {what} name to its parameters, got {params!r}",
                            "defaults",
                            key,
                            name,
                        )
            self.cfg.defaults[key] = value


class Registry:
    """A checked registry joined with the installed plugins.

    Parameters
    ----------
    config : RegistryConfig or path-like, optional
        The registry file or its parsed form; the default registry when omitted.
    extra_plugins : iterable, optional
        Plugins registered besides the entry points (see :class:`PluginHost`).
    blocked : iterable of str, optional
        Plugin names not to load, besides the registry's ``plugins.block`` list.
    """

    def __init__(
        self,
        config: RegistryConfig | str | os.PathLike | None = None,
        extra_plugins: Iterable = (),
        blocked: Iterable[str] = (),
    ):
        self.config = config if isinstance(config, RegistryConfig) else load_config(config)
        self.host = PluginHost(
            extra_plugins, blocked=set(blocked) | set(self.config.blocked_plugins)
        )
        self.categories = self._collect_categories()
        self._check_references()

    def extended(self, classes: Sequence[str], categories: dict[str, Category]) -> Registry:
        """This registry, its plugins kept, with the label space ``classes`` (which must begin
        with its own) and the further ``categories`` (e.g. a models folder's)."""
        grown = copy.copy(self)
        grown.config = dataclasses.replace(
            self.config,
            classes=list(classes),
            categories={**self.config.categories, **categories},
        )
        grown.categories = grown._collect_categories()
        grown._check_references()
        return grown

    def _collect_categories(self) -> dict[str, Category]:
        """Every registered category: those listed in ``registry.yaml`` in its order, then the
        others in hook call order."""
        table: dict[str, Category] = {}
        n_classes = len(self.config.classes)

        def on_register(plugin_name: str, args: tuple) -> None:
            if len(args) != 1:
                raise PluginError(
                    f"plugin '{plugin_name}': rlseg_register_categories must call "
                    f"register(Category(...)), got {len(args)} arguments"
                )
            category = _checked_category(plugin_name, args[0], table, n_classes)
            table[category.name] = category

        self.host.call_hook("rlseg_register_categories", on_register, config=self.config)
        listed = [n for n in self.config.categories if n in table]
        return {n: table[n] for n in listed + [n for n in table if n not in listed]}

    def _check_references(self) -> None:
        cfg, segmenters = self.config, self.host.tables["segmenters"]
        for cat in self.categories.values():
            if cat.segmenter not in segmenters:
                where = (
                    cfg.where("categories", cat.name, "segmenter")
                    if cat.name in cfg.categories
                    else f"plugin '{cat.plugin}'"
                )
                raise RegistryError(
                    f"{where}: category '{cat.name}' names unknown segmenter plugin "
                    f"'{cat.segmenter}'; installed: {', '.join(sorted(segmenters)) or 'none'}"
                )
        for name in cfg.background:
            if not any(c.class_id == cfg.class_id(name) for c in self.categories.values()):
                raise RegistryError(
                    f"{cfg.where('background')}: background class '{name}' has no category"
                )
        for scene, objects in cfg.scenes.items():
            for i, obj in enumerate(objects):
                if obj not in self.categories:
                    raise RegistryError(
                        f"{cfg.where('scenes', scene, i)}: unknown category '{obj}' in scene "
                        f"'{scene}'"
                    )
        for key, table in (("policy", "policies"), ("superpixelizer", "superpixelizers")):
            if cfg.defaults[key] not in self.host.tables[table]:
                raise RegistryError(
                    f"{cfg.where('defaults', key)}: unknown {key} plugin '{cfg.defaults[key]}'; "
                    f"installed: {', '.join(sorted(self.host.tables[table])) or 'none'}"
                )
        for block in cfg.defaults["feature_blocks"]:
            if block not in self.host.tables["feature_blocks"]:
                raise RegistryError(
                    f"{cfg.where('defaults', 'feature_blocks')}: unknown feature block '{block}'; "
                    f"installed: {', '.join(sorted(self.host.tables['feature_blocks']))}"
                )

    # -- queries ---------------------------------------------------------------------------
    @property
    def class_names(self) -> list[str]:
        """The dataset's class names; class ``k`` is ``class_names[k - 1]``."""
        return self.config.classes

    @property
    def background(self) -> list[str]:
        """Background category names, in the order they are laid."""
        by_id = {c.class_id: c.name for c in self.categories.values()}
        return [by_id[self.config.class_id(n)] for n in self.config.background]

    def category(self, name: str) -> Category:
        """The category called ``name``."""
        if name not in self.categories:
            raise UnknownNameError(
                f"unknown category '{name}'{did_you_mean([name], self.categories)}; known: "
                f"{', '.join(sorted(self.categories))}"
            )
        return self.categories[name]

    def scene_objects(self, scene: str) -> list[str]:
        """The object categories of ``scene``, in the registry's order."""
        if scene not in self.config.scenes:
            raise UnknownNameError(
                f"unknown scene '{scene}'{did_you_mean([scene], self.config.scenes)}; known: "
                f"{', '.join(sorted(self.config.scenes))}"
            )
        return list(self.config.scenes[scene])

    def scene_categories(self) -> list[str]:
        """The background and every scene's objects, each once (NYUv2: the 29 categories of the
        paper's tables)."""
        return list(
            dict.fromkeys(
                self.background + [o for s in self.config.scenes for o in self.scene_objects(s)]
            )
        )

    def select(self, labels: str | Sequence[str] | None) -> list[str]:
        """Parse a task's label subset (``"chair,table"`` or a list) into category names.

        ``None`` selects every category. Unknown names raise :class:`RegistryError`.
        """
        if labels is None:
            return list(self.categories)
        names = (
            [n.strip() for n in labels.split(",")]
            if isinstance(labels, str)
            else [str(n).strip() for n in labels]
        )
        names = [n for n in names if n]
        if not names:
            raise RegistryError("the label subset is empty")
        unknown = [n for n in names if n not in self.categories]
        if unknown:
            raise UnknownNameError(
                f"unknown categor{'y' if len(unknown) == 1 else 'ies'} "
                f"{', '.join(repr(u) for u in unknown)} in the label subset"
                f"{did_you_mean(unknown, self.categories)}; known: "
                f"{', '.join(sorted(self.categories))}"
            )
        return list(dict.fromkeys(names))

    def choose(
        self,
        labels: str | Sequence[str] | None = None,
        scene: str | None = None,
        trained: Sequence[str] | None = None,
    ) -> list[str]:
        """The categories a run works on, from the options a user gives.

        ``labels`` (a label subset; ``"all"``: every category, or with ``trained`` every
        trained one), else ``scene`` (the background and the scene's objects), else every
        ``trained`` category (the categories that have a model). Every trained category comes
        in the registry's order (trained names the registry does not know last, for the error
        that loading them gives), with ``"all"`` as without labels.
        """
        every = asks_for_every(labels)
        if every and trained is None:
            return list(self.categories)
        if labels is not None and not every:
            return self.select(labels)
        if scene is not None:
            return self.background + self.scene_objects(scene)
        if not trained:
            raise RegistryError(
                "no categories to work on: give a label subset or a scene, or train some models"
            )
        known = [n for n in self.categories if n in set(trained)]
        return known + [n for n in trained if n not in self.categories]

    def label_map(self, categories: Iterable[str]) -> np.ndarray:
        """Lookup table ``lut`` such that ``lut[label]`` keeps the selected classes and sets the
        rest to 0."""
        lut = np.zeros(len(self.config.classes) + 1, dtype=np.uint8)
        for name in categories:
            cid = self.category(name).class_id
            lut[cid] = cid
        return lut

    def restrict_labels(self, label: np.ndarray, categories: Iterable[str]) -> np.ndarray:
        """``label`` with every class outside ``categories`` set to 0 (unlabelled)."""
        return self.label_map(categories)[label]


def asks_for_every(labels) -> bool:
    """Whether a label subset option is ``"all"`` (every category)."""
    return isinstance(labels, str) and labels.strip() == "all"


def _checked_category(
    plugin_name: str, category, table: dict[str, Category], n_classes: int
) -> Category:
    """``category`` as registered by ``plugin_name``, refused if it is not a valid new category."""
    where = f"plugin '{plugin_name}'"
    if not isinstance(category, Category):
        raise PluginError(
            f"{where}: rlseg_register_categories must register Category objects, got "
            f"{type(category).__name__}"
        )
    problem = name_problem(category.name)
    if problem:
        raise PluginError(f"{where}: {problem}, got {category.name!r}")
    if category.name in table:
        first, second = sorted((table[category.name].plugin, plugin_name))
        raise PluginError(
            f"category '{category.name}' registered by both plugin '{first}' and plugin '{second}'"
        )
    if not 1 <= category.class_id <= n_classes:
        raise PluginError(
            f"{where}: category '{category.name}' has class id {category.class_id} outside "
            f"1..{n_classes}"
        )
    clash = [c for c in table.values() if c.class_id == category.class_id]
    if clash:
        raise PluginError(
            f"{where}: category '{category.name}' uses class id {category.class_id}, "
            f"already served by category '{clash[0].name}' (plugin '{clash[0].plugin}')"
        )
    return Category(
        category.name, category.class_id, category.segmenter, dict(category.params), plugin_name
    )
