"""The paper's experiments: its published numbers (:mod:`.paper`), the resumable end-to-end
reproduction (:mod:`.reproduce`), its report (:mod:`.report`) and figures (:mod:`.figures`).
"""
