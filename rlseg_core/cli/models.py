"""Commands about trained models: ``models list`` (what a models folder or the installed pack
holds, with each category's held-out score) and ``models build`` (train a pack from a dataset)."""

from __future__ import annotations

import json
from pathlib import Path

from rlseg_core.cli.common import backend, open_data, open_registry
from rlseg_core.errors import printable
from rlseg_core.metrics import format_percent


def cmd_models_list(args) -> int:
    from rlseg_core.segmenter.loading import trained_categories
    from rlseg_core.segmenter.model_store import read_manifest
    from rlseg_core.segmenter.pack import models_folder, read_pack, scene_policy_file

    registry = open_registry(args)
    folder = models_folder(args.models)
    pack = read_pack(folder)
    rows = []
    for name in trained_categories(folder, required=True):
        manifest = read_manifest(folder / name)
        listed = _listed_fields(manifest, folder / name / "manifest.json")
        rows.append(
            {
                "category": name,
                **listed,
                "frames_with_class": pack.class_frames.get(name) if pack else None,
            }
        )
    scenes = [s for s in registry.config.scenes if scene_policy_file(folder, s)]
    summary = {
        "models": str(folder),
        # the training frames' content keys are for checks, not for reading (795 for NYUv2)
        "pack": {k: v for k, v in pack.manifest.items() if k != "train_frame_keys"}
        if pack
        else None,
        "categories": rows,
        "scene_policies": scenes,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    if pack:
        m = pack.manifest
        print(
            printable(
                f"{folder}: pack trained on {m['train_frames']} frames of {m['data']} "
                f"(fingerprint {m['data_fingerprint']}, features {m['feature_hash']})"
            )
        )
    else:
        print(f"{folder}:")
    print(f"{'category':>16} {'class':>5} {'segmenter':>17} {'held-out CRF Jaccard %':>22}")
    for r in rows:
        score = format_percent(r["holdout_jaccard_crf"])
        name, segmenter = printable(r["category"], 40), printable(r["segmenter"], 40)
        print(f"{name:>16} {r['class_id']:>5} {segmenter:>17} {score:>22}")
    print(f"learned policies for scenes: {', '.join(scenes) or 'none'}")
    return 0


def _listed_fields(manifest: dict, where: Path) -> dict:
    """The fields ``models list`` shows of a category's manifest, each checked: an integer
    class, a segmenter name and a held-out score in [0, 1] or null."""
    from rlseg_core.config.parameters import is_finite_number
    from rlseg_core.errors import ModelError

    class_id, segmenter = manifest.get("class_id"), manifest.get("segmenter")
    metrics = manifest.get("metrics", {})
    if isinstance(class_id, bool) or not isinstance(class_id, int):
        raise ModelError(f"{where}: key 'class_id' must be an integer, got {class_id!r:.40}")
    if not isinstance(segmenter, str):
        raise ModelError(f"{where}: key 'segmenter' must be a name, got {segmenter!r:.40}")
    if not isinstance(metrics, dict):
        raise ModelError(f"{where}: key 'metrics' must be an object, got {metrics!r:.40}")
    score = metrics.get("holdout_jaccard_crf")
    if score is not None and not (is_finite_number(score) and 0 <= score <= 1):
        raise ModelError(
            f"{where}: key 'metrics.holdout_jaccard_crf' must be a number in [0, 1] or null, "
            f"got {score!r:.40}"
        )
    return {
        "class_id": class_id,
        "segmenter": segmenter,
        "holdout_jaccard_crf": None if score is None else round(100 * float(score), 1),
    }


def cmd_models_build(args) -> int:
    from rlseg_core.training.pack import build_pack

    registry = open_registry(args)
    dataset = open_data(args, registry)
    with backend(args):
        manifest = build_pack(
            registry,
            dataset,
            args.out,
            cache_dir=args.cache,
            fold_models_dir=args.fold_models,
            jobs=args.jobs,
        )
    n, k = len(manifest["categories"]), len(manifest["policies"])
    print(f"{args.out}: pack of {n} categories and {k} scene policies")
    return 0


def add_commands(sub, parents) -> None:
    """Register this module's sub-commands on ``sub``."""
    models = sub.add_parser(
        "models",
        parents=[parents.common],
        help="list trained models (alone: the installed pack, as `models list`), or build a "
        "model pack",
        description="Without a sub-command, list the installed pack as `rlseg models list` does.",
    )
    models.set_defaults(func=cmd_models_list, models=None, json=False)
    models_sub = models.add_subparsers(dest="models_command")
    p = models_sub.add_parser(
        "list", parents=[parents.common], help="categories of a models folder (default: the pack)"
    )
    p.add_argument("--models", type=Path, help="models folder (default: the installed pack)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_models_list)
    p = models_sub.add_parser(
        "build",
        parents=[parents.common, parents.data, parents.work],
        help="train every category and a policy per scene on the train split into a pack",
    )
    p.add_argument("--out", required=True, type=Path, help="pack folder (a models folder)")
    p.add_argument(
        "--fold-models",
        type=Path,
        help="models of the cross-fitted observations the scene policies learn from (default "
        "OUT/.fold-models, not part of the pack); up-to-date ones are reused",
    )
    p.set_defaults(func=cmd_models_build)
