"""Stage-by-stage fingerprints of one training run on the bundled sample, to find where two
processors part ways.

Each variant runs the same job in a fresh process: the features of the 40 sample frames,
then three categories trained on the 24 train frames, then their masks on the 16 test
frames. Every stage's outputs are hashed (features per frame; the example draws, unary trees,
sigmoid, CRF weights, posterior and presence trees per category; masks per category), so
that two machines' JSON files can be compared stage by stage (``--against``). The variants
imitate on one machine what differs between machines: the native thread count, and the
instruction sets numpy's, OpenCV's and OpenBLAS's kernels are dispatched to (a processor
without AVX2, through ``NPY_DISABLE_CPU_FEATURES`` and ``OPENCV_CPU_DISABLE``; OpenBLAS's
kernels of an older processor, through ``OPENBLAS_CORETYPE``). The table counts, for each
variant and stage, the outputs that differ from the unchanged run's and names the first stage
that differs.

Run: ``python -m benchmarks.fingerprints [--against OTHER_MACHINE.json]``; writes
``benchmarks/results/fingerprints.json``.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

from benchmarks.common import parser, print_table, save

#: Stages in the order a training run reaches them.
STAGES = (
    "features",
    "examples",
    "unary",
    "sigmoid",
    "crf",
    "posterior",
    "presence",
    "masks",
)

#: Categories of the sample trained by every variant (each held by several train frames).
CATEGORIES = ("bed", "chair", "pillow")

#: Environment of each variant, beside the unchanged run's.
VARIANTS = {
    "unchanged": {},
    "one native thread": {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
    "no AVX2 kernels": {
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
        "OPENCV_CPU_DISABLE": "AVX2,FMA3,AVX512_SKX,AVX512_ICL",
    },
    "older BLAS kernels": {"OPENBLAS_CORETYPE": "Sandybridge"},
}


def digest(*arrays) -> str:
    """A short hash of ``arrays``' dtypes, shapes and bytes."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def fingerprint_run() -> dict:
    """``{stage: {item: hash}}`` of one training run on the bundled sample, in this process."""
    from rlseg_core.config.registry import Registry
    from rlseg_core.io.dataset import open_dataset, sample_dataset_path
    from rlseg_core.pipeline.run import feature_cache
    from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter
    from rlseg_core.segmenter.loading import load_segmenter
    from rlseg_core.segmenter.model_store import load_ensembles, read_manifest
    from rlseg_core.training.categories import train_categories

    out = {stage: {} for stage in STAGES}
    drawn = out["examples"]
    draw = BoostedCRFSegmenter._example_pairs

    def recorded_draw(self, frames, cooc, rng):
        pairs = draw(self, frames, cooc, rng)
        calls = [k for k in drawn if k.startswith(self.category.name)]
        drawn[f"{self.category.name}#{len(calls)}"] = digest(pairs.positives, pairs.negatives)
        return pairs

    BoostedCRFSegmenter._example_pairs = recorded_draw  # only in this worker process
    registry = Registry()
    dataset = open_dataset(sample_dataset_path(), registry.host)
    with tempfile.TemporaryDirectory() as tmp:
        cache = feature_cache(registry, Path(tmp) / "cache")
        train = cache.load_all(dataset.subset("train"), progress=False)
        test = cache.load_all(dataset.subset("test"), progress=False)
        for f in train + test:
            out["features"][f.frame_id] = digest(f.regions, f.X, f.lab_mean, f.xyz_mean, f.up)
        models = Path(tmp) / "models"
        train_categories(registry, cache, train, list(CATEGORIES), models, progress=False)
        for name in CATEGORIES:
            manifest = read_manifest(models / name)
            trees = load_ensembles(models / name, manifest)
            for stage in ("unary", "presence"):
                e = trees.get(stage)
                out[stage][name] = "none" if e is None else digest(*asdict(e).values())
            out["sigmoid"][name] = digest(np.asarray(manifest["sigmoid"], np.float64))
            out["posterior"][name] = digest(np.asarray(manifest["posterior"], np.float64))
            weights = manifest["crf_weights"]
            out["crf"][name] = json.dumps(weights, sort_keys=True)
            model = load_segmenter(registry, models, name, cache.extractor)
            masks = [model.segment(f)[0] for f in test]
            out["masks"][name] = digest(*masks)
    return out


def compare(reference: dict, other: dict) -> dict:
    """``{stage: outputs differing}`` of ``other`` against ``reference``, and the first stage
    that differs (None if none)."""
    counts = {
        s: sum(other[s].get(k) != v for k, v in reference[s].items())
        + len(set(other[s]) - set(reference[s]))
        for s in STAGES
    }
    first = next((s for s in STAGES if counts[s]), None)
    return {"differing": counts, "first": first}


def run_variant(env: dict) -> dict:
    """:func:`fingerprint_run` in a fresh process with ``env`` added to this one's."""
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.fingerprints", "--worker"],
        env={**os.environ, **env},
        cwd=Path(__file__).resolve().parent.parent,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    if "--worker" in sys.argv:
        print(json.dumps(fingerprint_run()))
        return
    p = parser(__doc__.splitlines()[0], "fingerprints.json")
    p.add_argument("--against", type=Path, help="another machine's fingerprints.json")
    args = p.parse_args()
    runs = {name: run_variant(env) for name, env in VARIANTS.items()}
    if args.against is not None:
        runs["the other machine"] = json.loads(args.against.read_text())["runs"]["unchanged"]
    rows = []
    for name, run in runs.items():
        if name == "unchanged":
            continue
        found = compare(runs["unchanged"], run)
        rows.append({"variant": name, **found["differing"], "first": found["first"] or "-"})
    print_table(rows, ["variant", *STAGES, "first"])
    save(
        args.out,
        {"categories": list(CATEGORIES), "variants": VARIANTS, "rows": rows, "runs": runs},
        "python -m benchmarks.fingerprints " + " ".join(sys.argv[1:]),
    )


if __name__ == "__main__":
    main()
