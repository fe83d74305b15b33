"""Category model folders: plain-array tree ensembles, a validated JSON manifest, safe paths.

``MODELS_DIR/<category>/`` holds ``manifest.json`` (versions, feature-config hash, training
fingerprint, metrics, sigmoid and CRF weights, the SHA-256 of every part) and one ``.npz``
file per fitted tree ensemble (:class:`~rlseg_core.segmenter.trees.TreeEnsemble`). Nothing is
deserialised as an object: arrays are read with ``allow_pickle=False`` and validated, so a
model file cannot run code or crash the process. Every path read or written stays inside
its folder. A folder is written beside its target and renamed into place.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from pathlib import Path

from rlseg_core.config.registry import name_problem
from rlseg_core.errors import ModelError
from rlseg_core.io.atomic import foreign_entries, make_temp_dir, read_json, write_json
from rlseg_core.segmenter.pack import PACK_FILE, POLICY_FOLDER
from rlseg_core.segmenter.trees import TreeEnsemble

MANIFEST = "manifest.json"
FORMAT = "rlseg-category/3"

#: A stored part's file name: a plain name ending in ``.npz`` (no folders, no leading dot).
_PART_FILE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*\.npz")


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def category_folder(models_dir: str | Path, name: str) -> Path:
    """``models_dir/name``, refusing a name that is not a plain folder name inside
    ``models_dir``."""
    root = Path(models_dir)
    problem = name_problem(name)
    if problem:
        raise ModelError(f"category name {name!r} is not a plain folder name: {problem}")
    folder = root / name
    if folder.resolve().parent != root.resolve():
        raise ModelError(f"{folder}: category folder would leave the models folder {root}")
    return folder


#: The file of a models folder that records its label space
#: (:mod:`~rlseg_core.segmenter.label_space`).
LABEL_SPACE_FILE = "label_space.json"
#: What a models folder may hold besides category folders (each with a manifest) and hidden
#: entries: a pack's manifest and its policies, and its label space.
MODELS_FOLDER_EXTRAS = (PACK_FILE, POLICY_FOLDER, LABEL_SPACE_FILE)


def check_models_destination(models_dir: str | Path) -> None:
    """Refuse to write models into a folder that holds anything but models (a source tree, a
    home folder): every visible entry must be a category folder with a manifest, or one of
    :data:`MODELS_FOLDER_EXTRAS`. A new or empty folder is fine."""
    root = Path(models_dir)
    other = foreign_entries(
        root,
        lambda e: e.name in MODELS_FOLDER_EXTRAS or (e / MANIFEST).is_file(),
        "models are written",
        ModelError,
    )
    if other:
        raise ModelError(
            f"{root}: holds {other[0]!r}, which is no category model; models are written "
            "into a new or empty folder, or one that holds models only"
        )


def save_model_folder(
    folder: str | Path, ensembles: dict[str, TreeEnsemble], manifest: dict
) -> None:
    """Write ensembles and manifest into ``folder`` atomically (replacing an older version)."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(folder)
    try:
        files = {}
        for name, ensemble in ensembles.items():
            path = tmp / f"{name}.npz"
            ensemble.save(path)
            files[name] = {"file": path.name, "sha256": sha256(path)}
        write_json(tmp / MANIFEST, {**manifest, "format": FORMAT, "files": files})
        old = None
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            raise ModelError(f"{folder}: exists and is not a model folder; refusing to replace it")
        if folder.exists():
            if not (folder / MANIFEST).is_file() and any(folder.iterdir()):
                raise ModelError(
                    f"{folder}: exists, is not empty and holds no {MANIFEST}; refusing to replace "
                    f"it"
                )
            old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
            folder.rename(old)
        tmp.rename(folder)
        if old is not None:
            shutil.rmtree(old)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def read_manifest(folder: str | Path) -> dict:
    """The manifest of a model folder; a missing or malformed one is a :class:`ModelError`."""
    path = Path(folder) / MANIFEST
    manifest = read_json(
        path, f"model manifest (is {Path(folder).name} a trained category?)", ModelError
    )
    if not isinstance(manifest, dict):
        raise ModelError(
            f"{path}: a model manifest must be a JSON object, got {type(manifest).__name__}"
        )
    if manifest.get("format") != FORMAT:
        raise ModelError(
            f"{path}: unknown model format {manifest.get('format')!r}, expected {FORMAT} (retrain "
            f"the category)"
        )
    return manifest


def load_ensembles(folder: str | Path, manifest: dict) -> dict[str, TreeEnsemble]:
    """Load the ensembles a manifest lists, after checking each file's name, place and hash."""
    folder = Path(folder)
    where = folder / MANIFEST
    files = manifest.get("files")
    if not isinstance(files, dict):
        raise ModelError(f"{where}: key 'files' must be an object of model parts")
    out = {}
    for name, entry in files.items():
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("file"), str)
            or not isinstance(entry.get("sha256"), str)
        ):
            raise ModelError(
                f"{where}: part '{name}' must be an object with string fields 'file' and 'sha256'"
            )
        if not _PART_FILE.fullmatch(entry["file"]):
            raise ModelError(
                f"{where}: part '{name}' names file {entry['file']!r}; expected a plain name "
                f"ending in .npz inside the folder"
            )
        path = folder / entry["file"]
        if not path.is_file() or path.is_symlink():
            raise ModelError(f"{path}: model part '{name}' is missing (or not a regular file)")
        if sha256(path) != entry["sha256"]:
            raise ModelError(
                f"{path}: content does not match the manifest's SHA-256 (modified or corrupted)"
            )
        out[name] = TreeEnsemble.load(path)
    return out
