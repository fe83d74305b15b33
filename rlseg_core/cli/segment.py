"""Commands that apply trained models: ``segment`` (label maps of one frame or a dataset) and
``evaluate`` (the field's metrics of the combined map)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from rlseg_core.cli.common import (
    add_combination_options,
    add_flip_average_option,
    add_models_option,
    add_split_option,
    mirror_features,
    non_negative_int,
    open_cache,
    open_registry,
    open_selection,
    positive_float,
    refuse_conflicting_choices,
    warn_in_sample,
)
from rlseg_core.errors import RlsegError
from rlseg_core.metrics import format_percent


def _plan(args, registry, extractor):
    """The :class:`~rlseg_core.combine.plan.RunPlan` of ``--models``, ``--labels``/``--scene``
    and ``--policy``/``--policy-file``."""
    from rlseg_core.combine.plan import plan_run

    refuse_conflicting_choices(args)
    return plan_run(
        registry,
        extractor,
        args.models,
        args.labels,
        args.scene,
        args.policy,
        args.policy_file,
        overlap=args.overlap,
        presence_threshold=args.presence_threshold,
        flip_average=args.flip_average,
    )


def _check_outputs(args) -> bool:
    """Whether one frame is segmented (``--rgb``); refuses an output of the wrong kind and,
    for one frame, one that would overwrite another file."""
    from rlseg_core.io.label_images import check_overwritable

    single = bool(args.rgb or args.depth)
    if single and args.output.is_dir():
        raise RlsegError(f"{args.output}: is a folder; with --rgb give an output PNG path")
    if single and args.output.suffix.lower() != ".png":
        raise RlsegError(f"{args.output}: the label map is a PNG; give a path ending in .png")
    if not single and args.output.exists() and not args.output.is_dir():
        raise RlsegError(
            f"{args.output}: is a file; segmenting a dataset writes into an output folder"
        )
    if single and not (args.rgb and args.depth):
        raise RlsegError("give both --rgb and --depth (or a dataset folder)")
    if single:
        check_overwritable([args.output])
    return single


def _camera(args):
    """Intrinsics of ``--intrinsics`` or ``--fx --fy --cx --cy`` (None: NYUv2's, scaled)."""
    from rlseg_core.io.frame import Intrinsics

    given = [args.fx, args.fy, args.cx, args.cy]
    if args.intrinsics and any(v is not None for v in given):
        raise RlsegError("give --intrinsics or --fx --fy --cx --cy, not both")
    if args.intrinsics:
        return Intrinsics.from_json(args.intrinsics)
    if any(v is not None for v in given):
        if any(v is None for v in given):
            raise RlsegError("give all of --fx --fy --cx --cy (pixels of the colour image)")
        return Intrinsics(*given)
    return None


def _segment_file(args, segmenter) -> None:
    """Segment the frame of ``--rgb``/``--depth`` at any size and write its label PNGs."""
    from rlseg_core.io.frame import read_depth, read_rgb

    rgb, depth = read_rgb(args.rgb), read_depth(args.depth, args.depth_scale)
    if depth.shape != rgb.shape[:2]:
        raise RlsegError(
            f"{args.depth}: depth is {depth.shape[1]}x{depth.shape[0]} but {args.rgb} is "
            f"{rgb.shape[1]}x{rgb.shape[0]}; register depth to the colour image first"
        )
    result = segmenter.segment(
        rgb, depth, _camera(args), steps=args.steps, fill=args.fill, source=str(args.depth)
    )
    result.save(args.output, rgb)
    print(f"{args.output}: {' > '.join(result.order)}")


def cmd_segment(args) -> int:
    from rlseg_core.combine.mdp import observe
    from rlseg_core.combine.plan import chosen_fill
    from rlseg_core.combine.play import play_policy
    from rlseg_core.inference import Segmenter
    from rlseg_core.io.label_images import check_overwritable, write_label_png
    from rlseg_core.metrics import region_confusion, scores
    from rlseg_core.regions.features import make_extractor

    single = _check_outputs(args)
    registry = open_registry(args)
    extractor = make_extractor(registry)
    plan = _plan(args, registry, extractor)
    if single:
        _segment_file(args, Segmenter.from_plan(registry, extractor, plan, args.flip_average))
        return 0
    dataset = open_selection(args, registry, args.split, args.scene_filter, whole_if_unsplit=True)
    outputs = [Path(args.output) / f"{frame_id}.png" for frame_id in dataset.ids]
    check_overwritable(outputs)
    cache = open_cache(args, registry)
    features = cache.load_all(dataset, jobs=args.jobs)
    labelled = [f for f in features if f.label_hist is not None]
    warn_in_sample(plan.models_dir, labelled, plan.policy)
    mirrors = mirror_features(args, cache, dataset) or [None] * len(features)
    n, fill = len(registry.class_names), chosen_fill(args.fill, plan.complete)
    conf = np.zeros((n + 1, n + 1), np.int64)
    for k, f in enumerate(tqdm(features, desc="segmenting", disable=len(features) < 2)):
        out = outputs[k]
        obs = observe(f, {name: plan.models[name] for name in plan.played.names}, mirrors[k])
        episode, order = play_policy(
            obs, plan.policy, plan.played, plan.allowed, args.steps, fill=fill
        )
        write_label_png(out, episode.canvas.pixels(), dataset[k].rgb, registry.class_names)
        tqdm.write(f"{out}: {' > '.join(plan.played.background + order)}")
        if f.label_hist is not None:
            conf += region_confusion(f.label_hist, episode.canvas.label, n)
    if conf.sum():
        ids = plan.scored_class_ids(registry)
        print(
            f"{len(features)} frames against their labels, {len(ids)} classes (percent): "
            + _score_line(scores(conf, ids))
        )
    return 0


def cmd_evaluate(args) -> int:

    from rlseg_core.combine.plan import chosen_fill
    from rlseg_core.combine.play import play_policy
    from rlseg_core.experiments.scenes import observe_frames
    from rlseg_core.metrics import region_confusion, scores

    registry = open_registry(args)
    cache = open_cache(args, registry)
    plan = _plan(args, registry, cache.extractor)
    scenario, policy = plan.scenario, plan.policy
    dataset = open_selection(args, registry, args.split, args.scene_filter, labels_for="scoring")
    frames = cache.load_all(dataset, jobs=args.jobs)
    in_sample = warn_in_sample(plan.models_dir, frames, policy)
    mirrors = mirror_features(args, cache, dataset)
    observations = observe_frames(frames, plan.models, jobs=args.jobs, mirrors=mirrors)
    n, fill = len(registry.class_names), chosen_fill(args.fill, plan.complete)
    conf = np.zeros((n + 1, n + 1), np.int64)
    for obs in observations:
        if obs.features.label_hist is None:
            raise RlsegError(f"frame {obs.features.frame_id} has no labels to evaluate against")
        episode, _ = play_policy(obs, policy, plan.played, plan.allowed, fill=fill)
        conf += region_confusion(obs.features.label_hist, episode.canvas.label, n)
    ids = plan.scored_class_ids(registry)
    measured = scores(conf, ids)
    per_class = {registry.class_names[c - 1]: v for c, v in measured["per_class_iou"].items()}
    result = {
        "split": args.split,
        "frames": len(observations),
        "policy": policy.name,
        "fill": fill,
        "overlap": plan.played.overlap,
        "presence_threshold": plan.played.presence_threshold,
        "flip_average": args.flip_average,
        "categories": scenario.names,
        "in_sample_frames": in_sample,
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
    _say_other_scenes(args.scene, args.scene_filter, dataset)
    return 0


def _say_other_scenes(scene: str | None, scene_filter: str | None, dataset) -> None:
    """Say so when a scene's categories were scored on frames of other scenes too."""
    if not scene or scene_filter:
        return
    own = sum(r.scene == scene for r in dataset.records)
    if any(r.scene and r.scene != scene for r in dataset.records):
        print(
            f"(every frame of the selection scored, {own} of the {len(dataset)} of scene "
            f"{scene}; --scene-filter {scene} scores those alone)"
        )


def _print_scores(result: dict, n_classes: int) -> None:
    print(f"{result['frames']} frames, {n_classes} classes, policy {result['policy']} (percent):")
    print(_score_line(result))
    for name, v in result["per_class_iou"].items():
        print(f"{name:>16}: IoU {format_percent(v)}")


def _score_line(m: dict) -> str:
    """Pixel accuracy, mean accuracy, mIoU and fwIoU of :func:`~rlseg_core.metrics.scores`; the
    means of classes none of which has a labelled pixel are said to be undefined."""
    line = (
        f"pixel accuracy {format_percent(m['pixel_accuracy'])}, mean accuracy "
        f"{format_percent(m['mean_accuracy'])}, mIoU {format_percent(m['mean_iou'])}, fwIoU "
        f"{format_percent(m['fw_iou'])}"
    )
    if m["mean_iou"] is None:
        line += " (no labelled pixel of these classes in the frames: their means are undefined)"
    return line


def _add_choice_options(p) -> None:
    """``--labels``, ``--scene``, ``--policy``, ``--policy-file``, ``--overlap``,
    ``--presence-threshold``, ``--fill`` and ``--flip-average``."""
    p.add_argument(
        "--labels",
        help="categories to lay (comma-separated, or 'all': every trained one)",
    )
    p.add_argument("--scene", help="the background and this scene's objects")
    p.add_argument(
        "--policy",
        help="policy plugin by name (default: the models' learned policy of --scene, else "
        "fixed; the learned policy's own name, e.g. lspi, with --scene plays that learned one)",
    )
    p.add_argument("--policy-file", type=Path, help="a learned policy from `rlseg train-policy`")
    add_combination_options(p)
    p.add_argument(
        "--fill",
        action=argparse.BooleanOptionalAction,
        help="give pixels no laid mask covers the most probable laid category, for a complete "
        "map (default: on when every trained category is laid, i.e. without --labels and "
        "--scene or with --labels all; off for a subset or a scene, whose map leaves them 0)",
    )
    add_flip_average_option(
        p, "(a better 40-class map by validation on the train frames; twice the feature work)"
    )


def add_commands(sub, parents) -> None:
    """Register this module's sub-commands on ``sub``."""
    on_work = [parents.common, parents.data, parents.work]
    p = sub.add_parser(
        "segment", parents=on_work, help="segment one RGB-D frame, or a dataset's frames"
    )
    p.add_argument("--rgb", type=Path, help="colour image (instead of a dataset)")
    p.add_argument(
        "--depth",
        type=Path,
        help="depth registered to --rgb: 16-bit PNG/TIFF or integer .npy in --depth-scale units, "
        "or float32 TIFF/.npy in metres",
    )
    p.add_argument(
        "--depth-scale",
        type=positive_float,
        default=1000.0,
        help="integer depth units per metre (default: %(default)s, millimetres)",
    )
    p.add_argument(
        "--intrinsics",
        type=Path,
        help="JSON file with fx, fy, cx, cy (default: NYUv2's colour camera, scaled to the width)",
    )
    for name in ("fx", "fy", "cx", "cy"):
        p.add_argument(f"--{name}", type=float, help=f"colour camera {name} in pixels")
    add_models_option(p, required=False)
    _add_choice_options(p)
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
    add_models_option(p, required=False)
    _add_choice_options(p)
    add_split_option(p, "test")
    p.add_argument("--scene-filter", help="only frames of this scene")
    p.add_argument("--confusion", type=Path, help="write the confusion matrix as a PNG here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_evaluate)
