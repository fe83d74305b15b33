"""Per-category weights of the overlap rule, measured by validation on the train frames.

In the default 40-class map (every trainable category laid, the ``posterior`` rule, filled),
a region covered by several masks goes to the category that expects the largest share of its
pixels, and a region no mask covers to the laid category of the largest share. This asks
whether scaling each category's expected share by a learned weight ``w_c`` helps: on the
folds and fold models of ``combination_validation.py`` (the test frames are never read), the
cross-fitted observations are split into two seeded halves; the weights are learned on one
half by coordinate ascent (``--sweeps`` passes over the categories, each weight on
``GRID``), maximising pixel accuracy plus mIoU, and scored on the other half, then the other
way round. Masks are never changed, so the map is computed region by region from the masks
and shares (checked against the episodes' map with every weight 1).
Run:
``python -m benchmarks.studies.combination_weights --cache CACHE --models-root DIR [--jobs 2]``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import STUDY_RESULTS, parser, print_table
from benchmarks.studies.combination_validation import (
    add_fold_arguments,
    combination_confusion,
    fold_observations,
    save_rows,
)
from rlseg_core.combine.canvas import DEFAULT_OVERLAP
from rlseg_core.metrics import region_confusion, scores

#: The values each category's weight is tried at.
GRID = (0.5, 0.6, 0.7, 0.85, 1.0, 1.2, 1.4, 1.7, 2.0)


class RegionTable:
    """Every region of some observations: the laid categories' masks and expected shares, and
    the regions' label histograms."""

    def __init__(self, observations, names, n_classes: int, class_ids):
        self.masks = np.concatenate(
            [np.stack([o.masks[n] for n in names], 1) for o in observations]
        )
        self.shares = np.concatenate(
            [np.stack([o.scores(n, DEFAULT_OVERLAP) for n in names], 1) for o in observations]
        )
        self.hist = np.concatenate(
            [o.features.label_hist[:, : n_classes + 1].astype(np.int64) for o in observations]
        )
        self.class_ids, self.n_classes = np.asarray(class_ids), n_classes

    def confusion(self, weights: np.ndarray) -> np.ndarray:
        """The pixel confusion of the filled map with each share scaled by its weight."""
        weighted = self.shares * weights
        covered = np.where(self.masks, weighted, -np.inf)
        chosen = np.where(self.masks.any(1), covered.argmax(1), weighted.argmax(1))
        return region_confusion(self.hist, self.class_ids[chosen], self.n_classes)

    def score(self, weights: np.ndarray) -> tuple[float, float]:
        measured = scores(self.confusion(weights), self.class_ids)
        return measured["pixel_accuracy"], measured["mean_iou"]


def learn_weights(table: RegionTable, sweeps: int) -> np.ndarray:
    """Coordinate ascent of pixel accuracy plus mIoU over the weights on :data:`GRID`."""
    weights = np.ones(table.class_ids.size)
    best = sum(table.score(weights))
    for _ in range(sweeps):
        for k in range(weights.size):
            for value in GRID:
                trial = weights.copy()
                trial[k] = value
                gained = sum(table.score(trial))
                if gained > best + 1e-9:
                    best, weights = gained, trial
    return weights


def main():
    p = parser(__doc__, "combination_weights.json", STUDY_RESULTS)
    add_fold_arguments(p)
    p.add_argument("--sweeps", type=int, default=2)
    args = p.parse_args()
    registry, _, names, observations = fold_observations(args)
    n = len(registry.class_names)
    ids = [registry.category(name).class_id for name in names]
    whole = RegionTable(observations, names, n, ids)
    if not np.array_equal(
        whole.confusion(np.ones(len(names))),
        combination_confusion(registry, observations, names)[0],
    ):
        raise SystemExit("the region-level map differs from the episodes' map")
    order = np.random.default_rng(0).permutation(len(observations))
    halves = [order[0::2], order[1::2]]
    rows = []
    for h, (fit, held) in enumerate([(halves[0], halves[1]), (halves[1], halves[0])]):
        learned = learn_weights(
            RegionTable([observations[i] for i in fit], names, n, ids), args.sweeps
        )
        table = RegionTable([observations[i] for i in held], names, n, ids)
        for label, weights in (("1", np.ones(len(names))), ("learned", learned)):
            pa, miou = table.score(weights)
            rows.append(
                {"fitted on half": h, "weights": label, "pixel_accuracy": pa, "mean_iou": miou}
            )
        rows[-1]["learned"] = dict(zip(names, learned.tolist(), strict=True))
    print_table(rows, ["fitted on half", "weights", "pixel_accuracy", "mean_iou"])
    save_rows(args, names, observations, rows)


if __name__ == "__main__":
    main()
