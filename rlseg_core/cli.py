"""The ``rlseg`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
from pathlib import Path

from .dataset import sample_dataset_path
from .errors import RlsegError


def _registry(args):
    from .registry import Registry

    return Registry(args.registry, blocked=args.block or ())


def _dataset(args, registry):
    from .dataset import open_dataset

    options = {"class_mapping": args.class_mapping} if getattr(args, "class_mapping", None) else {}
    return open_dataset(args.data or sample_dataset_path(), registry.host, **options)


def cmd_plugins(args) -> int:
    registry = _registry(args)
    plugins = registry.host.plugins()
    by_plugin: dict[str, list[str]] = {}
    for cat in registry.categories.values():
        by_plugin.setdefault(cat.plugin, []).append(cat.name)
    for p in plugins:
        if p["name"] in by_plugin:
            p["provides"]["categories"] = sorted(by_plugin[p["name"]])
    if args.json:
        print(json.dumps(plugins, indent=2))
        return 0
    for p in plugins:
        origin = f"{p['distribution']} {p['version']}" if p["distribution"] else "(registered directly)"
        print(f"{p['name']}  [{p['module']}, {origin}]")
        for kind, names in p["provides"].items():
            print(f"    {kind}: {', '.join(names)}")
    return 0


def cmd_data_info(args) -> int:
    registry = _registry(args)
    info = _dataset(args, registry).info()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['source']}: {info['frames']} frames ({info['labelled_frames']} labelled)")
    print("splits: " + ", ".join(f"{k} {v}" for k, v in info["splits"].items()))
    for problem in info["problems"]:
        print(f"problem: {problem}")
    if info["scenes"]:
        print("scenes: " + ", ".join(f"{k} {v}" for k, v in info["scenes"].items()))
    total = sum(info["class_pixels"].values()) or 1
    top = sorted(info["class_pixels"].items(), key=lambda kv: -kv[1])
    print("pixels per class: " + ", ".join(f"{k} {100 * v / total:.1f}%" for k, v in top if v))
    return 1 if info["problems"] else 0


def cmd_data_show(args) -> int:
    from .viz import colour_depth, colour_labels, label_palette, save_panels

    registry = _registry(args)
    dataset = _dataset(args, registry)
    frame = _frame_by_index(dataset, args.index)
    n = len(registry.class_names)
    panels, titles = [frame.rgb, colour_depth(frame.depth)], [f"rgb {frame.frame_id}", "depth (m)"]
    legend = None
    if frame.label is not None:
        panels.append(colour_labels(frame.label, n))
        titles.append("labels")
        palette = label_palette(n)
        present = [int(c) for c in sorted(set(frame.label.ravel().tolist())) if c]
        legend = {registry.class_names[c - 1]: palette[c] for c in present}
    save_panels(args.output, panels, titles, legend)
    print(args.output)
    return 0


def _cache(args, registry):
    from .cache import FeatureCache
    from .features import make_extractor

    return FeatureCache(args.cache or registry.config.defaults["cache_dir"], make_extractor(registry))


def _backend(args):
    """A joblib ``parallel_config`` for ``--backend`` (a Dask client is made for ``dask``)."""
    from joblib import parallel_config

    if getattr(args, "backend", "loky") != "dask":
        return parallel_config(backend="loky")
    try:
        from dask.distributed import Client
    except ImportError:
        raise RlsegError("--backend dask needs the 'dask' extra: pip install 'rlseg[dask]'") from None
    if not args.scheduler:
        raise RlsegError("--backend dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    args._client = Client(args.scheduler)
    return parallel_config(backend="dask")


def cmd_features(args) -> int:
    registry = _registry(args)
    dataset = _dataset(args, registry).subset(args.split)
    cache = _cache(args, registry)
    with _backend(args):
        done = cache.fill(dataset, jobs=args.jobs)
    print(f"{cache.folder}: {len(dataset)} frames, {done} computed, {len(dataset) - done} already cached")
    return 0


def cmd_superpixels(args) -> int:
    import numpy as np

    from .features import make_extractor
    from .superpixels import PLANE
    from .viz import draw_boundaries, save_panels

    registry = _registry(args)
    frame = _frame_by_index(_dataset(args, registry), args.index)
    extractor = make_extractor(registry, superpixelizer=args.superpixelizer)
    _, sp = extractor.superpixels(frame)
    colours = np.where((sp.kinds == PLANE)[:, None], np.array([255, 40, 40], np.uint8), np.array([40, 230, 255], np.uint8))
    n_planes = int((sp.kinds == PLANE).sum())
    save_panels(args.output, [draw_boundaries(frame.rgb, sp.labels, colours)],
                [f"{frame.frame_id}: {sp.n_regions} regions ({n_planes} planar: red, {sp.n_regions - n_planes} SLIC: cyan)"], panel_width=7.0)
    print(args.output)
    return 0


def _categories(args, registry) -> list[str]:
    if getattr(args, "all", False):
        return list(registry.categories)
    if getattr(args, "scene", None):
        return registry.background + registry.scene_objects(args.scene)
    if getattr(args, "categories", None):
        return registry.select(args.categories)
    raise RlsegError("choose what to train: --categories a,b,... | --scene S | --all")


def cmd_train(args) -> int:
    from .trainer import train_categories, trainable_categories

    registry = _registry(args)
    names = _categories(args, registry)
    dataset = _dataset(args, registry).subset("train")
    cache = _cache(args, registry)
    with _backend(args):
        frames = cache.load_all(dataset, jobs=args.jobs)
        if args.all:
            names, untrainable = trainable_categories(registry, frames, names)
            for name in untrainable:
                print(f"{name:>16}: skipped, no labelled pixel of its class in the training frames")
        rows = train_categories(registry, cache, frames, names, args.models, jobs=args.jobs, reuse=not args.retrain)
    for r in rows:
        if r.get("reused"):
            print(f"{r['category']:>16}: up to date (same frames, features and parameters), kept")
            continue
        print(f"{r['category']:>16}: {r['positives']} positive / {r['negatives']} negative regions, held-out Jaccard unary {r.get('holdout_jaccard_unary', 0):.3f} -> CRF {r.get('holdout_jaccard_crf', 0):.3f}")
    print(f"models in {args.models}")
    return 0


def cmd_eval_binary(args) -> int:
    from .trainer import evaluate_binary, load_segmenter, mean_row

    registry = _registry(args)
    dataset = _dataset(args, registry).subset(args.split)
    cache = _cache(args, registry)
    names = registry.select(args.categories) if args.categories else sorted(p.name for p in Path(args.models).iterdir() if (p / "manifest.json").is_file())
    if not names:
        raise RlsegError(f"{args.models}: no trained category models found")
    models = {n: load_segmenter(registry, args.models, n, cache.extractor) for n in names}
    frames = cache.load_all(dataset, jobs=args.jobs)
    rows = evaluate_binary(models, frames)
    summary = mean_row(rows)
    if args.json:
        print(json.dumps({"split": args.split, "frames": len(frames), "categories": rows, "mean": summary}, indent=2))
        return 0
    print(f"{'category':>16} {'frames':>6} {'unary':>7} {'crf':>7}")
    for r in rows + [summary]:
        print(f"{r['category']:>16} {r.get('frames_with_class', ''):>6} {r['jaccard_unary']:7.3f} {r['jaccard_crf']:7.3f}")
    return 0


def _refuse_conflicting_choices(args) -> None:
    """Refuse options of ``segment`` and ``evaluate`` that would silently override one another."""
    if args.policy and args.policy_file:
        raise RlsegError("give --policy or --policy-file, not both (a policy file names its own policy)")
    if args.labels and args.scene:
        raise RlsegError("give --labels or --scene, not both (--scene means the background and that scene's objects)")


def cmd_evaluate(args) -> int:
    import numpy as np

    from .experiment import observe_frames
    from .metrics import region_confusion, scores
    from .pipeline import choose_policy, load_models, play_policy, run_scenario, trained_categories

    _refuse_conflicting_choices(args)
    registry = _registry(args)
    cache = _cache(args, registry)
    scenario = run_scenario(registry, labels=args.labels, scene=args.scene, trained=trained_categories(args.models))
    models = load_models(registry, args.models, scenario.names, cache.extractor)
    policy, allowed, played = choose_policy(registry, scenario, args.policy or ("fixed" if not args.policy_file else None), args.policy_file)
    dataset = _dataset(args, registry).subset(args.split, scenes=args.scene_filter)
    observations = observe_frames(cache.load_all(dataset, jobs=args.jobs), models, jobs=args.jobs)
    n = len(registry.class_names)
    conf = np.zeros((n + 1, n + 1), np.int64)
    for obs in observations:
        if obs.features.label_hist is None:
            raise RlsegError(f"frame {obs.features.frame_id} has no labels to evaluate against")
        episode, _ = play_policy(obs, policy, played, allowed)
        conf += region_confusion(obs.features.label_hist, episode.canvas.label, n)
    every = isinstance(args.labels, str) and args.labels.strip() == "all"
    ids = list(range(1, n + 1)) if every else [registry.category(name).class_id for name in scenario.names]
    result = scores(conf, ids)
    result = {"split": args.split, "frames": len(observations), "policy": policy.name, "categories": scenario.names, **result,
              "per_class_iou": {registry.class_names[c - 1]: v for c, v in result["per_class_iou"].items()}}
    if args.confusion:
        from .viz import plot_confusion

        plot_confusion(args.confusion, conf, ids, registry.class_names)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{result['frames']} frames, {len(ids)} classes, policy {policy.name} (percent):")
    print(f"pixel accuracy {result['pixel_accuracy']:.1f}, mean accuracy {result['mean_accuracy']:.1f}, "
          f"mIoU {result['mean_iou']:.1f}, fwIoU {result['fw_iou']:.1f}")
    for name, v in result["per_class_iou"].items():
        print(f"{name:>16}: IoU {'-' if v is None else f'{v:.1f}'}")
    return 0


SCENE_POLICIES = ["lspi", "fixed", "random", "oracle", "max-confidence"]


def cmd_train_policy(args) -> int:
    from .experiment import cross_validate, make_policy, observe_frames
    from .pipeline import load_models, run_scenario
    from .policy import save_policy
    from .viz import plot_policy_weights

    registry = _registry(args)
    scenario = run_scenario(registry, labels=args.labels, scene=args.scene)
    scenario.reward = args.reward
    dataset = _dataset(args, registry).subset(args.split, scenes=args.scene)
    if len(dataset) == 0:
        raise RlsegError(f"no {args.split} frames of scene '{args.scene}' in {dataset.source}")
    cache = _cache(args, registry)
    models = load_models(registry, args.models, scenario.names, cache.extractor)
    observations = observe_frames(cache.load_all(dataset, jobs=args.jobs), models, jobs=args.jobs)
    summary = {}
    if args.folds > 1:
        result = cross_validate(registry, scenario, observations, [args.policy] + [p for p in SCENE_POLICIES if p != args.policy], folds=args.folds)
        print(f"{args.folds}-fold cross-validation on {len(observations)} frames, mean reward after 0 (background only) ..{scenario.k} actions:")
        for name in [p for p in result if p != "folds"]:
            print(f"{name:>15}: " + " ".join(f"{v:.3f}" for v in result[name]["curve"]))
            summary[name] = result[name]["curve"]
    policy = make_policy(registry, args.policy, scenario).fit(observations)
    save_policy(args.output, policy, scene=args.scene, extra={"cross_validation": summary, "frames": [o.features.frame_id for o in observations]})
    if hasattr(policy, "weights"):
        plot_policy_weights(Path(args.output).with_suffix(".png"), policy.weights, scenario.actions)
    print(f"policy '{args.policy}' for {scenario.actions} written to {args.output}")
    return 0


def cmd_segment(args) -> int:
    from .features import make_extractor
    from .frame import Intrinsics, RGBDFrame, nyuv2_intrinsics, read_depth, read_rgb
    from .pipeline import choose_policy, load_models, run_scenario, segment_features, trained_categories

    _refuse_conflicting_choices(args)
    single = bool(args.rgb or args.depth)
    if single and args.output.is_dir():
        raise RlsegError(f"{args.output}: is a folder; with --rgb give an output PNG path")
    if not single and args.output.exists() and not args.output.is_dir():
        raise RlsegError(f"{args.output}: is a file; segmenting a dataset writes into an output folder")
    registry = _registry(args)
    extractor = make_extractor(registry)
    scenario = run_scenario(registry, labels=args.labels, scene=args.scene, trained=trained_categories(args.models))
    models = load_models(registry, args.models, scenario.names, extractor)
    policy, allowed, played = choose_policy(registry, scenario, args.policy, args.policy_file)
    if single:
        if not (args.rgb and args.depth):
            raise RlsegError("give both --rgb and --depth (or a dataset folder)")
        rgb, depth = read_rgb(args.rgb), read_depth(args.depth, args.depth_scale)
        if depth.shape != rgb.shape[:2]:
            raise RlsegError(f"{args.depth}: depth is {depth.shape[1]}x{depth.shape[0]} but {args.rgb} is {rgb.shape[1]}x{rgb.shape[0]}; they must match")
        intrinsics = Intrinsics.from_json(args.intrinsics) if args.intrinsics else nyuv2_intrinsics(rgb.shape[1])
        frame = RGBDFrame(rgb, depth, intrinsics, frame_id=Path(args.rgb).stem, source=str(args.rgb))
        features, out_paths, rgb_of = [extractor.extract(frame)], [Path(args.output)], lambda k: frame.rgb
    else:
        dataset = _dataset(args, registry).subset(args.split, scenes=args.scene_filter)
        features = _cache(args, registry).load_all(dataset, jobs=args.jobs)
        out_paths = [Path(args.output) / f"{fid}.png" for fid in dataset.ids]
        rgb_of = lambda k: dataset[k].rgb  # noqa: E731 - read each frame only when it is drawn
    for k, (f, out) in enumerate(zip(features, out_paths)):
        label, order, _ = segment_features(f, models, policy, played, allowed, args.steps)
        _write_segmentation(out, label, rgb_of(k), registry)
        print(f"{out}: {' > '.join(played.background + order)}")
    return 0


def _reproduce(args, config, data) -> int:
    import time

    from .dataset import open_dataset
    from .reproduce import Reproduction

    registry = _registry(args)
    dataset = open_dataset(data, registry.host)
    t = time.perf_counter()
    with _backend(args):
        run = Reproduction(registry, dataset, args.out, config, cache_dir=args.cache, models_dir=args.models)
        run.command = "rlseg " + " ".join(sys.argv[1:]) if Path(sys.argv[0]).name == "rlseg" else f"rlseg {args.command}"
        results = run.run()
    print(f"report: {Path(args.out) / 'report.md'} ({time.perf_counter() - t:.0f} s; steps run: {', '.join(results['steps_run']) or 'none'})")
    return 0


def cmd_reproduce(args) -> int:
    from .reproduce import ReproduceConfig

    config = ReproduceConfig(scenes=[s.strip() for s in args.scenes.split(",")] if args.scenes else None, folds=args.folds, jobs=args.jobs,
                             control_sets=not args.no_control)
    return _reproduce(args, config, args.data or sample_dataset_path())


def cmd_demo(args) -> int:
    from .reproduce import ReproduceConfig

    config = ReproduceConfig(scenes=["bedroom", "living_room"], folds=2, jobs=args.jobs, qualitative_frames=3)
    return _reproduce(args, config, sample_dataset_path())


def _write_segmentation(path: Path, label, rgb, registry) -> None:
    """A palette PNG of class ids at ``path`` and an overlay PNG beside it."""
    import numpy as np
    from PIL import Image

    from .atomic import write_json, write_with
    from .viz import colour_labels, label_palette

    n = len(registry.class_names)
    image = Image.fromarray(label.astype(np.uint8), mode="P")
    image.putpalette(label_palette(n).ravel().tolist())
    write_with(path, lambda tmp: image.save(tmp, format="PNG"))
    overlay = (0.45 * rgb + 0.55 * colour_labels(label, n)).astype(np.uint8)
    write_with(path.with_name(path.stem + "_overlay.png"), lambda tmp: Image.fromarray(overlay).save(tmp, format="PNG"))
    palette = label_palette(n)
    legend = {int(c): {"name": registry.class_names[c - 1] if c else "(none)", "rgb": [int(v) for v in palette[c]]}
              for c in np.unique(label)}
    write_json(path.with_name(path.stem + "_legend.json"), legend)


def _frame_by_index(dataset, index):
    fid = f"{int(index):04d}"
    if fid in dataset.ids:
        return dataset.frame(fid)
    raise RlsegError(f"{dataset.source}: no frame with index {index} (ids run {dataset.ids[0]}..{dataset.ids[-1]})")


def _number(kind, check, expected):
    """An argparse type: ``kind(text)`` satisfying ``check``, else an error saying ``expected``."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not check(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


