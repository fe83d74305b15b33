"""Training: category segmenters (:mod:`.categories`), cross-fitted observations for policy
learning (:mod:`.cross_fit`), policies cross-validated on a scene's frames (:mod:`.scenes`) and
a model pack with its scene policies (:mod:`.pack`)."""
