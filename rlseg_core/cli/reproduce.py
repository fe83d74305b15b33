"""Commands that run the paper's experiments: ``reproduce`` (on a dataset, resumable) and
``demo`` (on the bundled sample, a few minutes)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rlseg_core.cli.common import (
    add_combination_options,
    at_least_two,
    available_cores,
    backend,
    open_registry,
    work_options,
)
from rlseg_core.experiments.reproduce import POLICY_FRAMES
from rlseg_core.io.dataset import sample_dataset_path


def _run(args, config, data) -> int:
    from rlseg_core.experiments.reproduce import Reproduction
    from rlseg_core.io.dataset import open_dataset

    registry = open_registry(args)
    dataset = open_dataset(data, registry.host)
    start = time.perf_counter()
    with backend(args):
        run = Reproduction(
            registry, dataset, args.out, config, args.cache, args.models, args.fold_models
        )
        if Path(sys.argv[0]).name == "rlseg":
            run.command = "rlseg " + " ".join(sys.argv[1:])
        else:
            run.command = f"rlseg {args.command}"
        results = run.run()
    seconds = time.perf_counter() - start
    steps = ", ".join(results["steps_run"]) or "none"
    print(f"report: {Path(args.out) / 'report.md'} ({seconds:.0f} s; steps run: {steps})")
    return 0


def cmd_reproduce(args) -> int:
    from rlseg_core.experiments.reproduce import ReproduceConfig

    scenes = [s.strip() for s in args.scenes.split(",")] if args.scenes else None
    config = ReproduceConfig(
        scenes=scenes,
        folds=args.folds,
        jobs=args.jobs,
        control_sets=not args.no_control,
        overlap=args.overlap,
        presence_threshold=args.presence_threshold,
        policy_frames=args.policy_frames,
    )
    return _run(args, config, args.data or sample_dataset_path())


def demo_config(args):
    """The demo's reproduction settings: two scenes, on every available core unless ``--jobs``
    says otherwise."""
    from rlseg_core.experiments.reproduce import ReproduceConfig

    return ReproduceConfig(
        scenes=["bedroom", "living_room"],
        folds=2,
        jobs=args.jobs or available_cores(),
        qualitative_frames=3,
    )


def cmd_demo(args) -> int:
    return _run(args, demo_config(args), sample_dataset_path())


def add_commands(sub, parents) -> None:
    """Register this module's sub-commands on ``sub``."""
    p = sub.add_parser(
        "reproduce",
        parents=[parents.common, parents.data, parents.work],
        help="the paper's experiments end to end (resumable)",
    )
    p.add_argument(
        "--out", required=True, type=Path, help="output folder (report.md, plots, tables, steps/)"
    )
    p.add_argument(
        "--models", type=Path, help="models folder (default OUT/models); up-to-date ones are reused"
    )
    p.add_argument("--scenes", help="comma-separated scenes (default: the registry's 9)")
    p.add_argument(
        "--folds",
        type=at_least_two,
        default=3,
        help="folds of each scene's test frames (default: %(default)s)",
    )
    p.add_argument(
        "--policy-frames",
        default="cross-fitted",
        choices=POLICY_FRAMES,
        help="what the policies learn from: every train frame as models trained on the other "
        "folds of the train frames see it (cross-fitted), the other folds of the scene's test "
        "frames (scene, the paper's), or every train frame as the trained models see it "
        "(train) (default: %(default)s)",
    )
    p.add_argument(
        "--fold-models",
        type=Path,
        help="models of the cross-fitted policy frames (default OUT/fold-models); up-to-date "
        "ones are reused",
    )
    p.add_argument(
        "--no-control",
        action="store_true",
        help="skip the living-room control sets and the optimal-order comparison",
    )
    add_combination_options(p)
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "demo",
        parents=[
            parents.common,
            work_options(None, "every available core"),
        ],
        help="train, learn a policy and report on the bundled sample (a few minutes)",
    )
    p.add_argument(
        "--out", type=Path, default=Path("rlseg-demo"), help="output folder (default: %(default)s)"
    )
    p.add_argument("--models", type=Path, help="models folder (default OUT/models)")
    p.set_defaults(func=cmd_demo, cache=None, fold_models=None)
