"""Commands that apply trained models: ``segment`` (label maps of one frame or a dataset) and
``evaluate`` (the field's metrics of the combined map)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rlseg_core.cli.common import (
    add_combination_options,
    add_flip_average_option,
    add_models_option,
    add_split_option,
    non_negative_int,
    open_registry,
    open_selection,
    positive_float,
    refuse_conflicting_choices,
)
from rlseg_core.errors import RlsegError
from rlseg_core.metrics import format_percent


def run_options(args):
    """The :class:`~rlseg_core.pipeline.options.RunOptions` of ``segment``'s and
    ``evaluate``'s arguments."""
    from rlseg_core.pipeline.options import RunOptions

    refuse_conflicting_choices(args)
    return RunOptions(
        models=args.models,
        labels=args.labels,
        scene=args.scene,
        policy=args.policy,
        policy_file=args.policy_file,
        overlap=args.overlap,
        presence_threshold=args.presence_threshold,
        fill=args.fill,
        flip_average=args.flip_average,
        steps=getattr(args, "steps", None),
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
    """The calibration of ``--intrinsics`` or ``--fx --fy --cx --cy`` (None: NYUv2's,
    scaled)."""
    from rlseg_core.io.camera import Calibration, read_calibration
    from rlseg_core.io.frame import Intrinsics

    given = [args.fx, args.fy, args.cx, args.cy]
    if args.intrinsics and any(v is not None for v in given):
        raise RlsegError("give --intrinsics or --fx --fy --cx --cy, not both")
    if args.intrinsics:
        return read_calibration(args.intrinsics)
    if any(v is not None for v in given):
        if any(v is None for v in given):
            raise RlsegError("give all of --fx --fy --cx --cy (pixels of the colour image)")
        return Calibration(Intrinsics(*given), None, "--fx --fy --cx --cy")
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
    result = segmenter.segment(rgb, depth, _camera(args), source=str(args.depth))
    result.save(args.output, rgb)
    print(f"{args.output}: {' > '.join(result.order)}")


def cmd_segment(args) -> int:
    from rlseg_core.pipeline import Segmenter, prepare_run, segment_dataset

    single = _check_outputs(args)
    run = prepare_run(run_options(args), open_registry(args))
    if single:
        _segment_file(args, Segmenter(run))
        return 0
    dataset = open_selection(
        args, run.registry, args.split, args.scene_filter, whole_if_unsplit=True
    )
    measured = segment_dataset(run, dataset, args.output, run.cache(args.cache), jobs=args.jobs)
    if measured is not None and measured.confusion.sum():
        print(
            f"{measured.frames} frames against their labels, {len(measured.class_ids)} classes "
            "(percent): " + _score_line(measured.as_dict())
        )
    return 0


def cmd_evaluate(args) -> int:
    from rlseg_core.pipeline import evaluate, prepare_run

    run = prepare_run(run_options(args), open_registry(args))
    dataset = open_selection(
        args, run.registry, args.split, args.scene_filter, labels_for="scoring"
    )
    measured = evaluate(run, dataset, run.cache(args.cache), jobs=args.jobs)
    result = {
        "split": args.split,
        "frames": measured.frames,
        "policy": run.policy.name,
        "fill": run.fill(),
        "overlap": run.played.overlap,
        "presence_threshold": run.played.presence_threshold,
        "flip_average": run.options.flip_average,
        "categories": run.scenario.names,
        **measured.as_dict(),
    }
    if args.confusion:
        from rlseg_core.experiments.figures import plot_confusion

        plot_confusion(
            args.confusion, measured.confusion, measured.class_ids, run.registry.class_names
        )
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    _print_scores(result, len(measured.class_ids))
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
    if m.get("mean_iou_interval"):
        low, high = m["mean_iou_interval"]
        line += f" (mIoU's 90% interval over the frames {low:.1f} to {high:.1f})"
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
        help="the colour camera's intrinsics: rlseg's JSON (fx, fy, cx, cy, optionally width and "
        "height), Open3D's PinholeCameraIntrinsic JSON or a ROS CameraInfo YAML (default: "
        "NYUv2's colour camera, scaled to the width)",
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
