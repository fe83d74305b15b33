"""Mutation check: plausible one-line bugs put into the code one at a time; the tests must fail.

The mutants are put into a temporary copy of the project's tracked files (and its compiled
tree walk), never into the working tree: each replaces one exact snippet of one file of the
copy (it must occur exactly once), runs the test modules that should notice, there, and
restores the file. A mutant is *killed* when pytest fails. Prints a table and writes JSON; it
is developer tooling, not part of CI.
Run: ``python benchmarks/mutation_check.py [--only N,M]`` from the project root.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import print_table, save

ROOT = Path(__file__).resolve().parent.parent

#: How the tests are run, in the copy of the tree.
PYTEST = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]

SCALE_TEST = (
    "segmenter/test_segmenters.py::"
    "test_searched_crf_scales_come_from_their_grids_and_are_what_the_model_segments_with"
)

NEGATIVE_DEPTH_TEST = (
    "cli/test_bad_input.py::test_negative_depth_is_missing_unless_it_is_most_of_the_frame"
)

#: (file, original snippet, mutated snippet, test modules that should catch it)
MUTANTS = [
    (
        "rlseg_core/metrics.py",
        "predicted = np.bincount(label, labelled, minlength=n_classes)",
        "predicted = np.bincount(label, hist.sum(axis=1), minlength=n_classes)",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/combine/canvas.py",
        "overlap / np.maximum(new_size[b], 1e-9) > overlap",
        "overlap / np.maximum(new_size[b], 1e-9) < overlap",
        ["combine/test_combine_policies.py"],
    ),
    (
        "rlseg_core/combine/lspi.py",
        "phi.T @ (phi - gamma * nxt)",
        "phi.T @ (phi + gamma * nxt)",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/segmenter/examples.py",
        "weight = cooc[class_id, NC].astype(np.float64)",
        "weight = 1.0 / np.maximum(cooc[class_id, NC], 1)",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/metrics.py",
        "counts[i] = hit[m].sum(), labelled[m].sum() + hit[~m].sum()",
        "counts[i] = hit[m].sum(), labelled[m].sum()",
        ["test_pinned_behaviour.py"],
    ),
    (
        "plugins/policies.py",
        "key=lambda i: (-obs.present[self.scenario.actions[i]], i)",
        "key=lambda i: (obs.present[self.scenario.actions[i]], i)",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/combine/mdp.py",
        "else self.value - previous",
        "else self.value",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/io/cache.py",
        "if meta[1] != self.extractor.config_hash:",
        "if False:",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/io/cache.py",
        "if len(meta) != len(_META) or meta[3] != key:",
        "if False:",
        ["test_pinned_behaviour.py"],
    ),
    (
        "rlseg_core/segmenter/trees.py",
        "if ((e.left < 0) | (e.left >= width) | (e.right < 0) | (e.right >= width)).any():",
        "if False:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/segmenter/trees.py",
        "if ((e.feature < 0) | (e.feature >= e.n_features)).any():",
        "if False:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/segmenter/trees.py",
        "if ((e.left <= col) & inner).any() or ((e.right <= col) & inner).any():",
        "if False:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/io/bounded.py",
        'if dtype.hasobject or dtype.kind not in "biufU" or dtype.subdtype is not None:',
        "if False:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/io/model_store.py",
        'if not _PART_FILE.fullmatch(entry["file"]):',
        "if False:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/io/model_store.py",
        'if sha256(path) != entry["sha256"]:',
        "if False:",
        ["segmenter/test_segmenters.py"],
    ),
    (
        "rlseg_core/io/model_store.py",
        "if not (folder / MANIFEST).is_file() and any(folder.iterdir()):",
        "if False:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/config/registry.py",
        '    if not isinstance(name, str) or not name.strip():\n        return "a category name '
        'must be a non-empty string"',
        "    return None",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/io/atomic.py",
        "parse_constant=_refuse_constant",
        "parse_constant=float",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/regions/features.py",
        "stable_int(frame.content_hash)",
        "stable_int(frame.frame_id)",
        ["cli/test_bad_input.py"],
    ),
    (
        "rlseg_core/io/images.py",
        'if data[:2] == b"\\xff\\xd8" and _JPEG_END not in data:',
        "if False:",
        ["cli/test_bad_input.py"],
    ),
    (
        "rlseg_core/segmenter/crf.py",
        "source, sink = weights.unary * -np.log1p(-p), weights.unary * -np.log(p)",
        "sink, source = weights.unary * -np.log1p(-p), weights.unary * -np.log(p)",
        ["segmenter/test_segmenters.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "return np.concatenate([i, j]), np.concatenate([j, i]), np.concatenate([w, w])",
        "return np.concatenate([i, j]), np.concatenate([i, j]), np.concatenate([w, w])",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/segmenter/trees.py",
        "node = 2 * node + 2 - flat.goes_left(at, *nodes)",
        "node = 2 * node + 1 + flat.goes_left(at, *nodes)",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "codes = (groups * width)[:, None] + np.arange(width)",
        "codes = (groups * width)[:, None] + np.arange(width)[::-1]",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/combine/canvas.py",
        "free |= clash & ((prob > self.prob) | tie)",
        "free |= clash & ((prob < self.prob) | tie)",
        ["combine/test_combine_policies.py"],
    ),
    (
        "rlseg_core/segmenter/training.py",
        "return type(model)(model.category, model.feature_names, **stored).params == model.params",
        "return True",
        ["segmenter/test_segmenters.py"],
    ),
    (
        "rlseg_core/segmenter/examples.py",
        "return labelled & (features.region_fraction(class_id) > positive_fraction)",
        "return labelled & (features.region_fraction(class_id) >= positive_fraction)",
        ["segmenter/test_segmenters.py::test_categories_without_a_positive_region_are_untrainable"],
    ),
    (
        "rlseg_core/combine/policy.py",
        'params = {**registry.config.defaults["policy_params"].get(name, {}), **given}',
        "params = dict(given)",
        ["config/test_registry.py"],
    ),
    (
        "rlseg_core/combine/lspi.py",
        "result.weights = best[1] if params.keep_best else w",
        "result.weights = w",
        [
            "combine/test_combine_policies.py::test_lspi_can_keep_its_best_iterate_when_policy_iter"
            "ation_oscillates"
        ],
    ),
    (
        "rlseg_core/experiments/scenes.py",
        "            policy = learned\n            if policy is None:",
        "            policy = None\n            if policy is None:",
        [
            "combine/test_combine_policies.py::test_policies_can_learn_from_other_frames_than_the_"
            "scored_ones"
        ],
    ),
    (
        "rlseg_core/experiments/cross_fit.py",
        "            fit,\n            trainable,\n",
        "            held_out,\n            trainable,\n",
        ["experiments/test_cross_fit.py"],
    ),
    (
        "rlseg_core/experiments/cross_fit.py",
        "return [o for o in observations if all(n in o.masks for n in names)]",
        "return [o for o in observations if any(n in o.masks for n in names)]",
        ["experiments/test_cross_fit.py"],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        'fitting = [rest for _, rest in plan] + ([list(frames)] if p["refit"] else [])',
        "fitting = [list(frames)]",
        [
            "segmenter/test_segmenters.py::test_a_category_is_untrainable_when_its_only_positive_"
            "frame_is_held_out"
        ],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "        np.minimum.at(joined, j, lower)\n",
        "",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/segmenter/trees.py",
        "        out += column\n",
        "        out = out + column * (1 + 1e-15)\n",
        [
            "io/test_model_files.py::test_without_the_compiled_walk_numpy_walks_with_the_same_numbers"
        ],
    ),
    (
        "plugins/feature_blocks.py",
        "if self.codebook.source != self.source:",
        "if self.codebook.source == self.codebook.source + 'x':",
        ["regions/test_textons.py"],
    ),
    (
        "rlseg_core/io/frame_store.py",
        "m.madvise(mmap.MADV_DONTNEED)",
        "m.madvise(mmap.MADV_NORMAL)",
        ["io/test_frame_store.py"],
    ),
    (
        "plugins/feature_blocks.py",
        "out += wide > e",
        "out += wide >= e",
        ["regions/test_shape_and_pattern_blocks.py"],
    ),
    (
        "rlseg_core/regions/superpixels.py",
        "(np.cumsum(present) - 1)[labels]",
        "np.cumsum(present)[labels] - (labels > 0)",
        ["regions/test_superpixels_features.py"],
    ),
    (
        "plugins/feature_blocks.py",
        "out[starts + counts - 1] = 1.0",
        "out[starts] = 0.0",
        ["regions/test_shape_and_pattern_blocks.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "np.bincount(groups, terms[:, c], n_groups)",
        "np.bincount(groups, flat[:, c], n_groups)",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/combine/mdp.py",
        'if overlap == "margin" and self.shifts is not None:',
        'if overlap == "probability" and self.shifts is not None:',
        ["combine/test_combine_policies.py"],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "[frames[i] for j, i in enumerate(order) if j % folds != k],",
        "[frames[i] for j, i in enumerate(order)],",
        [
            "segmenter/test_segmenters.py::"
            "test_cross_fitted_calibration_learns_from_every_frame_out_of_fold"
        ],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "balance = len(y) / (2.0 * np.bincount(y, minlength=2))",
        "balance = np.ones(2)",
        [
            "segmenter/test_segmenters.py::"
            "test_balanced_class_weights_raise_the_rare_positives_decision"
        ],
    ),
    (
        "rlseg_core/regions/features.py",
        "groups = np.where(valid, labels, -1) if valid_only else labels",
        "groups = labels",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/regions/features.py",
        "reduce = np.maximum if largest else np.minimum",
        "reduce = np.minimum if largest else np.maximum",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/regions/superpixels.py",
        "boundary = np.bincount(at, self.boundary[differ], len(codes)).astype(np.int32)",
        "boundary = np.bincount(at, None, len(codes)).astype(np.int32)",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/regions/superpixels.py",
        "counts = tally[codes]",
        "counts = np.ones_like(codes)",
        ["regions/test_superpixels_features.py"],
    ),
    (
        "plugins/feature_blocks.py",
        "out += wide > e",
        "out += wide >= e",
        ["regions/test_shape_and_pattern_blocks.py"],
    ),
    (
        "plugins/feature_blocks.py",
        "brighter = lightness + self.tolerance",
        "brighter = lightness - self.tolerance",
        ["regions/test_shape_and_pattern_blocks.py"],
    ),
    (
        "rlseg_core/geometry/gravity.py",
        "np.negative(n, out=n, where=facing[..., None])",
        "np.negative(n, out=n, where=~facing[..., None])",
        ["regions/test_superpixels_features.py"],
    ),
    (
        "rlseg_core/geometry/vectors.py",
        "np.subtract(a2 * b0, a0 * b2, out=out[..., 1])",
        "np.subtract(a0 * b2, a2 * b0, out=out[..., 1])",
        ["regions/test_superpixels_features.py"],
    ),
    (
        "rlseg_core/segmenter/examples.py",
        'hardest = np.sort(np.argsort(-score, kind="stable")[:n])',
        'hardest = np.sort(np.argsort(score, kind="stable")[:n])',
        [
            "segmenter/test_segmenters.py::"
            "test_hardest_negatives_are_the_top_scoring_undrawn_candidates"
        ],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "pairs = pairs.with_hardest(frames, lambda f: unary.decision_function(design(f)), n_hard)",
        "pairs = pairs.with_hardest(frames, lambda f: -unary.decision_function(design(f)), n_hard)",
        ["segmenter/test_segmenters.py::test_hard_negatives_lower_the_unarys_false_positives"],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "weight = np.concatenate([positive, negative]).astype(np.float64)",
        "weight = np.concatenate([negative, positive]).astype(np.float64)",
        [
            "segmenter/test_segmenters.py::"
            "test_posterior_estimates_the_share_of_class_pixels_over_every_region"
        ],
    ),
    (
        "rlseg_core/combine/mdp.py",
        'if overlap == "posterior" and self.posteriors and name in self.posteriors:',
        'if overlap == "margin" and self.posteriors and name in self.posteriors:',
        ["combine/test_combine_policies.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        "if frame() is features and X() is features.X:",
        "if frame() is features:",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        'key = ("design", own.tobytes(), context.tobytes(), tuple(kinds), tuple(normals))',
        'key = ("design", own.tobytes(), context.tobytes(), tuple(normals))',
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "up = height[other] > height[region]",
        "up = height[other] < height[region]",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        "rows = rows.view() if rows is X else rows.astype(np.float32, copy=False)",
        "rows = rows if rows is X else rows.astype(np.float32, copy=False)",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        "            for k in CONTEXT_KINDS\n            if k in kinds\n",
        "            for k in kinds\n",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        '    "vertical": 2,\n',
        '    "vertical": 1,\n',
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "exact = (reach.astype(np.int8) - within.astype(np.int8)).tocoo()",
        "exact = reach.astype(np.int8).tocoo()",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "w = np.asarray(pixel_count, np.float64)[other]",
        "w = np.ones(len(other))",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/layout.py",
        "& (np.abs(normals[:, 0]) < np.sin(np.radians(WALL_TILT_DEGREES)))",
        "& (np.abs(normals[:, 0]) > np.sin(np.radians(WALL_TILT_DEGREES)))",
        ["regions/test_layout.py"],
    ),
    (
        "rlseg_core/regions/layout.py",
        "        & (share >= WALL_MIN_SHARE)\n",
        "",
        ["regions/test_layout.py"],
    ),
    (
        "rlseg_core/regions/layout.py",
        "gap = np.abs(((pos[known, None, 1:] - pos[None, wall, 1:]) * facing).sum(axis=2))",
        "gap = ((pos[known, None, 1:] - pos[None, wall, 1:]) * facing).sum(axis=2)",
        ["regions/test_layout.py"],
    ),
    (
        "rlseg_core/regions/layout.py",
        "out[known, 4] = np.abs((normals[known, 1:] * facing[nearest]).sum(axis=1))",
        "out[known, 4] = np.abs((normals[known, 1:] * facing[0]).sum(axis=1))",
        ["regions/test_layout.py"],
    ),
    (
        "rlseg_core/regions/layout.py",
        "out[known, 3] = gap[np.arange(len(gap)), nearest]",
        "out[:, 3] = gap[np.arange(len(gap)), nearest].mean()",
        ["regions/test_layout.py"],
    ),
    (
        "rlseg_core/segmenter/trees.py",
        "if not X.flags.writeable and X.flags.owndata:",
        "if True:",
        ["io/test_model_files.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "return csr_array((data[order], columns[order], indptr), shape=(n_groups, n_columns))",
        "return csr_array((data, columns[order], indptr), shape=(n_groups, n_columns))",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "sums = _grouped_rows(region, n, neighbour, w, n) @ flat",
        "sums = _grouped_rows(neighbour, n, region, w, n) @ flat",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "    total = np.bincount(region, w, n)\n",
        "    total = np.bincount(region, None, n).astype(np.float64)\n",
        ["regions/test_reductions.py"],
    ),
    (
        "rlseg_core/combine/plan.py",
        "complete = scene is None and (labels is None or asks_for_every(labels))",
        "complete = scene is None and labels is None",
        ["test_api.py", "combine/test_combine_policies.py"],
    ),
    (
        "rlseg_core/combine/plan.py",
        "return complete if fill is None else bool(fill)",
        "return bool(fill)",
        ["test_api.py", "combine/test_combine_policies.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        "        if rows is not None:\n            return rows\n",
        "",
        ["io/test_frame_store.py"],
    ),
    (
        "rlseg_core/io/frame_store.py",
        'out.write(np.ascontiguousarray(rows, "<f4").tobytes())',
        'out.write(np.ascontiguousarray(rows[::-1], "<f4").tobytes())',
        ["io/test_frame_store.py"],
    ),
    (
        "rlseg_core/io/frame_store.py",
        'design_rows={k: self._array(f"rows-{k}")[r0:r1] for k in self._design_keys},',
        'design_rows={k: self._array(f"rows-{k}")[r0 : r0 + 1] for k in self._design_keys},',
        ["io/test_frame_store.py"],
    ),
    (
        "rlseg_core/io/frame_store.py",
        'for base in arrays + list(getattr(f, "design_rows", {}).values()):',
        "for base in arrays:",
        ["io/test_frame_store.py"],
    ),
    (
        "rlseg_core/segmenter/training.py",
        "return {name: rows for name, rows in named if readers[name] > 1}",
        "return {name: rows for name, rows in named}",
        ["io/test_frame_store.py"],
    ),
    (
        "rlseg_core/regions/context.py",
        'digest.update(f"{mask.size}:".encode() + np.packbits(mask).tobytes())',
        "digest.update(np.packbits(mask).tobytes())",
        ["regions/test_context.py"],
    ),
    (
        "rlseg_core/metrics.py",
        "spread = mean_jaccard(second, draws) - mean_jaccard(first, draws)",
        "spread = mean_jaccard(second, draws) - mean_jaccard(first, draws[::-1])",
        ["test_metrics.py::test_paired_bootstrap_matches_resampling_frame_by_frame"],
    ),
    (
        "rlseg_core/cli/__init__.py",
        'if not getattr(args, "debug", False):',
        'if getattr(args, "debug", False):',
        ["cli/test_bad_input.py::test_a_frame_without_depth_warns_in_one_line_naming_its_file"],
    ),
    (
        "rlseg_core/geometry/gravity.py",
        "estimate_up(normals, valid, where=frame.source)",
        "estimate_up(normals, valid)",
        ["cli/test_bad_input.py::test_a_frame_without_depth_warns_in_one_line_naming_its_file"],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "scales = (w.colour_scale, w.spatial_scale)",
        "scales = (base.colour_scale, base.spatial_scale)",
        [SCALE_TEST],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "if len(scales) > 1:",
        "if len(scales) > 1 and False:",
        [SCALE_TEST],
    ),
    (
        "rlseg_core/io/cache.py",
        'if not isinstance(key, str) or not key or any(c in key for c in "/\\\\\\0"):',
        "if False:",
        ["regions/test_superpixels_features.py::test_cache_is_reused_and_keyed_by_config"],
    ),
    (
        "rlseg_core/io/label_images.py",
        "        if foreign:",
        "        if False:",
        ["combine/test_combine_policies.py::test_segment_bad_inputs"],
    ),
    (
        "rlseg_core/io/frame.py",
        "depth[~finite | (depth <= 0)] = np.nan",
        "depth[~finite | (depth == 0)] = np.nan",
        [NEGATIVE_DEPTH_TEST],
    ),
    (
        "rlseg_core/io/frame.py",
        "if negative > np.count_nonzero(finite & (depth > 0)):",
        "if False:",
        [NEGATIVE_DEPTH_TEST],
    ),
    (
        "rlseg_core/io/frame.py",
        "elif low <= median * depth_scale**2 <= high:",
        "elif False:",
        ["test_api.py::test_steps_and_bad_arrays"],
    ),
    (
        "rlseg_core/io/atomic.py",
        "if folder.exists() and not folder.is_dir():",
        "if False:",
        [
            "segmenter/test_segmenters.py::"
            "test_models_are_not_written_into_a_folder_holding_other_things"
        ],
    ),
    (
        "rlseg_core/cli/data.py",
        "{shares or 'none (no frame has labels)'}",
        "{shares}",
        ["io/test_datasets.py::test_camera_folder_problems_and_segmentation"],
    ),
    (
        "rlseg_core/regions/features.py",
        'return _short_hash({k: v for k, v in self.config.items() if k != "n_classes"})',
        "return _short_hash(self.config)",
        ["io/test_pack.py::test_a_class_added_to_the_label_space_leaves_the_pack_usable"],
    ),
    (
        "rlseg_core/io/frame.py",
        "if low < 0 or high > n_classes:",
        "if False:",
        ["io/test_datasets.py::test_camera_folder_with_labels_and_splits"],
    ),
    (
        "rlseg_core/combine/plan.py",
        'registry.host.get("policies", policy).needs_fitting',
        'not registry.host.get("policies", policy).needs_fitting',
        ["io/test_pack.py::test_api_loads_the_pack_and_its_scene_policy"],
    ),
    (
        "rlseg_core/regions/reductions.py",
        "back = np.asarray(values, np.float64)[mirror.regions[:, ::-1]]",
        "back = np.asarray(values, np.float64)[mirror.regions]",
        ["combine/test_flip_average.py"],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        "decision = 0.5 * (decision + mirrored)",
        "decision = mirrored",
        ["combine/test_flip_average.py"],
    ),
    (
        "rlseg_core/io/frame.py",
        "Intrinsics(k.fx, k.fy, self.shape[1] - 1 - k.cx, k.cy)",
        "Intrinsics(k.fx, k.fy, k.cx, k.cy)",
        ["combine/test_flip_average.py"],
    ),
    (
        "rlseg_core/segmenter/training.py",
        "return model.segment(features, mirror=mirror)",
        "return model.segment(features)",
        ["combine/test_flip_average.py"],
    ),
    (
        "rlseg_core/segmenter/boosted_crf.py",
        'max_depth=p["max_depth"] or None, max_features=p["max_features"]',
        'max_depth=p["max_depth"] or None',
        [
            "segmenter/test_segmenters.py::test_column_subsampling_spreads_the_splits_over_more_"
            "features_and_is_seeded"
        ],
    ),
    (
        "rlseg_core/segmenter/training.py",
        "cut = [segment_frame(name, model, f, m) for f, m in paired]",
        "cut = [segment_frame(name, model, f, None) for f, m in paired]",
        [
            "combine/test_flip_average.py::test_eval_binary_with_flip_averaging_scores_the_averaged_masks"
        ],
    ),
    (
        "rlseg_core/cli/train.py",
        'return {k: 100 * v if k.startswith("jaccard_") else v for k, v in row.items()}',
        'return {k: v if k.startswith("jaccard_") else v for k, v in row.items()}',
        ["cli/test_cli.py::test_train_and_eval_binary"],
    ),
    (
        "rlseg_core/combine/plan.py",
        'policy is not None and not registry.host.get("policies", policy).needs_fitting',
        'policy is not None and registry.host.get("policies", policy).needs_fitting',
        [
            "experiments/test_build_pack.py::test_a_scenes_policy_file_is_read_once_and_only_when_"
            "it_is_asked_for"
        ],
    ),
    (
        "rlseg_core/segmenter/presence.py",
        'return fit(0.5 / counts[y]), "balanced"',
        "raise",
        ["segmenter/test_presence.py"],
    ),
    (
        "rlseg_core/segmenter/presence.py",
        'return fit(None), "uniform"',
        'return fit(0.5 / np.bincount(y, minlength=2)[y]), "uniform"',
        ["segmenter/test_presence.py"],
    ),
    (
        "rlseg_core/cli/train.py",
        "mirrors = mirror_features(args, cache, dataset)",
        "mirrors = None",
        [
            "combine/test_flip_average.py::test_train_policy_learns_from_the_scenes_frames_flip_"
            "averaged_when_asked"
        ],
    ),
    (
        "rlseg_core/config/parameters.py",
        "above = low is None or (value > low if low_open else value >= low)",
        "above = low is None or (value >= low if low_open else value > low)",
        ["config/test_parameters.py"],
    ),
    (
        "rlseg_core/config/parameters.py",
        "if not _is_integer(value) or",
        "if not isinstance(value, numbers.Integral) or",
        ["config/test_parameters.py"],
    ),
    (
        "rlseg_core/config/registry.py",
        "if key in out:",
        "if False:",
        ["config/test_parameters.py"],
    ),
    (
        "rlseg_core/segmenter/training.py",
        "own = exc.parameter in category.params",
        "own = False",
        ["config/test_parameters.py"],
    ),
    (
        "rlseg_core/combine/plan.py",
        "if learned is not None and learned != bool(flip_average):",
        "if False:",
        [
            "combine/test_flip_average.py::test_train_policy_learns_from_the_scenes_frames_flip_"
            "averaged_when_asked"
        ],
    ),
    (
        "rlseg_core/io/frame.py",
        "if isinstance(value, bool) or not isinstance(value, numbers.Real):",
        "if False:",
        ["test_api.py::test_bad_intrinsics_name_the_field"],
    ),
    (
        "rlseg_core/regions/context.py",
        "MEMO_FRAMES = 2",
        "MEMO_FRAMES = 1",
        [
            "regions/test_context.py::test_design_rows_are_shared_by_requests_of_the_last_two_frames_only"
        ],
    ),
    (
        "rlseg_core/inference.py",
        "if rgb.shape != (*self.label.shape, 3) or rgb.dtype != np.uint8:",
        "if rgb.dtype != np.uint8:",
        ["test_api.py::test_cli_label_png_comes_with_a_legend"],
    ),
    (
        "rlseg_core/parallel.py",
        'warnings.filterwarnings("ignore", _JOBLIB_EXIT_EARLY, UserWarning)',
        "pass",
        ["test_parallel.py"],
    ),
    (
        "rlseg_core/inference.py",
        "if not rgb.size:",
        "if False:",
        ["test_api.py::test_steps_and_bad_arrays"],
    ),
    (
        "rlseg_core/io/frame.py",
        "if not rgb.size:",
        "if False:",
        ["io/test_datasets.py::test_frame_validation_messages"],
    ),
    (
        "rlseg_core/io/frame.py",
        "if path.is_dir():",
        "if False:",
        ["io/test_datasets.py::test_missing_rgb_file_is_named"],
    ),
    (
        "rlseg_core/metrics.py",
        "100 * float(hit.sum() / gt.sum())",
        "100 * float(np.trace(conf[1:, 1:]) / conf[1:].sum())",
        ["test_metrics.py::test_a_label_subset_is_scored_on_its_own_classes_pixels"],
    ),
    (
        "rlseg_core/combine/plan.py",
        "        if self.complete:",
        "        if False:",
        [
            "combine/test_combine_policies.py::"
            "test_segmenting_a_dataset_writes_every_frame_and_prints_its_scores"
        ],
    ),
    (
        "rlseg_core/cli/segment.py",
        "    if any(r.scene and r.scene != scene for r in dataset.records):",
        "    if False:",
        ["test_metrics.py::test_evaluate_says_when_a_scene_is_scored_on_other_scenes_frames"],
    ),
    (
        "rlseg_core/errors.py",
        "n=1, cutoff=0.7)",
        "n=1, cutoff=1.0)",
        ["config/test_registry.py::test_label_subset_unknown_name"],
    ),
    (
        "rlseg_core/cli/common.py",
        "if labels_for and chosen.label_of(chosen.records[0]) is None:",
        "if False:",
        ["io/test_datasets.py::test_work_that_needs_labels_refuses_an_unlabelled_folder_first"],
    ),
    (
        "rlseg_core/combine/plan.py",
        "loaded = load_models(registry, folder, played.names, extractor)",
        "loaded = load_models(registry, folder, scenario.names, extractor)",
        [
            "combine/test_flip_average.py::"
            "test_train_policy_learns_from_the_scenes_frames_flip_averaged_when_asked"
        ],
    ),
    (
        "rlseg_core/errors.py",
        '    return " ".join(name.lower().replace("_", " ").replace("-", " ").split())',
        "    return name",
        ["config/test_registry.py::test_label_subset_unknown_name"],
    ),
    (
        "rlseg_core/inference.py",
        "        if policy.needs_ground_truth:",
        "        if False:",
        ["test_api.py::test_a_policy_that_needs_ground_truth_is_refused_before_any_frame"],
    ),
    (
        "rlseg_core/io/frame.py",
        "        if not (finite > 0).any():",
        "        if False:",
        ["io/test_datasets.py::test_a_frame_without_valid_depth_is_warned_of"],
    ),
    (
        "rlseg_core/config/registry.py",
        "        known = [n for n in self.categories if n in set(trained)]",
        "        known = [n for n in trained if n in self.categories]",
        [
            "config/test_registry.py::test_every_trained_category_comes_in_the_registry_order",
            "test_api.py::test_every_trained_category_is_laid_in_the_order_labels_all_lays_them",
        ],
    ),
    (
        "rlseg_core/cli/train.py",
        "    every = args.all or asks_for_every(args.labels)",
        "    every = args.all",
        ["cli/test_cli.py::test_train_and_eval_binary_choose_categories_as_segment_does"],
    ),
    (
        "rlseg_core/cli/train.py",
        "names = registry.choose(args.labels, args.scene, trained=trained_categories(folder))",
        "names = registry.choose(args.labels, None, trained=trained_categories(folder))",
        ["cli/test_cli.py::test_train_and_eval_binary_choose_categories_as_segment_does"],
    ),
    (
        "rlseg_core/experiments/build_pack.py",
        '"train_frame_keys": sorted(f.content_key for f in frames),',
        '"train_frame_keys": [],',
        ["experiments/test_build_pack.py::test_pack_manifest_records_data_features_and_scores"],
    ),
    (
        "rlseg_core/cli/common.py",
        "            pack.trained_on(frames) if pack is not None else []",
        "            []",
        ["io/test_pack.py::test_scores_of_the_packs_own_training_frames_are_said_to_be_in_sample"],
    ),
    (
        "rlseg_core/cli/train.py",
        "    in_sample = warn_in_sample(folder, frames)",
        "    in_sample = []",
        ["io/test_pack.py::test_scores_of_the_packs_own_training_frames_are_said_to_be_in_sample"],
    ),
    (
        "rlseg_core/cli/common.py",
        '"the policy learned from": [f.frame_id for f in frames if f.content_key in learned],',
        '"the policy learned from": [],',
        [
            "combine/test_flip_average.py::"
            "test_train_policy_learns_from_the_scenes_frames_flip_averaged_when_asked"
        ],
    ),
    (
        "rlseg_core/cli/train.py",
        '"frame_keys": sorted(o.features.content_key for o in observations),',
        '"frame_keys": [],',
        [
            "combine/test_flip_average.py::"
            "test_train_policy_learns_from_the_scenes_frames_flip_averaged_when_asked"
        ],
    ),
    (
        "rlseg_core/cli/common.py",
        "    return [f.frame_id for f in frames if f.frame_id in in_sample]",
        "    return []",
        ["io/test_pack.py::test_scores_of_the_packs_own_training_frames_are_said_to_be_in_sample"],
    ),
]


def tree_copy(into: Path) -> Path:
    """Copy the files git tracks under :data:`ROOT` (as they are in the working tree) and the
    compiled tree walk into ``into``; the copy's root."""
    listed = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split("\0")
    built = [p.relative_to(ROOT) for p in (ROOT / "rlseg_core" / "segmenter").glob("_treewalk*.so")]
    for name in [Path(n) for n in listed if n] + built:
        if (ROOT / name).is_file():
            (into / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, into / name)
    # the built-in plugins install as ``rlseg_plugins`` from ``plugins/``; without this name in
    # the copy, an editable install would import them from the working tree, unmutated
    (into / "rlseg_plugins").symlink_to("plugins", target_is_directory=True)
    return into


