"""Systematic mutation run: cosmic-ray's mutation operators over the core modules, sampled.

cosmic-ray (``pip install -e ".[mutation]"``) lists every mutant its operators make of the
modules below (numbers replaced, operators swapped, conditions negated, ...); a seeded random
sample of them is run, each against the test modules of its group, in a temporary copy of the
tracked files per group (never the working tree; :func:`tree_copy`), the groups in
parallel. A mutant is *killed* when its tests fail, *timeout* (killed, counted apart) when they
run three times longer than the unmutated ones did (a mutant that loops), *incompetent* when
the mutated code cannot even be imported, and *equivalent* when it survives but behaves as the
original does: those are listed in ``benchmarks/mutation_equivalent.json`` with the reason, and left
out of the score; so are the mutants inside the annotations of a module that has ``from
__future__ import annotations`` (never evaluated), which are not run. Prints a table and
writes JSON; developer tooling, not part of CI.

Run: ``python -m benchmarks.mutation_systematic [--sample 100] [--seed 0]`` from the project
root; ``--rescore RESULT.json`` classifies an earlier run's survivors again after the
equivalent-mutant list was extended.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from benchmarks.common import command_line, print_table, save

ROOT = Path(__file__).resolve().parent.parent
EQUIVALENT = ROOT / "benchmarks" / "mutation_equivalent.json"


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


#: (modules mutated, tests run against each of their mutants, pytest's marker expression);
#: the groups run on two workers. The pipeline's own module is checked by the tests that train
#: models on the sample (``slow``); the others by the rest, which pin their values.
GROUPS = [
    (
        [
            "rlseg_core/metrics.py",
            "rlseg_core/combine/canvas.py",
            "rlseg_core/combine/lspi.py",
            "rlseg_core/combine/mdp.py",
            "rlseg_core/combine/play.py",
            "rlseg_core/combine/policy.py",
            "rlseg_core/combine/scenario.py",
        ],
        [
            "tests/test_metrics.py",
            "tests/combine/test_combination_values.py",
            "tests/test_pinned_behaviour.py",
            "tests/combine/test_combine_policies.py",
        ],
        "not slow",
    ),
    (
        [
            "rlseg_core/segmenter/trees.py",
            "rlseg_core/segmenter/examples.py",
            "rlseg_core/io/frame.py",
        ],
        [
            "tests/segmenter/test_segmenter_values.py",
            "tests/test_pinned_behaviour.py",
            "tests/cli/test_bad_input.py",
            "tests/cli/test_hostile_inputs.py",
            "tests/io/test_fuzz_files.py",
            "tests/io/test_camera.py",
            "tests/io/test_datasets.py",
            "tests/io/test_model_files.py",
            "tests/test_api.py",
        ],
        "not slow",
    ),
    (
        [
            "rlseg_core/pipeline/options.py",
            "rlseg_core/pipeline/run.py",
            "rlseg_core/pipeline/segmenter.py",
            "rlseg_core/pipeline/dataset.py",
        ],
        ["tests/test_api.py"],
        "",
    ),
]

#: cosmic-ray's command, installed beside this Python.
COSMIC_RAY = str(Path(sys.executable).parent / "cosmic-ray")
PYTEST = f"{sys.executable} -m pytest -x -q -n 0 -p no:cacheprovider"


def _command(tests: list[str], marker: str) -> list[str]:
    """The pytest command of a group."""
    return [*PYTEST.split(), *(["-m", marker] if marker else []), *tests]


def _config(root: Path, modules: list[str], command: list[str], timeout: float) -> Path:
    """cosmic-ray's configuration for one group, written into its copy."""
    listed = ", ".join(json.dumps(m) for m in modules)
    command = " ".join(f"'{c}'" if " " in c else c for c in command)
    path = root / "cosmic-ray.toml"
    path.write_text(
        "[cosmic-ray]\n"
        f"module-path = [{listed}]\n"
        f"timeout = {timeout}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(command)}\n"
        "[cosmic-ray.distributor]\n"
        'name = "local"\n'
    )
    return path


def _key(mutation) -> str:
    """A mutant's name: module, operator, occurrence."""
    module = Path(mutation.module_path).as_posix()
    return f"{module}:{mutation.operator_name.split('/')[-1]}:{mutation.occurrence}"