_positive_int = _number(int, lambda v: v >= 1, "an integer of at least 1")
_at_least_two = _number(int, lambda v: v >= 2, "an integer of at least 2")
_non_negative_int = _number(int, lambda v: v >= 0, "an integer of at least 0")
_positive_float = _number(float, lambda v: math.isfinite(v) and v > 0, "a finite number above 0")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``rlseg`` sub-command."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--registry", help="registry.yaml to use (default: $RLSEG_REGISTRY or the built-in one)")
    common.add_argument("--block", action="append", metavar="PLUGIN", help="do not load this plugin (repeatable)")
    common.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    common.add_argument("--debug", action="store_true", help="show the full traceback of an error")

    parser = argparse.ArgumentParser(prog="rlseg", description="Semantic segmentation of indoor RGB-D images by combining per-category binary segmenters.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"rlseg {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plugins", parents=[common], help="list installed plugins and what they register")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_plugins)

    data = sub.add_parser("data", help="inspect a dataset").add_subparsers(dest="data_command", required=True)
    data_args = argparse.ArgumentParser(add_help=False)
    data_args.add_argument("data", type=Path, nargs="?", default=None, help="dataset folder or nyu_depth_v2_labeled.mat (default: the bundled 40-frame NYUv2 sample)")
    data_args.add_argument("--class-mapping", type=Path, help="classMapping40.mat for the official .mat file")
    p = data.add_parser("info", parents=[common, data_args], help="frame counts per split and scene, pixels per class")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_data_info)
    p = data.add_parser("show", parents=[common, data_args], help="draw rgb | depth | labels of one frame")
    p.add_argument("--index", required=True, type=_positive_int, help="frame index (1-based, as in the .mat)")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=cmd_data_show)
    p = sub.add_parser("superpixels", parents=[common, data_args], help="draw the superpixels of one frame")
    p.add_argument("--index", required=True, type=_positive_int)
    p.add_argument("--superpixelizer", help="superpixelizer plugin (default: the registry's)")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=cmd_superpixels)

    work = argparse.ArgumentParser(add_help=False)
    work.add_argument("--cache", help="feature cache folder (default: the registry's cache_dir)")
    work.add_argument("--jobs", type=_positive_int, default=1, help="parallel workers (default: %(default)s)")
    work.add_argument("--backend", choices=["loky", "dask"], default="loky", help="joblib backend")
    work.add_argument("--scheduler", help="Dask scheduler address for --backend dask")

    p = sub.add_parser("features", parents=[common, data_args, work], help="compute and cache per-region features")
    p.add_argument("--split", choices=["train", "test", "all"], default="all")
    p.set_defaults(func=cmd_features)

    p = sub.add_parser("train", parents=[common, data_args, work], help="train category segmenters on the train split")
    p.add_argument("--models", required=True, type=Path, help="models folder (one subfolder per category)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--categories", help="comma-separated category names")
    which.add_argument("--scene", help="the background classes and the scene's objects")
    which.add_argument("--all", action="store_true", help="every registered category")
    p.add_argument("--retrain", action="store_true", help="retrain categories whose stored model is already up to date")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval-binary", parents=[common, data_args, work], help="per-category Jaccard, unary only vs CRF")
    p.add_argument("--models", required=True, type=Path)
    p.add_argument("--split", choices=["train", "test", "all"], default="test")
    p.add_argument("--categories", help="comma-separated (default: every trained category)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_eval_binary)
    p = sub.add_parser("evaluate", parents=[common, data_args, work], help="pixel accuracy, mean accuracy, mIoU, fwIoU of the combined map")
    p.add_argument("--models", required=True, type=Path)
    p.add_argument("--labels", help="categories to lay (comma-separated, or 'all': every trained one, scored over every class)")
    p.add_argument("--scene", help="the background and this scene's objects")
    p.add_argument("--policy", help="policy plugin by name (default: fixed)")
    p.add_argument("--policy-file", type=Path, help="a learned policy from `rlseg train-policy`")
    p.add_argument("--split", choices=["train", "test", "all"], default="test")
    p.add_argument("--scene-filter", help="only frames of this scene")
    p.add_argument("--confusion", type=Path, help="write the confusion matrix as a PNG here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_evaluate)
    p = sub.add_parser("train-policy", parents=[common, data_args, work], help="learn a combination policy for a scene (cross-validated)")
    p.add_argument("--models", required=True, type=Path)
    p.add_argument("--scene", required=True, help="scene whose frames train the policy and whose objects are the actions")
    p.add_argument("--labels", help="actions to use instead of the scene's objects (comma-separated)")
    p.add_argument("--split", choices=["train", "test", "all"], default="test", help="frames of the scene to learn from (NYUv2 has scene types for test frames only)")
    p.add_argument("--policy", default="lspi", help="policy plugin to train")
    p.add_argument("--folds", type=_positive_int, default=3, help="cross-validation folds to report (1: none; default: %(default)s)")
    p.add_argument("--reward", choices=["total", "improvement"], default="improvement", help="reward per learning step: the map's score's improvement, or the score itself (the paper's)")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=cmd_train_policy)

    p = sub.add_parser("segment", parents=[common, data_args, work], help="segment one RGB-D frame, or a dataset's frames")
    p.add_argument("--rgb", type=Path, help="colour image (instead of a dataset)")
    p.add_argument("--depth", type=Path, help="16-bit depth PNG (with --rgb)")
    p.add_argument("--depth-scale", type=_positive_float, default=1000.0, help="depth PNG units per metre (default: %(default)s)")
    p.add_argument("--intrinsics", type=Path, help="intrinsics.json (default: NYUv2's, scaled to the image width)")
    p.add_argument("--models", required=True, type=Path)
    p.add_argument("--scene", help="segment the background and this scene's objects")
    p.add_argument("--labels", help="segment only these categories (comma-separated)")
    p.add_argument("--policy", help="policy plugin by name (default: the registry's)")
    p.add_argument("--policy-file", type=Path, help="a learned policy from `rlseg train-policy`")
    p.add_argument("--steps", type=_non_negative_int, help="lay only the first K objects")
    p.add_argument("--split", choices=["train", "test", "all"], default="test", help="with a dataset: which frames")
    p.add_argument("--scene-filter", help="with a dataset: only frames of this scene")
    p.add_argument("-o", "--output", required=True, type=Path, help="output PNG (single frame) or folder (dataset)")
    p.set_defaults(func=cmd_segment)
    p = sub.add_parser("reproduce", parents=[common, data_args, work], help="the paper's experiments end to end (resumable)")
    p.add_argument("--out", required=True, type=Path, help="output folder (report.md, plots, tables, steps/)")
    p.add_argument("--models", type=Path, help="models folder (default OUT/models); up-to-date models are reused")
    p.add_argument("--scenes", help="comma-separated scenes (default: the registry's 9)")
    p.add_argument("--folds", type=_at_least_two, default=3, help="cross-validation folds (default: %(default)s)")
    p.add_argument("--no-control", action="store_true", help="skip the living-room control sets and the optimal-order comparison")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("demo", parents=[common, work], help="train, learn a policy and report on the bundled sample (a few minutes)")
    p.add_argument("--out", type=Path, default=Path("rlseg-demo"), help="output folder")
    p.add_argument("--models", type=Path, help="models folder (default OUT/models)")
    p.set_defaults(func=cmd_demo, cache=None)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``rlseg`` console script."""
    args = build_parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C interrupts even where the shell ignored it
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("rlseg: interrupted; finished outputs are kept, nothing half-written was left", file=sys.stderr)
        return 130
    except RlsegError as exc:
        if getattr(args, "debug", False):
            raise
        print(f"rlseg: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if getattr(args, "debug", False):
            raise
        print(f"rlseg: error: {exc.filename or ''}{': ' if exc.filename else ''}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - one line for the user; --debug shows the traceback
        if getattr(args, "debug", False):
            raise
        print(f"rlseg: internal error: {type(exc).__name__}: {exc} (run again with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
