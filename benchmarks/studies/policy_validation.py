"""LSPI against the fixed order, measured by validation on the train frames.

The 795 train frames are split into the seeded folds of ``combination_validation.py`` and each
is segmented by the category models trained on the other folds (``--models-root``, reused when
current), so the policies see the kind of masks they meet at run time; the test frames are
never read. Train frames carry no scene type, so every scene's policies play all of them, as
the pack's scene policies are learned. The frames are split again into two seeded halves: each
policy is fitted on one half (or on a seeded sample of it, to see how many frames LSPI needs)
and scored on the other, then the other way round. The score is the area under the reward
curve: the mean over frames of the map's score summed over the action steps, as in the
reproduction's report. Each LSPI variant is a set of ``LSPIPolicy`` parameters and the number
of frames it is fitted on. With ``--in-sample-models DIR`` (models trained on all 795 train
frames, such as the installed pack), one more variant learns from the fitting half's
observations under those models, which have seen the frames (as the pack's scene policies
learn), and is scored on the held-out half's honest observations like the others. The
scene-like variants learn only from the fitting half's frames whose labelled object pixels lie
at least a share in the scene's objects (:func:`scene_like`, a stand-in for the scene's own
frames); ``--score-share`` scores every variant on such frames of the held-out half, as a
scene's test frames are scored.
Run: ``python -m benchmarks.studies.policy_validation --cache CACHE --models-root DIR [--jobs 2]``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from benchmarks.studies.combination_validation import fold_setup, laid_names
from rlseg_core.combine.policy import evaluate, make_policy
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.run import observe_frames
from rlseg_core.segmenter.loading import load_models
from rlseg_core.training.cross_fit import cross_fitted_observations
from rlseg_core.training.scenes import folds_of

#: The LSPI variants compared with the fixed order: ``lspi`` parameters over its defaults (and
#: ``reward``, the scenario's learning reward), and how many of the fitting half's frames it
#: learns from (None: all).
VARIANTS = {
    "lspi, 16 frames": ({}, 16),
    "lspi, 64 frames": ({}, 64),
    "lspi": ({}, None),
    "lspi, total reward": ({"reward": "total"}, None),
    "lspi, scene-like frames (share 0.5)": ({"scene_share": 0.5}, None),
    "lspi, scene-like frames (share 0.3)": ({"scene_share": 0.3}, None),
    "lspi, scene-like frames (share 0.7)": ({"scene_share": 0.7}, None),
    "lspi, ridge 0.01": ({"ridge": 0.01}, None),
    "lspi, ridge 0.1": ({"ridge": 0.1}, None),
    "lspi, ridge 1": ({"ridge": 1.0}, None),
    "lspi, ridge 10": ({"ridge": 10.0}, None),
}

#: The fewest scene-like frames :func:`scene_like` keeps.
AT_LEAST = 32


def scene_share(obs, scenario) -> float:
    """The share of a labelled frame's object pixels (every labelled pixel but the scenario's
    background classes') that belong to the scenario's objects: how much the frame looks like
    a frame of the scene, by its ground truth."""
    pixels = obs.features.label_hist.sum(axis=0)
    objects = pixels[1:].sum() - pixels[[obs.class_ids[n] for n in scenario.background]].sum()
    laid = pixels[[obs.class_ids[n] for n in scenario.actions]].sum()
    return float(laid / objects) if objects > 0 else 0.0


def scene_like(observations, scenario, share: float, at_least: int) -> list:
    """The frames whose :func:`scene_share` is at least ``share`` (0: every frame), in their
    order; the ``at_least`` frames of the largest shares when fewer reach it. Train frames carry
    no scene type: these stand in for a scene's frames."""
    shares = np.array([scene_share(o, scenario) for o in observations])
    keep = shares >= share
    if keep.sum() < at_least:
        keep[np.argsort(-shares, kind="stable")[:at_least]] = True
    return [o for o, k in zip(observations, keep, strict=True) if k]


#: The variant learning from observations under models that saw the frames.
IN_SAMPLE = "lspi, in-sample observations"


