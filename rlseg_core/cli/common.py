"""What every ``rlseg`` command shares: the common options, opening the registry, dataset and
feature cache they name, the joblib backend, and option types that check their range."""

from __future__ import annotations

import argparse
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from rlseg_core.errors import RlsegError
from rlseg_core.io.dataset import nyu_frame_id, sample_dataset_path


@dataclass(frozen=True)
class Parents:
    """Option groups shared by sub-commands (argparse parent parsers).

    ``common``: registry, plugins to block, verbosity; ``data``: the dataset argument;
    ``work``: feature cache and parallel workers.
    """

    common: argparse.ArgumentParser
    data: argparse.ArgumentParser
    work: argparse.ArgumentParser


def make_parents() -> Parents:
    """The shared option groups."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--registry", help="registry.yaml to use (default: $RLSEG_REGISTRY or the built-in one)"
    )
    common.add_argument(
        "--block", action="append", metavar="PLUGIN", help="do not load this plugin (repeatable)"
    )
    common.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    common.add_argument(
        "--debug",
        action="store_true",
        help="show the full traceback of an error and where each warning comes from",
    )
    data = argparse.ArgumentParser(add_help=False)
    data.add_argument(
        "data",
        type=Path,
        nargs="?",
        default=None,
        help="dataset folder or nyu_depth_v2_labeled.mat (default: the bundled 40-frame NYUv2 "
        "sample)",
    )
    data.add_argument(
        "--class-mapping", type=Path, help="classMapping40.mat for the official .mat file"
    )
    return Parents(common, data, work_options())


def work_options(
    default_jobs: int | None = 1, said: str = "%(default)s"
) -> argparse.ArgumentParser:
    """The feature cache and parallel-worker options: ``default_jobs`` workers unless ``--jobs``
    says otherwise (None: the command decides), a default the help describes as ``said``."""
    work = argparse.ArgumentParser(add_help=False)
    work.add_argument("--cache", help="feature cache folder (default: the registry's cache_dir)")
    work.add_argument(
        "--jobs",
        type=positive_int,
        default=default_jobs,
        help=f"parallel workers (default: {said})",
    )
    work.add_argument(
        "--backend",
        choices=["loky", "dask"],
        default="loky",
        help="joblib backend (default: %(default)s)",
    )
    work.add_argument("--scheduler", help="Dask scheduler address for --backend dask")
    return work


def available_cores() -> int:
    """The processor cores this process may use: joblib's count, which heeds the CPU affinity
    and a container's CPU quota."""
    from joblib import cpu_count

    return cpu_count()


def open_registry(args):
    """The registry of ``--registry`` with the ``--block`` plugins left out, joined with the
    label space a dataset folder given as ``data`` records (see ``rlseg labels import``)."""
    from rlseg_core.config.registry import Registry
    from rlseg_core.segmenter.label_space import registry_with_label_space

    registry = Registry(args.registry, blocked=args.block or ())
    data = getattr(args, "data", None)
    if data is not None and Path(data).is_dir():
        registry = registry_with_label_space(registry, data)
    return registry


def open_data(args, registry):
    """The dataset of the ``data`` argument (the bundled sample when it is not given)."""
    from rlseg_core.io.dataset import open_dataset

    mapping = getattr(args, "class_mapping", None)
    options = {"class_mapping": mapping} if mapping else {}
    return open_dataset(args.data or sample_dataset_path(), registry.host, **options)


def open_selection(
    args, registry, split: str | None, scenes=None, whole_if_unsplit=False, labels_for=None
):
    """The frames of ``split`` (and ``scenes``) of the ``data`` argument (with
    ``whole_if_unsplit``, every split of a dataset without splits); an empty selection is an
    error saying which frames the dataset holds, and so is, with ``labels_for`` (what needs
    them, e.g. ``"training"``), a first frame without a label map, before any feature work."""
    dataset = open_data(args, registry)
    if whole_if_unsplit and not any(r.split for r in dataset.records):
        split = "all"
    chosen = dataset.subset(split, scenes=scenes)
    if len(chosen) == 0:
        in_split, which = dataset.subset(split), "" if split in (None, "all") else f"{split} "
        if scenes and len(in_split):
            held = ", ".join(sorted({r.scene for r in in_split.records if r.scene})) or "none"
            raise RlsegError(
                f"{dataset.source}: no {which}frames of scene {scenes} (the scenes of its "
                f"{which}frames: {held})"
            )
        splits = Counter(r.split or "no split" for r in dataset.records)
        held = ", ".join(f"{n} {s}" for s, n in sorted(splits.items())) or "none"
        raise RlsegError(f"{dataset.source}: no {split} frames (its frames: {held}); see --split")
    if labels_for and chosen.label_of(chosen.records[0]) is None:
        raise RlsegError(
            f"{dataset.source}: frame {chosen.records[0].frame_id} has no label map, and "
            f"{labels_for} needs labelled frames"
        )
    return chosen


