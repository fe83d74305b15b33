"""Few-shot curve: the test Jaccard of a new category trained from 5, 10, 20, 50, 100 or all
the train frames, the number a user deciding how many frames to label needs.

Run: ``python -m benchmarks.studies.few_shot --cache CACHE --jobs 2`` after ``rlseg features DATA
--split all --cache CACHE``. For each of ``--categories`` (trained alone, as a category added
to a copy of the pack would be) and each size below all, ``--seeds`` draws that many train
frames holding the class (the frames a user would label; a size no smaller than their number
is left out); "all" is every train frame. Each
model is scored on the test frames (pooled Jaccard after the CRF, ``rlseg eval-binary``'s). The
test split is only reported here: nothing is chosen by it. Writes
``benchmarks/studies/results/few_shot.json`` and the plot ``docs/few_shot.png``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import STUDY_RESULTS, parser, print_table, save
from benchmarks.train_one_category import frames_holding
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.loading import load_models
from rlseg_core.training.categories import evaluate_binary, train_categories


def _split(data: Path, cache_dir: Path, split: str) -> tuple:
    """The registry, the cache and the features of a split (read by each job: the frames are
    not sent to the workers)."""
    registry = Registry()
    cache = feature_cache(registry, cache_dir)
    dataset = open_dataset(data, registry.host).subset(split)
    return registry, cache, cache.load_all(dataset, progress=False, region_maps=False)


class _Trial:
    """Picklable job: train one category from one draw of frames, score it on the test frames
    (each worker reads the frames from the cache itself)."""

    def __init__(self, data: Path, cache_dir: Path):
        self.data, self.cache_dir = data, cache_dir

    def __call__(self, trial: tuple[str, int | None, int]) -> dict:
        name, size, seed = trial
        registry, cache, train = _split(self.data, self.cache_dir, "train")
        test = _split(self.data, self.cache_dir, "test")[2]
        cid = registry.category(name).class_id
        frames = train if size is None else frames_holding(train, cid, size, seed)
        with tempfile.TemporaryDirectory() as tmp:
            train_categories(registry, cache, frames, [name], tmp, progress=False)
            models = load_models(registry, tmp, [name], cache.extractor)
            row = evaluate_binary(models, test)[0]
        return {
            "category": name,
            "frames": len(frames),
            "size": "all" if size is None else size,
            "seed": seed,
            "jaccard_crf": 100 * row["jaccard_crf"],
            "jaccard_unary": 100 * row["jaccard_unary"],
        }


def summary(rows: list[dict]) -> list[dict]:
    """Per category and size: the mean, lowest and highest test Jaccard over the seeds."""
    out = []
    for key in dict.fromkeys((r["category"], r["size"]) for r in rows):
        values = [r["jaccard_crf"] for r in rows if (r["category"], r["size"]) == key]
        out.append(
            {
                "category": key[0],
                "size": key[1],
                "jaccard_mean": float(np.mean(values)),
                "jaccard_min": float(np.min(values)),
                "jaccard_max": float(np.max(values)),
                "seeds": len(values),
            }
        )
    return out


def plot(path: Path, table: list[dict], n_train: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name in dict.fromkeys(r["category"] for r in table):
        rows = [r for r in table if r["category"] == name]
        x = [n_train if r["size"] == "all" else r["size"] for r in rows]
        mean = np.array([r["jaccard_mean"] for r in rows])
        low, high = [r["jaccard_min"] for r in rows], [r["jaccard_max"] for r in rows]
        ax.errorbar(x, mean, yerr=[mean - low, high - mean], marker="o", capsize=3, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("labelled train frames (the class in each; rightmost: all train frames)")
    ax.set_ylabel("test Jaccard after the CRF (%)")
    ax.set_title("A new category from a few labelled frames (mean, lowest-highest seed)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    p = parser(__doc__.splitlines()[0], "few_shot.json", STUDY_RESULTS)
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--categories", default="chair,pillow,lamp,television")
    p.add_argument("--sizes", default="5,10,20,50,100")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--plot", type=Path, default=Path("docs/few_shot.png"))
    args = p.parse_args()
    registry, _, train = _split(args.data, args.cache, "train")
    test = _split(args.data, args.cache, "test")[2]
    seeds = [int(s) for s in args.seeds.split(",")]
    holding = {  # a size no smaller than the frames holding the class is "all" of them
        name: sum(f.label_hist[:, registry.category(name).class_id].sum() > 0 for f in train)
        for name in registry.select(args.categories)
    }
    trials = [
        (name, int(size), seed)
        for name in registry.select(args.categories)
        for size in args.sizes.split(",")
        if int(size) < holding[name]
        for seed in seeds
    ]
    trials += [(name, None, 0) for name in registry.select(args.categories)]
    trials.sort(key=lambda t: (t[0], t[1] is None, t[1] or 0, t[2]))
    rows = parallel_map(_Trial(args.data, args.cache), trials, jobs=args.jobs, desc="trials")
    table = summary(rows)
    print_table(table, ["category", "size", "jaccard_mean", "jaccard_min", "jaccard_max", "seeds"])
    plot(args.plot, table, len(train))
    save(
        args.out,
        {
            "train_frames": len(train),
            "test_frames": len(test),
            "train_frames_holding_the_class": holding,
            "summary": table,
            "trials": rows,
        },
        "python -m benchmarks.studies.few_shot " + " ".join(sys.argv[1:]),
    )


if __name__ == "__main__":
    main()
