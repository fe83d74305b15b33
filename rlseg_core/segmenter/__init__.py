"""One binary object/background segmenter per category: the boosted-CRF segmenter
(:mod:`.boosted_crf`) with its training examples and co-occurrence negative mining
(:mod:`.examples`), its graph-cut CRF (:mod:`.crf`), its connected-component presence
classifier (:mod:`.presence`) and its trees stored as plain arrays (:mod:`.trees`); training,
loading and scoring whole sets of categories (:mod:`.training`).
"""
