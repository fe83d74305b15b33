"""Regions of a frame and what describes them: superpixel maps and their adjacency graph
(:mod:`.superpixels`), per-region reductions over pixels and over the region graph
(:mod:`.reductions`), colour conversions (:mod:`.colour`), the feature extractor and the cached
per-frame features (:mod:`.features`), and the neighbour and frame context of the unaries
(:mod:`.context`).
"""
