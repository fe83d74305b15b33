"""Commands that look at what is installed and at a dataset: ``plugins``, ``data info``,
``data show``, ``superpixels`` and ``features`` (fill the feature cache)."""

from __future__ import annotations

import json
from pathlib import Path

from rlseg_core.cli.common import (
    add_frame_choice,
    add_split_option,
    backend,
    chosen_frame,
    open_cache,
    open_data,
    open_registry,
    open_selection,
)
from rlseg_core.errors import RlsegError


def cmd_plugins(args) -> int:
    registry = open_registry(args)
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
        origin = (
            f"{p['distribution']} {p['version']}" if p["distribution"] else "(registered directly)"
        )
        print(f"{p['name']}  [{p['module']}, {origin}]")
        for what, names in p["provides"].items():
            print(f"    {what}: {', '.join(names)}")
    return 0


def cmd_data_info(args) -> int:
    registry = open_registry(args)
    info = open_data(args, registry).info(registry.class_names)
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
    shares = ", ".join(f"{k} {100 * v / total:.1f}%" for k, v in top if v)
    print(f"pixels per class: {shares or 'none (no frame has labels)'}")
    return 1 if info["problems"] else 0


def cmd_data_show(args) -> int:
    from rlseg_core.experiments.figures import colour_depth, save_panels
    from rlseg_core.palette import colour_labels, label_palette

    registry = open_registry(args)
    frame = chosen_frame(open_data(args, registry), args)
    n = len(registry.class_names)
    frame.check_label_space(n)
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


def cmd_superpixels(args) -> int:
    import numpy as np

    from rlseg_core.experiments.figures import draw_boundaries, save_panels
    from rlseg_core.pipeline.features import frame_superpixels
    from rlseg_core.regions.superpixels import PLANE

    registry = open_registry(args)
    frame = chosen_frame(open_data(args, registry), args)
    sp = frame_superpixels(registry, frame, superpixelizer=args.superpixelizer)
    planar = sp.kinds == PLANE
    colours = np.where(planar[:, None], np.uint8([255, 40, 40]), np.uint8([40, 230, 255]))
    n_planes = int(planar.sum())
    title = (
        f"{frame.frame_id}: {sp.n_regions} regions "
        f"({n_planes} planar: red, {sp.n_regions - n_planes} SLIC: cyan)"
    )
    save_panels(
        args.output, [draw_boundaries(frame.rgb, sp.labels, colours)], [title], panel_width=7.0
    )
    print(args.output)
    return 0


def cmd_features(args) -> int:
    registry = open_registry(args)
    dataset = open_selection(args, registry, args.split)
    cache = open_cache(args, registry)
    with backend(args):
        done = cache.fill(dataset, jobs=args.jobs)
    cached = len(dataset) - done
    print(f"{cache.folder}: {len(dataset)} frames, {done} computed, {cached} already cached")
    return 0