def check_imports(root: Path) -> None:
    """Stop unless the tests run in ``root`` import rlseg's packages from ``root`` itself."""
    shown = subprocess.run(
        [
            sys.executable,
            "-c",
            "import rlseg_core, rlseg_plugins; print(rlseg_core.__file__); "
            "print(rlseg_plugins.__file__)",
        ],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    outside = [f for f in shown if not Path(f).is_relative_to(root)]
    if outside:
        sys.exit(f"the copy's tests would import {', '.join(outside)}, not the copy's files")


def run_mutant(
    index: int, file: str, old: str, new: str, tests: list[str], timeout: float, root: Path
) -> dict:
    """Put one mutant into the copy at ``root``, run its ``tests`` there and restore the file."""
    path = root / file
    original = path.read_text()
    if original.count(old) != 1:
        return {
            "mutant": index,
            "file": file,
            "status": f"snippet found {original.count(old)} times",
            "killed": False,
            "seconds": 0.0,
        }
    start = time.perf_counter()
    try:
        path.write_text(original.replace(old, new))
        cmd = [*PYTEST, "-x", *[f"tests/{t}" for t in tests]]
        try:
            done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout)
            killed = done.returncode != 0
            status = "killed" if killed else "survived"
        except subprocess.TimeoutExpired:
            killed, status = True, "killed (timeout)"
    finally:
        path.write_text(original)
    return {
        "mutant": index,
        "file": file,
        "change": f"{old[:60]} -> {new[:60]}",
        "tests": tests,
        "status": status,
        "killed": killed,
        "seconds": round(time.perf_counter() - start, 1),
    }


