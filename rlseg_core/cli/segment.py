"""Commands that apply trained models: ``segment`` (label maps of one frame or a dataset) and
``evaluate`` (the field's metrics of the combined map)."""

from __future__ import annotations

import json
from pathlib import Path

from rlseg_core.cli.common import (
    add_models_option,
    add_split_option,
    non_negative_int,
    open_cache,
    open_data,
    open_registry,
    positive_float,
    refuse_conflicting_choices,
)
from rlseg_core.errors import RlsegError


def _prepare(args, registry, extractor):
    """The scenario, models, policy, allowed actions and played scenario of
    ``--labels``/``--scene`` and ``--policy[-file]``."""
    from rlseg_core.combine.policy import choose_policy
    from rlseg_core.combine.scenario import scenario_for
    from rlseg_core.segmenter.training import load_models, trained_categories

    names = registry.choose(args.labels, args.scene, trained=trained_categories(args.models))
    scenario = scenario_for(registry, names)
    models = load_models(registry, args.models, scenario.names, extractor)
    policy, allowed, played = choose_policy(registry, scenario, args.policy, args.policy_file)
    return scenario, models, policy, allowed, played


def _check_outputs(args) -> bool:
    """Whether one frame is segmented (``--rgb``); refuses an output of the wrong kind."""
    single = bool(args.rgb or args.depth)
    if single and args.output.is_dir():
        raise RlsegError(f"{args.output}: is a folder; with --rgb give an output PNG path")
    if not single and args.output.exists() and not args.output.is_dir():
        raise RlsegError(
            f"{args.output}: is a file; segmenting a dataset writes into an output folder"
        )
    if single and not (args.rgb and args.depth):
        raise RlsegError("give both --rgb and --depth (or a dataset folder)")
    return single


def _single_frame(args):
    """The frame of ``--rgb``/``--depth``/``--intrinsics``."""
    from rlseg_core.io.frame import (
        Intrinsics,
        RGBDFrame,
        nyuv2_intrinsics,
        read_depth,
        read_rgb,
    )

    rgb, depth = read_rgb(args.rgb), read_depth(args.depth, args.depth_scale)
    if depth.shape != rgb.shape[:2]:
        raise RlsegError(
            f"{args.depth}: depth is {depth.shape[1]}x{depth.shape[0]} but {args.rgb} is "
            f"{rgb.shape[1]}x{rgb.shape[0]}; they must match"
        )
    if args.intrinsics:
        intrinsics = Intrinsics.from_json(args.intrinsics)
    else:
        intrinsics = nyuv2_intrinsics(rgb.shape[1])
    return RGBDFrame(rgb, depth, intrinsics, frame_id=Path(args.rgb).stem, source=str(args.rgb))


def cmd_segment(args) -> int:
    from rlseg_core.combine.play import segment_features
    from rlseg_core.io.label_images import write_label_png
    from rlseg_core.regions.features import make_extractor

    refuse_conflicting_choices(args)
    single = _check_outputs(args)
    registry = open_registry(args)
    extractor = make_extractor(registry)
    _, models, policy, allowed, played = _prepare(args, registry, extractor)
    if single:
        frame = _single_frame(args)
        features, out_paths = [extractor.extract(frame)], [Path(args.output)]
        rgb_of = lambda k: frame.rgb  # noqa: E731 - the one frame is read already
    else:
        dataset = open_data(args, registry).subset(args.split, scenes=args.scene_filter)
        features = open_cache(args, registry).load_all(dataset, jobs=args.jobs)
        out_paths = [Path(args.output) / f"{fid}.png" for fid in dataset.ids]
        rgb_of = lambda k: dataset[k].rgb  # noqa: E731 - read each frame only when it is drawn
    for k, (f, out) in enumerate(zip(features, out_paths, strict=True)):
        label, order, _ = segment_features(f, models, policy, played, allowed, args.steps)
        write_label_png(out, label, rgb_of(k), registry.class_names)
        print(f"{out}: {' > '.join(played.background + order)}")
    return 0


