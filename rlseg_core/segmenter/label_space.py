"""The label space a models folder was trained in, stored beside its models.

``label_space.json`` holds the class names (class id ``k`` is entry ``k``) and the registry
entries of the categories trained there. Every command that reads a models folder joins it
with the registry in use (:func:`registry_with_label_space`), so a folder with an added class needs
no registry of its own afterwards; a folder whose label space conflicts with the registry's is
refused with both named.
"""

from __future__ import annotations

from pathlib import Path

from rlseg_core.config.registry import Category, Registry, RegistryConfig, config_from_dict
from rlseg_core.errors import RegistryError
from rlseg_core.io.annotations import class_ids
from rlseg_core.io.atomic import read_json, write_json
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter
from rlseg_core.segmenter.model_store import LABEL_SPACE_FILE

#: Label maps are 8-bit PNGs.
MAX_CLASS_ID = 255

#: The segmenter of a class added to a label space.
DEFAULT_SEGMENTER = BoostedCRFSegmenter.name


def read_label_space(folder: str | Path) -> RegistryConfig | None:
    """The label space recorded in ``folder`` as a checked registry (classes and categories
    only), or None where none is recorded (e.g. the installed pack, of the built-in registry)."""
    path = Path(folder) / LABEL_SPACE_FILE
    if not path.exists():
        return None
    data = read_json(path, "label space file", RegistryError)
    if not isinstance(data, dict) or set(data) != {"classes", "categories"}:
        raise RegistryError(f"{path}: a label space file holds 'classes' and 'categories' only")
    return config_from_dict(
        {
            "dataset": {"classes": data["classes"]},
            "background": [],
            "categories": data["categories"],
            "scenes": {},
        },
        str(path),
    )


def record_label_space(folder: str | Path, registry: Registry, names) -> None:
    """Record in ``folder`` the registry's classes and the entries of categories ``names``
    (joined with those recorded before), after :func:`registry_with_label_space` accepted them."""
    recorded = read_label_space(folder)
    classes = registry.config.classes
    if recorded is not None and len(recorded.classes) > len(classes):
        classes = recorded.classes
    entries = {} if recorded is None else _entries(recorded, recorded.categories.values())
    entries |= _entries(registry.config, [registry.category(n) for n in names])
    write_json(Path(folder) / LABEL_SPACE_FILE, {"classes": list(classes), "categories": entries})


def with_classes(folder: str | Path, registry: Registry, names) -> tuple[Registry, dict, list]:
    """``registry`` with those of ``names`` its label space lacks appended as new classes, each
    a category of the default segmenter, recorded in ``folder``'s label space; returns the
    registry, ``{name: class id}`` and the names added."""
    ids, added = class_ids(names, registry.class_names)
    if max(ids.values(), default=0) > MAX_CLASS_ID:
        raise RegistryError(f"label maps are 8-bit: at most {MAX_CLASS_ID} classes")
    if added:
        new = {n: Category(n, ids[n], DEFAULT_SEGMENTER) for n in added}
        registry = registry.extended([*registry.class_names, *added], new)
        record_label_space(folder, registry, added)
    return registry, ids, added


def registry_with_label_space(registry: Registry, folder: str | Path) -> Registry:
    """``registry`` joined with the label space recorded in ``folder``: the longer of the two
    class lists (one must begin with the other) and the folder's categories the registry does
    not have.

    Raises
    ------
    RegistryError
        When a class id names another class in each, or a category another class.
    """
    recorded = read_label_space(folder)
    if recorded is None:
        return registry
    where = Path(folder) / LABEL_SPACE_FILE
    mine, theirs = registry.config.classes, recorded.classes
    for i, (a, b) in enumerate(zip(mine, theirs, strict=False)):
        if a != b:
            raise RegistryError(
                f"{where}: class {i + 1} is '{b}' there but '{a}' in the registry "
                f"{registry.config.path}; use the registry the models were trained with "
                "(--registry), or a models folder of this registry's label space"
            )
    added = {}
    for name, category in recorded.categories.items():
        if name not in registry.categories:
            added[name] = category
        elif registry.category(name).class_id != category.class_id:
            raise RegistryError(
                f"{where}: category '{name}' is class {category.class_id} "
                f"('{theirs[category.class_id - 1]}') there but class "
                f"{registry.category(name).class_id} in the registry {registry.config.path}"
            )
    if len(theirs) <= len(mine) and not added:
        return registry
    return registry.extended(theirs if len(theirs) > len(mine) else mine, added)


def _entries(config: RegistryConfig, categories) -> dict:
    """Registry entries (``class``, ``segmenter``, ``params``) of ``categories``."""
    return {
        c.name: {
            "class": config.classes[c.class_id - 1],
            "segmenter": c.segmenter,
            "params": dict(c.params),
        }
        for c in categories
    }
