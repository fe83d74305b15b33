"""Model packs: a models folder that also holds learned policies and a pack manifest.

A pack is a models folder (one subfolder per category, see :mod:`rlseg_core.segmenter.model_store`)
with ``policies/<scene>.json`` (a learned policy per scene) and ``pack.json``: what the pack
was trained on (the training frames' fingerprint and content keys, the data's name, the
feature configuration) and, per category, its class, how many training frames contain it and
its held-out scores.
rlseg installs a pack trained on NYUv2's 795 train frames; commands and the Python API use it
when no models folder is given. ``rlseg models build`` makes one from a dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from rlseg_core.config.registry import name_problem
from rlseg_core.errors import MissingModelError, ModelError
from rlseg_core.io.atomic import read_json
from rlseg_core.io.frame import content_keys

PACK_FILE = "pack.json"
PACK_FORMAT = "rlseg-pack/1"
POLICY_FOLDER = "policies"


def installed_pack_path() -> Path:
    """The folder of the pack installed with rlseg."""
    return Path(str(resources.files("rlseg_core").joinpath("pack")))


def models_folder(models: str | Path | None) -> Path:
    """``models``, or the installed pack when it is None."""
    if models is not None:
        return Path(models)
    folder = installed_pack_path()
    if not (folder / PACK_FILE).is_file():
        raise MissingModelError(
            f"{folder}: no model pack is installed; give a models folder (from `rlseg train`) "
            "or build a pack with `rlseg models build`"
        )
    return folder


def scene_policy_file(models: str | Path, scene: str | None) -> Path | None:
    """``MODELS/policies/<scene>.json`` when the models folder holds a policy for ``scene``."""
    if scene is None or name_problem(scene):
        return None
    path = Path(models) / POLICY_FOLDER / f"{scene}.json"
    return path if path.is_file() else None


@dataclass(frozen=True)
class PackInfo:
    """What ``pack.json`` says about a pack (see the module docstring).

    Attributes
    ----------
    folder : Path
    manifest : dict
        The validated ``pack.json``.
    """

    folder: Path
    manifest: dict

    @property
    def class_frames(self) -> dict[str, int]:
        """Per category, the number of training frames that contain its class."""
        return {n: c["frames_with_class"] for n, c in self.manifest["categories"].items()}

    def trained_on(self, frames) -> list[str]:
        """The ids of those of ``frames`` (:class:`~rlseg_core.regions.features.FrameFeatures`)
        that are among the pack's training frames (``train_frame_keys``; none for a pack that
        does not list them)."""
        keys = set(self.manifest.get("train_frame_keys", []))
        return [f.frame_id for f in frames if f.content_key in keys]

    @property
    def untrainable(self) -> list[str]:
        """Categories the pack's training frames could not train (no labelled pixel)."""
        return list(self.manifest.get("untrainable", []))


def read_pack(folder: str | Path) -> PackInfo | None:
    """The pack manifest of a models folder (None for a folder without one), validated."""
    folder = Path(folder)
    path = folder / PACK_FILE
    if not path.is_file():
        return None
    data = read_json(path, "pack manifest", ModelError)
    if not isinstance(data, dict) or data.get("format") != PACK_FORMAT:
        raise ModelError(f"{path}: not a pack manifest (expected format {PACK_FORMAT})")
    for key in ("feature_hash", "data_fingerprint", "data"):
        if not isinstance(data.get(key), str):
            raise ModelError(f"{path}: key '{key}' must be a string")
    frames = data.get("train_frames")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
        raise ModelError(f"{path}: key 'train_frames' must be a non-negative integer")
    categories = data.get("categories")
    if not isinstance(categories, dict):
        raise ModelError(f"{path}: key 'categories' must be an object of categories")
    for name, entry in categories.items():
        count = entry.get("frames_with_class") if isinstance(entry, dict) else None
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise ModelError(
                f"{path}: categories.{name}.frames_with_class must be a non-negative integer"
            )
    content_keys(data, "train_frame_keys", path)
    untrainable = data.get("untrainable", [])
    if not isinstance(untrainable, list) or not all(isinstance(n, str) for n in untrainable):
        raise ModelError(f"{path}: key 'untrainable' must be a list of category names")
    policies = data.get("policies", {})
    if not isinstance(policies, dict) or not all(
        isinstance(s, str) and p == f"{POLICY_FOLDER}/{s}.json" for s, p in policies.items()
    ):
        raise ModelError(f"{path}: key 'policies' must map scenes to policies/<scene>.json")
    return PackInfo(folder, data)
