"""Achievable accuracy of superpixels on the NYUv2 train frames: variegated vs SLIC-only.

Each region takes its majority ground-truth label; reported are pixel accuracy and mean IoU
over the 40 classes, and the mean region count. The choice is made on the train split (the
test split is for the final report only). Run: ``python -m benchmarks.studies.superpixel_quality``.
"""

from __future__ import annotations

import json
import warnings

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.features import make_extractor

CONFIGS = {
    "variegated (default)": ("variegated", {}),
    "slic 300": ("slic", {"n_segments": 300}),
    "slic 400": ("slic", {"n_segments": 400}),
}


class Score:
    def __init__(self, dataset, extractor):
        self.dataset, self.extractor = dataset, extractor

    def __call__(self, i):
        warnings.simplefilter("ignore", RuntimeWarning)
        frame = self.dataset[i]
        _, sp = self.extractor.superpixels(frame)
        lab = frame.label.ravel().astype(np.int64)
        reg = sp.labels.ravel().astype(np.int64)
        hist = np.bincount(reg * 41 + lab, minlength=sp.n_regions * 41).reshape(-1, 41)
        hist[:, 0] = 0
        pred = hist.argmax(1)[reg]
        m = lab > 0
        conf = np.bincount(lab[m] * 41 + pred[m], minlength=41 * 41).reshape(41, 41)
        return conf, sp.n_regions, int((sp.kinds == 1).sum())


def main():
    p = parser(__doc__, "superpixel_quality.json", STUDY_RESULTS)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--limit", type=int, default=None, help="use only the first N frames")
    p.add_argument(
        "--variegated",
        action="append",
        default=[],
        metavar="JSON",
        help="extra variegated parameters to compare, e.g. '{\"merge_colour\": 3}'",
    )
    args = p.parse_args()
    for extra in args.variegated:
        CONFIGS[f"variegated {extra}"] = ("variegated", json.loads(extra))
    registry = Registry()
    dataset = open_dataset(args.data, registry.host).subset("train")
    n = len(dataset) if args.limit is None else min(args.limit, len(dataset))
    rows = []
    for name, (sp_name, params) in CONFIGS.items():
        extractor = make_extractor(registry, superpixelizer=sp_name, superpixelizer_params=params)
        results = parallel_map(Score(dataset, extractor), range(n), jobs=args.jobs, desc=name)
        conf = sum(r[0] for r in results)
        inter = np.diag(conf)[1:]
        union = conf.sum(0)[1:] + conf.sum(1)[1:] - inter
        rows.append(
            {
                "superpixels": name,
                "pixel_accuracy": float(np.trace(conf) / conf.sum()),
                "mean_iou": float(np.mean(inter[union > 0] / union[union > 0])),
                "mean_regions": float(np.mean([r[1] for r in results])),
                "mean_planar_regions": float(np.mean([r[2] for r in results])),
                "frames": n,
                "split": "train",
            }
        )
    print_table(
        rows,
        [
            "superpixels",
            "pixel_accuracy",
            "mean_iou",
            "mean_regions",
            "mean_planar_regions",
            "frames",
        ],
    )
    save(args.out, {"rows": rows}, command_line())


if __name__ == "__main__":
    main()
