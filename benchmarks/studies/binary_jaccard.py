"""Per-category binary Jaccard on the NYUv2 test frames, unary only vs CRF, as a markdown table.

Evaluates wall, floor, ceiling and the union of the 9 scenes' objects. Needs cached features
and trained models::

    rlseg features ../shared/data/nyuv2 --cache CACHE --jobs 2
    rlseg train ../shared/data/nyuv2 --cache CACHE --models MODELS --all
    python -m benchmarks.studies.binary_jaccard --cache CACHE --models MODELS --markdown
    docs/binary_jaccard.md
"""

from __future__ import annotations

from pathlib import Path

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from rlseg_core.config.registry import Registry
from rlseg_core.io.atomic import write_text
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.training.categories import evaluate_binary, mean_row


def main():
    p = parser(__doc__, "binary_jaccard.json", STUDY_RESULTS)
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models", type=Path, required=True)
    p.add_argument("--markdown", type=Path, default=Path("docs/binary_jaccard.md"))
    args = p.parse_args()
    registry = Registry()
    names = registry.scene_categories()
    cache = feature_cache(registry, args.cache)
    frames = cache.load_all(open_dataset(args.data, registry.host).subset("test"), progress=False)
    models = {n: load_segmenter(registry, args.models, n, cache.extractor) for n in names}
    rows = evaluate_binary(models, frames)
    summary = mean_row(rows)
    print_table(rows + [summary], ["category", "frames_with_class", "jaccard_unary", "jaccard_crf"])
    command = command_line()
    recipe = [
        f"rlseg features {args.data} --cache CACHE --jobs 2",
        f"rlseg train {args.data} --cache CACHE --models MODELS --all --jobs 2",
        "python -m benchmarks.studies.binary_jaccard --cache CACHE --models MODELS --markdown "
        "docs/binary_jaccard.md",
    ]
    lines = [
        "# Binary segmenters on the NYUv2 test split",
        "",
        f"Pixel Jaccard of each category's binary mask, pooled over the {len(frames)} test frames "
        f"(unlabelled pixels ignored);",
        "segmenters trained on the 795 train frames. *Unary* thresholds the boosted probability at "
        "0.5; *CRF* is the",
        "graph-cut MAP of the binary CRF with the weights learned on held-out train frames.",
        "",
        f"Made by (feature config `{cache.extractor.config_hash}`):",
        "",
        "```",
        *recipe,
        "```",
        "",
        "| category | test frames with it | Jaccard unary | Jaccard CRF | CRF - unary |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['category']} | {r['frames_with_class']} | {100 * r['jaccard_unary']:.1f} | "
            f"{100 * r['jaccard_crf']:.1f} | {100 * (r['jaccard_crf'] - r['jaccard_unary']):+.1f} |"
        )
    lines.append(
        f"| **mean** | | **{100 * summary['jaccard_unary']:.1f}** | "
        f"**{100 * summary['jaccard_crf']:.1f}** | "
        f"**{100 * (summary['jaccard_crf'] - summary['jaccard_unary']):+.1f}** |"
    )
    write_text(args.markdown, "\n".join(lines) + "\n")
    print(f"wrote {args.markdown}")
    save(
        args.out,
        {"rows": rows, "mean": summary, "feature_hash": cache.extractor.config_hash},
        command,
    )


if __name__ == "__main__":
    main()
