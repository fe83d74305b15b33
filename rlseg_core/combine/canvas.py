"""Sequential combination of binary masks into one label map, with a rule for overlaps.

Masks are sets of regions of one superpixel map, so the combination works on regions
(weighted by their pixel counts) and is exact at pixel level. Background categories are laid
first, then objects in a policy's order. A new segment ``B`` (a connected component of the
new mask) takes the free regions it covers. Where it overlaps laid regions, one of
:data:`OVERLAP_RULES` decides: ``"probability"`` gives each overlapped region to the category
whose unary probability there is the larger (an exact tie to the lower class id), so the final
map does not depend on the order;
``"margin"`` does the same with each category's probability shifted by its own learned
decision threshold (the CRF's bias), so a rare object whose mask needs a low probability is
compared at the confidence its own mask was cut at; ``"posterior"`` (:data:`DEFAULT_OVERLAP`)
compares each category's estimate of the share of the region's pixels that are the category
(recalibrated on every region of held-out frames, so a rare category, whose unary is trained
on a sample rich in its examples, does not claim regions by an inflated probability);
``"size_ratio"`` (the paper's) gives the overlap ``C`` with an existing segment ``A`` to the
label whose ratio ``|C|/|A|`` or ``|C|/|B|`` is larger, so a small object lying on a large one
(a pillow on a bed) wins its overlap.
"""

from __future__ import annotations

import numpy as np

from rlseg_core.errors import ParameterError
from rlseg_core.regions.reductions import components

#: How a new mask's overlap with laid regions is resolved.
OVERLAP_RULES = ("probability", "margin", "posterior", "size_ratio")

#: Rules that compare per-region scores (and need them when a mask is laid).
SCORED_RULES = ("probability", "margin", "posterior")

#: The rule of every run unless it says otherwise, chosen by 2-fold validation over the 795
#: train frames (``benchmarks/studies/combination_validation.py``; its row in
#: ``docs/measured_choices.md``).
DEFAULT_OVERLAP = "posterior"


def check_overlap_rule(rule: str) -> str:
    """``rule``, refusing an unknown one with the known ones."""
    if rule not in OVERLAP_RULES:
        raise ParameterError(
            f"unknown overlap rule '{rule}'; expected one of {', '.join(OVERLAP_RULES)}"
        )
    return rule


class Canvas:
    """The label map being built, at region level.

    Parameters
    ----------
    features : FrameFeatures
        Supplies the region graph and pixel counts.
    overlap : {"probability", "margin", "posterior", "size_ratio"}
        The rule for overlaps (see :data:`OVERLAP_RULES`).
    """

    def __init__(self, features, overlap: str = DEFAULT_OVERLAP):
        self.features, self.overlap = features, check_overlap_rule(overlap)
        self.size = features.pixel_count.astype(np.float64)
        self.label = np.zeros(features.n_regions, np.int64)
        self.segment = np.full(features.n_regions, -1, np.int64)
        self.prob = np.zeros(features.n_regions, np.float64)
        self._next_segment = 0

    def add(self, class_id: int, mask: np.ndarray, prob: np.ndarray | None = None) -> None:
        """Lay the connected components of region ``mask`` as segments of ``class_id``;
        ``prob`` holds the category's ``(R,)`` scores the rule compares (the unary
        probabilities, shifted for ``"margin"``; the scored rules need them)."""
        if self.overlap in SCORED_RULES and prob is None:
            raise ParameterError(
                f"the {self.overlap} overlap rule needs the category's probabilities"
            )
        comp = components(self.features, mask)
        n_new = comp.max() + 1
        if n_new <= 0:
            return
        new_ids = np.where(comp >= 0, comp + self._next_segment, -1)
        self._next_segment += n_new
        inside = comp >= 0
        free = inside & (self.segment < 0)
        clash = inside & (self.segment >= 0)
        if clash.any() and self.overlap in SCORED_RULES:
            # an exact tie goes to the lower class id, whichever was laid first
            tie = (prob == self.prob) & (class_id < self.label)
            free |= clash & ((prob > self.prob) | tie)
        elif clash.any():
            old, new = self.segment[clash], new_ids[clash]
            seg_size = np.bincount(
                self.segment[self.segment >= 0],
                self.size[self.segment >= 0],
                minlength=self._next_segment,
            )
            new_size = np.bincount(new_ids[inside], self.size[inside], minlength=self._next_segment)
            pair = old * self._next_segment + new
            uniq, inverse = np.unique(pair, return_inverse=True)
            overlap = np.bincount(inverse, self.size[clash])
            a, b = uniq // self._next_segment, uniq % self._next_segment
            new_wins = overlap / np.maximum(new_size[b], 1e-9) > overlap / np.maximum(
                seg_size[a], 1e-9
            )
            take = np.zeros(self.label.size, bool)
            take[np.flatnonzero(clash)[new_wins[inverse]]] = True
            free |= take
        self.label[free] = class_id
        self.segment[free] = new_ids[free]
        if prob is not None:
            self.prob[free] = prob[free]

    def fill(self, class_ids: list[int], probs: list[np.ndarray]) -> None:
        """Give every region still without a label the class of ``class_ids`` whose ``(R,)``
        object probability in ``probs`` is the largest there (the first on ties)."""
        free = self.label == 0
        if free.any() and class_ids:
            best = np.argmax(np.stack([p[free] for p in probs]), axis=0)
            self.label[free] = np.asarray(class_ids, np.int64)[best]

    def fork(self) -> Canvas:
        """An independent copy (for search over orders)."""
        twin = Canvas.__new__(Canvas)
        twin.features, twin.size, twin.overlap = self.features, self.size, self.overlap
        twin.label, twin.segment, twin.prob, twin._next_segment = (
            self.label.copy(),
            self.segment.copy(),
            self.prob.copy(),
            self._next_segment,
        )
        return twin

    def pixels(self) -> np.ndarray:
        """The label map at pixel level (H, W)."""
        return self.label.astype(np.uint8)[self.features.regions]  # class ids fit a byte