def _sample(db_path: Path, keep: set[str]) -> None:
    """Mark every mutant of the session outside ``keep`` as skipped."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(db_path), WorkDB.Mode.open) as db:
        skipped = [w.job_id for w in db.work_items if _key(w.mutations[0]) not in keep]
        db.set_multiple_results(skipped, WorkResult(worker_outcome=WorkerOutcome.SKIPPED))


def _annotation_spans(path: Path) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The ``(start, end)`` ``(line, column)`` spans of a module's annotations, where they are
    never evaluated (the module has ``from __future__ import annotations``); none elsewhere."""
    source = path.read_text()
    if "from __future__ import annotations" not in source:
        return []
    spans = []
    for node in ast.walk(ast.parse(source)):
        found = []
        if isinstance(node, ast.arg | ast.AnnAssign) and node.annotation is not None:
            found.append(node.annotation)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.returns:
            found.append(node.returns)
        spans += [((a.lineno, a.col_offset), (a.end_lineno, a.end_col_offset)) for a in found]
    return spans


def _in_annotation(mutation, root: Path, spans: dict) -> bool:
    """Whether a mutation lies inside an annotation that is never evaluated (PEP 563): such a
    mutant is equivalent by construction."""
    module = Path(mutation.module_path)
    if module not in spans:
        spans[module] = _annotation_spans(root / module)
    start = tuple(mutation.start_pos)
    return any(a <= start < b for a, b in spans[module])


def _all_mutants(root: Path, config: Path) -> tuple[list[str], list[str]]:
    """Every mutant cosmic-ray makes of a group's modules, by name, in a fixed order: those
    outside annotations, and those inside them."""
    from cosmic_ray.work_db import WorkDB, use_db

    db = root / "session.sqlite"
    subprocess.run([COSMIC_RAY, "init", str(config), str(db)], cwd=root, check=True)
    spans: dict = {}
    run, annotations = [], []
    with use_db(str(db), WorkDB.Mode.open) as session:
        for w in session.work_items:
            m = w.mutations[0]
            (annotations if _in_annotation(m, root, spans) else run).append(_key(m))
    return sorted(run), sorted(annotations)


def _results(db_path: Path) -> list[dict]:
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome

    rows = []
    with use_db(str(db_path), WorkDB.Mode.open) as db:
        for item, result in db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            m = item.mutations[0]
            changed = [
                line[1:].strip()
                for line in (result.diff or "").splitlines()
                if line.startswith("+") and not line.startswith("+++")
            ]
            rows.append(
                {
                    "mutant": _key(m),
                    "line": m.start_pos[0],
                    "outcome": (
                        "timeout"
                        if result.output == "timeout"
                        else (result.test_outcome or result.worker_outcome).value
                    ),
                    "mutated_line": changed[0] if changed else "",
                }
            )
    return sorted(rows, key=lambda r: r["mutant"])


def prepare(modules, tests, marker, folder: Path, timeout: float):
    """A copy of the tree for one group whose unmutated tests pass, with cosmic-ray's session
    listing every mutant of its modules; the copy's root, the names of the mutants to sample
    from and those of the mutants inside annotations. The group's timeout per mutant is at
    least ``timeout`` and three times what the unmutated tests took, so that a slow group's
    mutants are not stopped for being slow on a busy machine."""
    root = tree_copy(folder)
    check_imports(root)
    command = _command(tests, marker)
    start = time.perf_counter()
    baseline = subprocess.run(
        command, cwd=root, capture_output=True, text=True, timeout=3 * timeout
    )
    if baseline.returncode != 0:  # a missing test file would "kill" every mutant
        sys.exit(f"the unmutated copy fails its tests:\n{baseline.stdout[-2000:]}")
    timeout = max(timeout, 3 * (time.perf_counter() - start))
    return (root, *_all_mutants(root, _config(root, modules, command, timeout)))


