"""Everything read from or written to disk: RGB-D frames and their files (:mod:`.frame`),
dataset readers' base class (:mod:`.dataset`), the per-frame feature cache (:mod:`.cache`),
model folders (:mod:`.model_store`), model packs (:mod:`.pack`), label images with legends
(:mod:`.label_images`) and atomic writes (:mod:`.atomic`). Nothing read here can run code.
"""