class _Scene:
    """Picklable job: the areas of the fixed order and of every variant in one scene."""

    def __init__(self, registry, observations, names, variants, in_sample=None, score_share=0.0):
        self.registry, self.observations, self.names = registry, observations, names
        self.variants, self.in_sample, self.score_share = variants, in_sample, score_share

    def __call__(self, scene: str) -> dict:
        objects = self.registry.choose(scene=scene)
        scenario = scenario_for(self.registry, [n for n in objects if n in self.names])
        frames, seed = self.observations, self.registry.config.defaults["seed"]
        halves = folds_of(len(frames), 2, seed)
        row = {"scene": scene, "frames": len(frames)}
        variants = {"fixed": ({}, None), **self.variants}
        if self.in_sample is not None:
            variants[IN_SAMPLE] = ({}, None)
        for name, (params, n_fit) in variants.items():
            learn_from = self.in_sample if name == IN_SAMPLE else frames
            params = dict(params)
            played = replace(scenario, reward=params.pop("reward", scenario.reward))
            share = params.pop("scene_share", 0.0)
            area, scored = 0.0, 0
            for k in range(2):
                fit = halves[1 - k]
                if n_fit is not None:
                    fit = np.random.default_rng(seed).choice(fit, min(n_fit, len(fit)), False)
                policy = make_policy(
                    self.registry, "fixed" if name == "fixed" else "lspi", played, params
                ).fit(scene_like([learn_from[i] for i in fit], scenario, share, AT_LEAST))
                held = scene_like(
                    [frames[i] for i in halves[k]], scenario, self.score_share, AT_LEAST
                )
                area += float(evaluate(policy, held)[0][:, 1:].sum())
                scored += len(held)
            row[name], row["scored"] = area / scored, scored
        return row


def main():
    p = parser(__doc__, "policy_validation.json", STUDY_RESULTS)
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models-root", type=Path, required=True, help="fold models (reused)")
    p.add_argument("--scenes", help="comma-separated scenes (default: every scene)")
    p.add_argument("--folds", type=int, default=2)
    p.add_argument(
        "--variants",
        help="comma-separated indices into the variant list (default: all; 'none': only the "
        "fixed order and the in-sample variant)",
    )
    p.add_argument(
        "--in-sample-models", type=Path, help="models trained on every train frame (the pack)"
    )
    p.add_argument(
        "--score-share",
        type=float,
        default=0.0,
        help="score on the held-out frames whose object pixels lie at least this much in the "
        "scene's objects (0: every frame)",
    )
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    registry, cache, _, frames, splits = fold_setup(args)
    scenes = args.scenes.split(",") if args.scenes else list(registry.config.scenes)
    scene_objects = registry.select(registry.scene_categories())
    names = scenario_for(
        registry, laid_names(registry, cache.extractor.feature_names, splits, scene_objects)
    ).names  # the categories every fold can train, the background first
    observations = cross_fitted_observations(
        registry, cache, splits, names, args.models_root, jobs=args.jobs
    )
    chosen = list(VARIANTS.items())
    if args.variants:
        chosen = (
            [] if args.variants == "none" else [chosen[int(i)] for i in args.variants.split(",")]
        )
    in_sample, variants = None, dict(chosen)
    if args.in_sample_models:
        models = load_models(registry, args.in_sample_models, names, cache.extractor)
        seen = {o.features.frame_id: o for o in observe_frames(frames, models, jobs=args.jobs)}
        in_sample = [seen[o.features.frame_id] for o in observations]
        variants[IN_SAMPLE] = ({}, None)
    rows = parallel_map(
        _Scene(registry, observations, names, dict(chosen), in_sample, args.score_share),
        scenes,
        jobs=args.jobs,
        desc="scenes",
    )
    summary = {
        name: {
            "scenes_at_least_fixed": int(sum(r[name] >= r["fixed"] for r in rows)),
            "mean_area": float(np.mean([r[name] for r in rows])),
        }
        for name in variants
    }
    print_table(rows, ["scene", "frames", "scored", "fixed", *variants])
    print_table(
        [{"variant": n, **s} for n, s in summary.items()],
        ["variant", "scenes_at_least_fixed", "mean_area"],
    )
    save(
        args.out,
        {
            "split": {"folds": args.folds, "halves_per_scene": 2, "seed": 0},
            "score_share": args.score_share,
            "variants": {n: {"params": p, "fit_frames": f} for n, (p, f) in variants.items()},
            "rows": rows,
            "summary": summary,
        },
        command_line(),
    )


if __name__ == "__main__":
    main()
