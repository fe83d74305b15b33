"""Category model folders: estimators via skops (allow-listed types), arrays as JSON, a manifest.

``MODELS_DIR/<category>/`` holds ``manifest.json`` (versions, feature-config hash, training
fingerprint, metrics and the SHA-256 of every part) and one ``.skops`` file per estimator.
Loading checks the hashes and refuses any type outside :data:`ALLOWED_TYPES`, so no code from
a downloaded model file runs. A folder is written beside its target and renamed into place.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import skops.io as sio

from .atomic import read_json, write_json
from .errors import ModelError

MANIFEST = "manifest.json"
FORMAT = "rlseg-category/1"

#: The only types a stored estimator may contain (besides skops' own safe defaults).
ALLOWED_TYPES = frozenset({
    "sklearn.ensemble._weight_boosting.AdaBoostClassifier",
    "sklearn.ensemble._hist_gradient_boosting.gradient_boosting.HistGradientBoostingClassifier",
    "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",
    "sklearn.ensemble._hist_gradient_boosting.binning._BinMapper",
    "sklearn._loss.loss.HalfBinomialLoss",
    "sklearn._loss.link.LogitLink",
    "sklearn._loss.link.Interval",
    "sklearn.tree._classes.DecisionTreeClassifier",
    "sklearn.tree._tree.Tree",
    "imblearn.ensemble._weight_boosting.RUSBoostClassifier",
    "imblearn.under_sampling._prototype_selection._random_under_sampler.RandomUnderSampler",
    "imblearn.pipeline.Pipeline",
    "collections.OrderedDict",
    "builtins.getattr",
    "numpy.random._mt19937.MT19937",
    "numpy.random.mtrand.RandomState",
})


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_model_folder(folder: str | Path, estimators: dict[str, Any], manifest: dict) -> None:
    """Write estimators and manifest into ``folder`` atomically (replacing an older version)."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        files = {}
        for name, est in estimators.items():
            path = tmp / f"{name}.skops"
            sio.dump(est, path)
            untrusted = set(sio.get_untrusted_types(file=path)) - ALLOWED_TYPES
            if untrusted:
                raise ModelError(f"{folder}: estimator '{name}' holds types outside the allow-list: {', '.join(sorted(untrusted))}")
            files[name] = {"file": path.name, "sha256": sha256(path)}
        write_json(tmp / MANIFEST, {**manifest, "format": FORMAT, "files": files})
        old = None
        if folder.exists():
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
    manifest = read_json(path, f"model manifest (is {Path(folder).name} a trained category?)", ModelError)
    if manifest.get("format") != FORMAT:
        raise ModelError(f"{path}: unknown model format {manifest.get('format')!r}, expected {FORMAT}")
    return manifest


def load_estimators(folder: str | Path, manifest: dict) -> dict[str, Any]:
    """Load the estimators a manifest lists, after checking each file's hash and types."""
    folder = Path(folder)
    out = {}
    for name, entry in manifest.get("files", {}).items():
        path = folder / entry["file"]
        if not path.is_file():
            raise ModelError(f"{path}: model part '{name}' is missing")
        if sha256(path) != entry["sha256"]:
            raise ModelError(f"{path}: content does not match the manifest's SHA-256 (modified or corrupted)")
        try:
            untrusted = set(sio.get_untrusted_types(file=path))
        except Exception as exc:  # noqa: BLE001 - skops raises several types on malformed files
            raise ModelError(f"{path}: not a readable skops file ({exc})") from None
        refused = untrusted - ALLOWED_TYPES
        if refused:
            raise ModelError(f"{path}: refusing to load types outside the allow-list: {', '.join(sorted(refused))}")
        out[name] = sio.load(path, trusted=sorted(untrusted))
    return out