def open_cache(args, registry):
    """The feature cache of ``--cache`` (default: the registry's ``cache_dir``)."""
    from rlseg_core.pipeline.run import feature_cache

    return feature_cache(registry, args.cache)


def backend(args):
    """A joblib ``parallel_config`` for ``--backend`` (a Dask client is made for ``dask``)."""
    from joblib import parallel_config

    if getattr(args, "backend", "loky") != "dask":
        return parallel_config(backend="loky")
    try:
        from dask.distributed import Client
    except ImportError:
        raise RlsegError(
            "--backend dask needs the 'dask' extra: pip install 'rlseg[dask]'"
        ) from None
    if not args.scheduler:
        raise RlsegError("--backend dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    # kept alive for the whole command: joblib's dask backend sends work to the default client
    args._client = Client(args.scheduler)
    return parallel_config(backend="dask")


def chosen_frame(dataset, args):
    """The frame of ``--frame ID`` or of ``--index N`` (1-based, as in NYUv2's .mat), or an error
    naming the ids there are."""
    fid = args.frame if args.frame is not None else nyu_frame_id(args.index)
    if fid in dataset.ids:
        return dataset.frame(fid)
    ids = dataset.ids
    shown = ", ".join(ids) if len(ids) <= 8 else f"{', '.join(ids[:6])}, ..., {ids[-1]}"
    which = f"'{fid}'" if args.frame is not None else f"with index {args.index}"
    raise RlsegError(f"{dataset.source}: no frame {which} (its {len(ids)} frames: {shown})")


def add_frame_choice(parser) -> None:
    """``--index N | --frame ID``, one of them required: which frame of a dataset to draw."""
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--index", type=positive_int, help="frame index (1-based, as in NYUv2's .mat)"
    )
    group.add_argument("--frame", help="frame id (a camera folder's file stem, e.g. frame0)")


def refuse_conflicting_choices(args) -> None:
    """Refuse options of ``segment`` and ``evaluate`` that would silently override one another."""
    if args.policy and args.policy_file:
        raise RlsegError(
            "give --policy or --policy-file, not both (a policy file names its own policy)"
        )
    if args.labels and args.scene:
        raise RlsegError(
            "give --labels or --scene, not both "
            "(--scene means the background and that scene's objects)"
        )


def add_models_option(parser, required: bool = True) -> None:
    """``--models``: the folder holding one trained model folder per category (optional where
    the installed pack can serve)."""
    default = "" if required else "; default: the NYUv2 pack installed with rlseg"
    parser.add_argument(
        "--models",
        required=required,
        type=Path,
        help=f"models folder (one subfolder per category{default})",
    )


def add_combination_options(parser) -> None:
    """``--overlap``, the combination's rule for a region two laid masks cover, and
    ``--presence-threshold``, below which a mask's component is not laid."""
    from rlseg_core.combine.canvas import DEFAULT_OVERLAP, OVERLAP_RULES
    from rlseg_core.combine.scenario import DEFAULT_PRESENCE_THRESHOLD, is_presence_threshold

    parser.add_argument(
        "--overlap",
        choices=OVERLAP_RULES,
        default=DEFAULT_OVERLAP,
        help="who gets a region two laid masks cover: the category expecting the larger share "
        "of its pixels (posterior), of the larger unary probability (probability), of the "
        "larger probability shifted by each category's learned threshold (margin), or by the "
        "paper's segment-size ratio (size_ratio) (default: %(default)s)",
    )
    parser.add_argument(
        "--presence-threshold",
        type=number(float, is_presence_threshold, "a number in [0, 1)"),
        default=DEFAULT_PRESENCE_THRESHOLD,
        help="do not lay a mask's connected components whose presence P(B|CC) is below this "
        "(default: %(default)s, every component)",
    )


def add_split_option(parser, default: str, help: str = "frames of this split") -> None:
    """``--split``: train, test or all frames."""
    parser.add_argument(
        "--split",
        choices=["train", "test", "all"],
        default=default,
        help=f"{help} (default: %(default)s)",
    )


def number(kind, check, expected):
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


positive_int = number(int, lambda v: v >= 1, "an integer of at least 1")
at_least_two = number(int, lambda v: v >= 2, "an integer of at least 2")
non_negative_int = number(int, lambda v: v >= 0, "an integer of at least 0")
positive_float = number(float, lambda v: math.isfinite(v) and v > 0, "a finite number above 0")


def add_flip_average_option(p, why: str) -> None:
    """The ``--flip-average`` option of a command that runs category models, ``why`` ending its
    help."""
    p.add_argument(
        "--flip-average",
        action="store_true",
        help="also segment each frame mirrored left-right and average every category's unary "
        f"with the mirror's {why}",
    )


def mirror_features(args, cache, dataset):
    """With ``--flip-average``, the cached features of ``dataset``'s frames mirrored left-right
    (computed when missing); else None."""
    if not args.flip_average:
        return None
    return cache.load_all(dataset.mirrored(), jobs=args.jobs)
