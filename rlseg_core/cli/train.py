"""Commands that learn: ``train`` (category segmenters), ``eval-binary`` (their Jaccard) and
``train-policy`` (a combination policy for a scene, cross-validated)."""

from __future__ import annotations

import json
from pathlib import Path

from rlseg_core.cli.common import (
    add_flip_average_option,
    add_models_option,
    add_split_option,
    backend,
    mirror_features,
    open_cache,
    open_registry,
    open_selection,
    positive_int,
)
from rlseg_core.errors import RlsegError
from rlseg_core.metrics import format_percent

#: Policies cross-validated beside the one ``train-policy`` learns.
SCENE_POLICIES = ["lspi", "fixed", "random", "oracle", "max-confidence"]


def cmd_train(args) -> int:
    from rlseg_core.config.registry import asks_for_every
    from rlseg_core.segmenter.loading import make_segmenter
    from rlseg_core.segmenter.model_store import check_models_destination
    from rlseg_core.training.categories import train_categories, trainable_categories

    registry = open_registry(args)
    if not (args.all or args.scene or args.labels):
        raise RlsegError("choose what to train: --labels a,b,... | --scene S | --all")
    check_models_destination(args.models)  # before the features are made
    every = args.all or asks_for_every(args.labels)
    names = registry.choose(labels="all" if every else args.labels, scene=args.scene)
    dataset = open_selection(args, registry, "train", labels_for="training")
    cache = open_cache(args, registry)
    for name in names:  # every category's parameters are checked before any feature work
        make_segmenter(registry, name, cache.extractor.feature_names)
    with backend(args):
        frames = cache.load_all(dataset, jobs=args.jobs, region_maps=False)
        if every:
            names, untrainable = trainable_categories(
                registry, frames, names, cache.extractor.feature_names
            )
            for name in untrainable:
                print(
                    f"{name:>16}: skipped, no training region of its class in the training frames"
                )
        rows = train_categories(
            registry,
            cache,
            frames,
            names,
            args.models,
            jobs=args.jobs,
            reuse=not args.retrain,
            threads=args.threads,
        )
    for r in rows:
        print(f"{r['category']:>16}: {_trained_line(r)}")
    print(f"models in {args.models}")
    return 0


def _trained_line(row: dict) -> str:
    if row.get("reused"):
        return "up to date (same frames, features and parameters), kept"
    unary, crf = row.get("holdout_jaccard_unary", 0), row.get("holdout_jaccard_crf", 0)
    return (
        f"{row['positives']} positive / {row['negatives']} negative regions, "
        f"held-out Jaccard unary {format_percent(100 * unary)} -> CRF "
        f"{format_percent(100 * crf)} percent"
    )


def _in_percent(row: dict) -> dict:
    """An :func:`~rlseg_core.segmenter.loading.evaluate_binary` row with its Jaccards (fractions)
    in percent."""
    return {k: 100 * v if k.startswith("jaccard_") else v for k, v in row.items()}


def cmd_eval_binary(args) -> int:
    from rlseg_core.pipeline.dataset import warn_in_sample
    from rlseg_core.segmenter.label_space import registry_with_label_space
    from rlseg_core.segmenter.loading import load_models, trained_categories
    from rlseg_core.segmenter.pack import models_folder
    from rlseg_core.training.categories import evaluate_binary, mean_row

    folder = models_folder(args.models)
    registry = registry_with_label_space(open_registry(args), folder)
    dataset = open_selection(args, registry, args.split, labels_for="scoring")
    cache = open_cache(args, registry)
    names = registry.choose(args.labels, args.scene, trained=trained_categories(folder))
    models = load_models(registry, folder, names, cache.extractor)
    frames = cache.load_all(dataset, jobs=args.jobs)
    in_sample = warn_in_sample(folder, frames)
    rows = evaluate_binary(models, frames, mirrors=mirror_features(args, cache, dataset))
    rows, summary = [_in_percent(r) for r in rows], _in_percent(mean_row(rows))
    if args.json:
        result = {"split": args.split, "frames": len(frames), "flip_average": args.flip_average}
        result |= {"in_sample_frames": in_sample, "units": "percent"}
        result |= {"categories": rows, "mean": summary}
        print(json.dumps(result, indent=2))
        return 0
    print(f"pooled Jaccard on {len(frames)} frames (percent):")
    print(f"{'category':>16} {'frames':>6} {'unary':>7} {'crf':>7}")
    for r in rows + [summary]:
        frames_with = r.get("frames_with_class", "")
        print(
            f"{r['category']:>16} {frames_with:>6} {format_percent(r['jaccard_unary']):>7} "
            f"{format_percent(r['jaccard_crf']):>7}"
        )
    return 0