def execute(root: Path, names: list[str], keep: set[str]) -> list[dict]:
    """Run the mutants ``keep`` of a prepared copy; their rows."""
    _sample(root / "session.sqlite", keep)
    subprocess.run(
        [COSMIC_RAY, "exec", str(root / "cosmic-ray.toml"), str(root / "session.sqlite")],
        cwd=root,
        check=True,
    )
    rows = _results(root / "session.sqlite")
    for r in rows:
        r["of"] = len(names)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--sample", type=int, default=100, help="mutants run, over all groups")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=300, help="seconds per mutant")
    p.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "mutation_systematic.json"
    )
    p.add_argument(
        "--rescore",
        type=Path,
        help="classify the rows of an earlier result file again by the current equivalent-mutant "
        "list (after reviewing its survivors) instead of running mutants",
    )
    args = p.parse_args()
    equivalent = json.loads(EQUIVALENT.read_text())
    if args.rescore:
        done = json.loads(args.rescore.read_text())
        report(
            done["rows"],
            equivalent,
            done["mutants"],
            done["in_annotations"],
            done["seed"],
            args.out,
            done.get("sampled_by", done["command"]),
        )
        return
    rng = np.random.default_rng(args.seed)
    # the groups run side by side: one native thread per test process, or the boosting's
    # OpenMP threads spin against each other and a mutant's tests outlast their timeout
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    with tempfile.TemporaryDirectory(prefix="rlseg-cosmic-") as folder:
        prepared = [
            prepare(m, t, marker, Path(folder) / f"group{g}", args.timeout)
            for g, (m, t, marker) in enumerate(GROUPS)
        ]
        # one uniform sample over every group's mutants
        every = [(g, name) for g, (_, names, _) in enumerate(prepared) for name in names]
        in_annotations = sum(len(a) for _, _, a in prepared)
        chosen = rng.choice(len(every), size=min(args.sample, len(every)), replace=False)
        keep = [{every[i][1] for i in chosen if every[i][0] == g} for g in range(len(GROUPS))]
        with ThreadPoolExecutor(2) as pool:
            jobs = [
                pool.submit(execute, root, names, kept)
                for (root, names, _), kept in zip(prepared, keep, strict=True)
            ]
            rows = [r for j in jobs for r in j.result()]
    report(rows, equivalent, len(every), in_annotations, args.seed, args.out)


def report(
    rows, equivalent, mutants: int, in_annotations: int, seed: int, out: Path, sampled_by=None
) -> None:
    """Classify the survivors by the equivalent-mutant list, print the table and the score,
    and write the result file (``sampled_by``: the command of the run, when rescoring one)."""
    for r in rows:
        if r["outcome"] == "equivalent":  # a rescored run: classified again
            r["outcome"] = "survived"
            r.pop("why_equivalent", None)
        reason = equivalent.get(r["mutant"])
        if r["outcome"] == "survived" and reason and reason["mutated_line"] == r["mutated_line"]:
            r["outcome"], r["why_equivalent"] = "equivalent", reason["why"]
    counts = {
        k: sum(r["outcome"] == k for r in rows)
        for k in ("killed", "timeout", "survived", "equivalent", "incompetent")
    }
    scored = counts["killed"] + counts["timeout"] + counts["survived"]
    score = (counts["killed"] + counts["timeout"]) / max(scored, 1)
    # a timeout on a busy machine need not be a kill: the score without them beside it
    strict = counts["killed"] / max(counts["killed"] + counts["survived"], 1)
    print_table(rows, ["mutant", "line", "outcome"])
    print(
        f"killed {counts['killed'] + counts['timeout']} of {scored} non-equivalent mutants "
        f"({100 * score:.0f}%; {counts['timeout']} of them by the timeout; without those "
        f"{100 * strict:.0f}%); "
        f"{counts['equivalent']} equivalent, {counts['incompetent']} incompetent; sampled from "
        f"{mutants} mutants ({in_annotations} more lie in annotations, never evaluated)"
    )
    save(
        out,
        {
            **counts,
            "score": round(score, 3),
            "score_without_timeouts": round(strict, 3),
            "sampled": len(rows),
            "mutants": mutants,
            "in_annotations": in_annotations,
            "seed": seed,
            "sampled_by": sampled_by or command_line(),
            "rows": rows,
        },
        command_line(),
    )


if __name__ == "__main__":
    main()
