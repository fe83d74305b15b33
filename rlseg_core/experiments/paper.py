"""What the paper reports and how it was set up: its per-scene Jaccard table (and Gupta et
al.'s beside it), its scene columns, and the objects and pairs of its living-room control
experiment."""

from __future__ import annotations

import csv
from importlib import resources

#: The living-room objects of the paper's control experiment (its commented table).
CONTROL_OBJECTS = [
    "sofa",
    "table",
    "pillow",
    "chair",
    "lamp",
    "cabinet",
    "books",
    "bookshelf",
    "bag",
]
CONTROL_PAIRS = {"I": ("pillow", "chair"), "II": ("table", "chair")}


def paper_table() -> dict[str, dict[str, float | None]]:
    """The paper's per-scene Jaccard (percent) and Gupta et al.'s, by category."""
    text = resources.files("rlseg_core").joinpath("resources/paper_jaccard.csv").read_text()
    out = {}
    for row in csv.DictReader(text.splitlines()):
        name = row.pop("category")
        out[name] = {k: (float(v) if v else None) for k, v in row.items()}
    return out
