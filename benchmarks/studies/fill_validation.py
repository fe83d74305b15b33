"""Ways to label the regions no laid mask covers, measured by validation on the train frames.

When every trained category is laid (a 40-class map), the regions no mask covers take the laid
category that expects the largest share of their pixels (``Episode.fill_leftovers``, the
default of ``rlseg evaluate``). This compares it, on the folds and fold models of
``combination_validation.py`` (the test frames are never read; every trainable category laid
in training-frequency order, the default overlap rule), with two other fills and with a map
that lays no mask at all:

- ``frame``: the largest share among the categories whose masks cover part of the frame (and
  the background categories), so a category the segmenters did not find is not filled in;
- ``neighbours``: each leftover region takes, of the labels of its labelled neighbours, the one
  whose expected share there is the largest, spreading from the masks region by region (a
  region with no labelled neighbour at the end takes the default);
- ``no masks``: every region takes the category of the largest share, as if no mask were laid
  (what the masks add to the map).

Run: ``python -m benchmarks.studies.fill_validation --cache CACHE --models-root DIR [--jobs 2]``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import STUDY_RESULTS, parser, print_table
from benchmarks.studies.combination_validation import (
    add_fold_arguments,
    fold_observations,
    save_rows,
    score_combination,
)
from rlseg_core.combine.canvas import DEFAULT_OVERLAP
from rlseg_core.combine.mdp import Episode


def laid_scores(episode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(class ids, (R, L) expected shares, (R, L) masks)`` of the categories the episode laid,
    in the order laid."""
    obs, scenario, names = episode.obs, episode.scenario, episode.laid_names
    shares = np.stack([obs.scores(n, scenario.overlap) for n in names], axis=1)
    masks = np.stack([obs.laid_mask(n, scenario.presence_threshold) for n in names], axis=1)
    return np.array([obs.class_ids[n] for n in names], np.int64), shares, masks


def fill_from_frame_categories(episode) -> None:
    """Label each leftover region with the largest share among the categories laid somewhere in
    the frame and the background categories."""
    ids, shares, masks = laid_scores(episode)
    found = masks.any(axis=0)
    found[: len(episode.scenario.background)] = True
    episode.canvas.fill(list(ids[found]), list(shares[:, found].T))


def fill_from_neighbours(episode) -> None:
    """Spread the laid labels into the leftover regions, each taking the label of a labelled
    neighbour whose share there is the largest; the rest by the default fill."""
    ids, shares, _ = laid_scores(episode)
    column = np.full(ids.max() + 1, -1, np.int64)
    column[ids] = np.arange(ids.size)
    label, edges = episode.canvas.label, episode.obs.features.edges
    a = np.concatenate([edges[:, 0], edges[:, 1]])
    b = np.concatenate([edges[:, 1], edges[:, 0]])
    while True:
        reach = (label[a] == 0) & (label[b] != 0)
        if not reach.any():
            break
        region, col = a[reach], column[label[b[reach]]]
        order = np.lexsort((-shares[region, col], region))
        region, col = region[order], col[order]
        first = np.r_[True, region[1:] != region[:-1]]
        label[region[first]] = ids[col[first]]
    episode.fill_leftovers()


def label_without_masks(episode) -> None:
    """Forget the laid masks: every region takes the laid category of the largest share."""
    episode.canvas.label[:] = 0
    episode.fill_leftovers()


#: The fills measured, by name.
FILLS = {
    "default": Episode.fill_leftovers,
    "frame": fill_from_frame_categories,
    "neighbours": fill_from_neighbours,
    "no masks": label_without_masks,
}


def main():
    p = parser(__doc__, "fill_validation.json", STUDY_RESULTS)
    add_fold_arguments(p)
    args = p.parse_args()
    registry, splits, names, observations = fold_observations(args)
    rows = []
    for name, leftovers in FILLS.items():
        row = score_combination(
            registry, observations, names, DEFAULT_OVERLAP, True, leftovers=leftovers
        )
        rows.append({"fill_rule": name, **row})
    columns = ["fill_rule", "pixel_accuracy", "mean_accuracy", "mean_iou", "fw_iou"]
    print_table(rows, columns + ["reward_final"])
    save_rows(args, names, observations, rows)


if __name__ == "__main__":
    main()
