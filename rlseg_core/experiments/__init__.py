"""The paper's experiments: policies cross-validated on a scene's frames (:mod:`.scenes`),
the paper's published numbers (:mod:`.paper`), the resumable end-to-end reproduction
(:mod:`.reproduce`), its report (:mod:`.report`) and figures (:mod:`.figures`), and building
a model pack (:mod:`.build_pack`).
"""