def cmd_train_policy(args) -> int:
    from rlseg_core.combine.policy import make_policy, save_policy
    from rlseg_core.combine.scenario import scenario_for
    from rlseg_core.experiments.figures import plot_policy_weights
    from rlseg_core.pipeline.run import observe_frames
    from rlseg_core.segmenter.label_space import registry_with_label_space
    from rlseg_core.segmenter.loading import load_models
    from rlseg_core.segmenter.pack import models_folder
    from rlseg_core.training.scenes import cross_validate

    registry = registry_with_label_space(open_registry(args), models_folder(args.models))
    scenario = scenario_for(registry, registry.choose(labels=args.labels, scene=args.scene))
    scenario.reward = args.reward
    dataset = open_selection(args, registry, args.split, args.scene, labels_for="learning a policy")
    cache = open_cache(args, registry)
    models = load_models(registry, models_folder(args.models), scenario.names, cache.extractor)
    frames = cache.load_all(dataset, jobs=args.jobs)
    mirrors = mirror_features(args, cache, dataset)
    observations = observe_frames(frames, models, jobs=args.jobs, mirrors=mirrors)
    summary = {}
    if args.folds > 1:
        others = [p for p in SCENE_POLICIES if p != args.policy]
        result = cross_validate(
            registry, scenario, observations, [args.policy, *others], folds=args.folds
        )
        print(
            f"{args.folds}-fold cross-validation on {len(observations)} frames, mean reward "
            f"after 0 (background only) ..{scenario.k} actions:"
        )
        for name in [args.policy, *others]:
            print(f"{name:>15}: " + " ".join(f"{v:.3f}" for v in result[name]["curve"]))
            summary[name] = result[name]["curve"]
    policy = make_policy(registry, args.policy, scenario).fit(observations)
    extra = {
        "cross_validation": summary,
        "frames": [o.features.frame_id for o in observations],
        "frame_keys": sorted(o.features.content_key for o in observations),
        "flip_average": args.flip_average,
    }
    save_policy(args.output, policy, scene=args.scene, extra=extra)
    if policy.weights is not None:
        plot_policy_weights(Path(args.output).with_suffix(".png"), policy.weights, scenario.actions)
    print(f"policy '{args.policy}' for {scenario.actions} written to {args.output}")
    return 0


def _add_category_choice(p, every: str):
    """``--labels`` (also named ``--categories``; ``every`` says what 'all' means) or
    ``--scene``, as segment and evaluate choose categories; returns their exclusive group."""
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--labels", "--categories", dest="labels", help=f"comma-separated categories ({every})"
    )
    which.add_argument("--scene", help="the background and this scene's objects")
    return which


def add_commands(sub, parents) -> None:
    """Register this module's sub-commands on ``sub``."""
    on_work = [parents.common, parents.data, parents.work]
    p = sub.add_parser(
        "train", parents=on_work, help="train category segmenters on the train split"
    )
    add_models_option(p)
    which = _add_category_choice(p, "'all': every registered one, as --all")
    which.add_argument("--all", action="store_true", help="every registered category")
    p.add_argument(
        "--retrain", action="store_true", help="retrain categories whose model is up to date"
    )
    p.add_argument(
        "--threads",
        type=positive_int,
        help="native (OpenMP, BLAS) threads per category job (default: the cores shared out "
        "among the --jobs, at most $OMP_NUM_THREADS; threads that outnumber the free cores "
        "slow boosting down)",
    )
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "eval-binary", parents=on_work, help="per-category Jaccard, unary only vs CRF"
    )
    add_models_option(p, required=False)
    add_split_option(p, "test")
    _add_category_choice(p, "default or 'all': every trained one")
    p.add_argument("--json", action="store_true")
    add_flip_average_option(p, "(as segment and evaluate do)")
    p.set_defaults(func=cmd_eval_binary)

    p = sub.add_parser(
        "train-policy", parents=on_work, help="learn a combination policy for a scene"
    )
    add_models_option(p, required=False)
    p.add_argument(
        "--scene", required=True, help="scene whose frames train the policy and whose objects act"
    )
    p.add_argument("--labels", help="actions to use instead of the scene's objects")
    add_split_option(
        p, "test", "frames of the scene to learn from (NYUv2 has scene types of test frames only)"
    )
    p.add_argument("--policy", default="lspi", help="policy plugin to train (default: %(default)s)")
    p.add_argument(
        "--folds",
        type=positive_int,
        default=3,
        help="cross-validation folds to report (1: none; default: %(default)s)",
    )
    p.add_argument(
        "--reward",
        choices=["total", "improvement"],
        default="improvement",
        help="reward per learning step: the score's improvement, or the score (the paper's; "
        "default: %(default)s)",
    )
    add_flip_average_option(p, "(learn from the masks segment --flip-average lays)")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=cmd_train_policy)