def cmd_evaluate(args) -> int:
    import numpy as np

    from rlseg_core.combine.play import play_policy
    from rlseg_core.experiments.scenes import observe_frames
    from rlseg_core.metrics import region_confusion, scores

    refuse_conflicting_choices(args)
    if not args.policy and not args.policy_file:
        args.policy = "fixed"
    registry = open_registry(args)
    cache = open_cache(args, registry)
    scenario, models, policy, allowed, played = _prepare(args, registry, cache.extractor)
    dataset = open_data(args, registry).subset(args.split, scenes=args.scene_filter)
    observations = observe_frames(cache.load_all(dataset, jobs=args.jobs), models, jobs=args.jobs)
    n = len(registry.class_names)
    conf = np.zeros((n + 1, n + 1), np.int64)
    for obs in observations:
        if obs.features.label_hist is None:
            raise RlsegError(f"frame {obs.features.frame_id} has no labels to evaluate against")
        episode, _ = play_policy(obs, policy, played, allowed)
        conf += region_confusion(obs.features.label_hist, episode.canvas.label, n)
    every = isinstance(args.labels, str) and args.labels.strip() == "all"
    if every:
        ids = list(range(1, n + 1))
    else:
        ids = [registry.category(name).class_id for name in scenario.names]
    measured = scores(conf, ids)
    per_class = {registry.class_names[c - 1]: v for c, v in measured["per_class_iou"].items()}
    result = {
        "split": args.split,
        "frames": len(observations),
        "policy": policy.name,
        "categories": scenario.names,
        **measured,
        "per_class_iou": per_class,
    }
    if args.confusion:
        from rlseg_core.experiments.figures import plot_confusion

        plot_confusion(args.confusion, conf, ids, registry.class_names)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    _print_scores(result, len(ids))
    return 0


def _print_scores(result: dict, n_classes: int) -> None:
    print(f"{result['frames']} frames, {n_classes} classes, policy {result['policy']} (percent):")
    print(
        f"pixel accuracy {result['pixel_accuracy']:.1f}, "
        f"mean accuracy {result['mean_accuracy']:.1f}, "
        f"mIoU {result['mean_iou']:.1f}, fwIoU {result['fw_iou']:.1f}"
    )
    for name, v in result["per_class_iou"].items():
        print(f"{name:>16}: IoU {'-' if v is None else f'{v:.1f}'}")


def _add_choice_options(p, policy_default: str) -> None:
    """``--labels``, ``--scene``, ``--policy`` and ``--policy-file``."""
    p.add_argument(
        "--labels",
        help="categories to lay (comma-separated, or 'all': every trained one)",
    )
    p.add_argument("--scene", help="the background and this scene's objects")
    p.add_argument("--policy", help=f"policy plugin by name (default: {policy_default})")
    p.add_argument("--policy-file", type=Path, help="a learned policy from `rlseg train-policy`")


def add_commands(sub, parents) -> None:
    """Register this module's sub-commands on ``sub``."""
    on_work = [parents.common, parents.data, parents.work]
    p = sub.add_parser(
        "segment", parents=on_work, help="segment one RGB-D frame, or a dataset's frames"
    )
    p.add_argument("--rgb", type=Path, help="colour image (instead of a dataset)")
    p.add_argument("--depth", type=Path, help="16-bit depth PNG (with --rgb)")
    p.add_argument(
        "--depth-scale",
        type=positive_float,
        default=1000.0,
        help="depth PNG units per metre (default: %(default)s)",
    )
    p.add_argument(
        "--intrinsics", type=Path, help="intrinsics.json (default: NYUv2's, scaled to the width)"
    )
    add_models_option(p)
    _add_choice_options(p, "the registry's")
    p.add_argument("--steps", type=non_negative_int, help="lay only the first K objects")
    add_split_option(p, "test", "with a dataset: which frames")
    p.add_argument("--scene-filter", help="with a dataset: only frames of this scene")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        type=Path,
        help="output PNG (single frame) or folder (dataset)",
    )
    p.set_defaults(func=cmd_segment)

    p = sub.add_parser(
        "evaluate",
        parents=on_work,
        help="pixel accuracy, mean accuracy, mIoU, fwIoU of the combined map",
    )
    add_models_option(p)
    _add_choice_options(p, "fixed")
    add_split_option(p, "test")
    p.add_argument("--scene-filter", help="only frames of this scene")
    p.add_argument("--confusion", type=Path, help="write the confusion matrix as a PNG here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_evaluate)