def _run(chosen, modules: list[str], root: Path, timeout: float) -> list[dict]:
    """Run the unmutated ``modules`` in the copy at ``root`` (they must pass), then each chosen
    mutant."""
    check_imports(root)
    baseline = subprocess.run(
        [*PYTEST, *[f"tests/{t}" for t in modules]],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if baseline.returncode != 0:
        sys.exit(
            f"the unmutated code fails {', '.join(modules)}; fix that "
            f"first:\n{baseline.stdout[-2000:]}"
        )
    rows = []
    for i in chosen:
        row = run_mutant(i, *MUTANTS[i], timeout=timeout, root=root)
        rows.append(row)
        print(f"mutant {i} ({row['file']}): {row['status']} in {row['seconds']} s", flush=True)
    return rows


def main():
    import argparse

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--only", help="comma-separated mutant indices")
    p.add_argument("--timeout", type=float, default=900)
    p.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "mutation_check.json"
    )
    args = p.parse_args()
    chosen = [int(i) for i in args.only.split(",")] if args.only else range(len(MUTANTS))
    modules = sorted({t for i in chosen for t in MUTANTS[i][3]})
    with tempfile.TemporaryDirectory(prefix="rlseg-mutants-") as folder:
        rows = _run(chosen, modules, tree_copy(Path(folder)), args.timeout)
    killed = sum(r["killed"] for r in rows)
    print_table(rows, ["mutant", "file", "status", "seconds"])
    print(f"killed {killed} of {len(rows)} ({100 * killed / max(len(rows), 1):.0f}%)")
    save(
        args.out,
        {"killed": killed, "mutants": len(rows), "rows": rows},
        " ".join(["python"] + sys.argv),
    )


if __name__ == "__main__":
    main()
