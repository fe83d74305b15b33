"""The one place a segmentation run is assembled: options, the resolved run, a frame's
segmentation, and a dataset's label maps and scores."""

from rlseg_core.pipeline.dataset import Scores, evaluate, segment_dataset
from rlseg_core.pipeline.options import RunOptions
from rlseg_core.pipeline.run import Run, prepare_run
from rlseg_core.pipeline.segmenter import Segmentation, Segmenter

__all__ = [
    "Run",
    "RunOptions",
    "Scores",
    "Segmentation",
    "Segmenter",
    "evaluate",
    "prepare_run",
    "segment_dataset",
]