def add_commands(sub, parents) -> None:
    """Register this module's sub-commands on ``sub``."""
    p = sub.add_parser(
        "plugins", parents=[parents.common], help="list installed plugins and what they register"
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_plugins)

    data = sub.add_parser(
        "data",
        parents=[parents.common],
        help="inspect a dataset (alone: `data info` of the bundled sample)",
        description="Without a sub-command, `rlseg data info` of the bundled NYUv2 sample.",
    )
    data.set_defaults(func=cmd_data_info, data=None, class_mapping=None, json=False)
    data_sub = data.add_subparsers(dest="data_command")
    on_data = [parents.common, parents.data]
    p = data_sub.add_parser(
        "info", parents=on_data, help="frame counts per split and scene, pixels per class"
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_data_info)
    p = data_sub.add_parser("show", parents=on_data, help="draw rgb | depth | labels of one frame")
    add_frame_choice(p)
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=cmd_data_show)

    labels = sub.add_parser(
        "labels", parents=[parents.common], help="label maps of a camera folder"
    )
    labels_sub = labels.add_subparsers(dest="labels_command", required=True)
    p = labels_sub.add_parser(
        "import",
        parents=[parents.common],
        help="label/ PNGs of a camera folder from LabelMe, COCO or per-class mask annotations",
        description="Class names are mapped onto the label space; names it lacks are appended "
        "(recorded in the folder's label_space.json, each with a category of its own).",
    )
    p.add_argument(
        "source", type=Path, help="LabelMe folder, COCO JSON, or folder of class folders"
    )
    p.add_argument("--format", required=True, choices=["labelme", "coco", "masks"])
    p.add_argument("--to", required=True, type=Path, help="the camera folder (rgb/ or color/)")
    overwrite = p.add_mutually_exclusive_group()
    overwrite.add_argument(
        "--over", action="store_true", help="draw the annotations over existing label maps"
    )
    overwrite.add_argument(
        "--replace", action="store_true", help="replace existing label maps by the annotations"
    )
    p.set_defaults(func=cmd_labels_import)

    p = sub.add_parser("superpixels", parents=on_data, help="draw the superpixels of one frame")
    add_frame_choice(p)
    p.add_argument("--superpixelizer", help="superpixelizer plugin (default: the registry's)")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=cmd_superpixels)

    p = sub.add_parser(
        "features", parents=[*on_data, parents.work], help="compute and cache per-region features"
    )
    add_split_option(p, "all")
    p.set_defaults(func=cmd_features)


def cmd_labels_import(args) -> int:
    from PIL import Image

    from rlseg_core.io.annotations import label_map, read_annotations
    from rlseg_core.io.atomic import write_with
    from rlseg_core.io.frame import read_label
    from rlseg_core.io.label_images import class_id_png
    from rlseg_core.segmenter.label_space import registry_with_label_space, with_classes

    folder = args.to
    colour = next((folder / d for d in ("rgb", "color") if (folder / d).is_dir()), None)
    if colour is None:
        raise RlsegError(f"{folder}: a camera folder holds its colour images in rgb/ or color/")
    registry = registry_with_label_space(open_registry(args), folder)
    shapes, sizes = read_annotations(args.source, args.format)
    images = {p.stem: p for p in colour.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png")}
    outputs = {stem: folder / "label" / f"{stem}.png" for stem in shapes}
    bases = {}
    for stem in shapes:
        if stem not in images:
            raise RlsegError(f"{args.source}: image '{stem}' has no colour image in {colour}")
        with Image.open(images[stem]) as im:
            if im.size[::-1] != sizes[stem]:
                raise RlsegError(
                    f"{args.source}: image '{stem}' is annotated at {sizes[stem][1]}x"
                    f"{sizes[stem][0]} but {images[stem]} is {im.size[0]}x{im.size[1]}"
                )
        if outputs[stem].exists() and not (args.replace or args.over):
            raise RlsegError(
                f"{outputs[stem]}: exists; --over draws the annotations over it, --replace "
                "writes a new label map in its place"
            )
        if outputs[stem].exists() and args.over:
            bases[stem] = read_label(outputs[stem], 255)
            if bases[stem].shape != sizes[stem]:
                raise RlsegError(
                    f"{outputs[stem]}: the label map is {bases[stem].shape[1]}x"
                    f"{bases[stem].shape[0]}, its colour image {sizes[stem][1]}x{sizes[stem][0]}"
                )
    names = [name for masks in shapes.values() for name, _ in masks]
    registry, ids, added = with_classes(folder, registry, names)
    (folder / "label").mkdir(exist_ok=True)
    for stem, masks in shapes.items():
        png = class_id_png(label_map(masks, ids, sizes[stem], bases.get(stem)))
        write_with(outputs[stem], lambda tmp, data=png: tmp.write_bytes(data))
    for name, cid in ids.items():
        print(
            f"{name:>16} -> class {cid}"
            + (" (new: a category of its own)" if name in added else "")
        )
    print(f"{len(shapes)} label maps in {folder / 'label'}")
    return 0
