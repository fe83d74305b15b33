"""The benchmarks' and studies' result files: few, one per script, each made by a script that
exists (its ``command`` names it)."""

import json
import re
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = (ROOT / "benchmarks" / "results", ROOT / "benchmarks" / "studies" / "results")
COMMAND = re.compile(r"python -m (benchmarks(?:\.studies)?\.[a-z_]+)\b")


def _results():
    files = (p for folder in FOLDERS for p in sorted(folder.iterdir()))
    return [p for p in files if not p.name.startswith(".")]


def test_the_results_folder_holds_at_most_25_files():
    assert len(list(FOLDERS[0].iterdir())) <= 25


def test_every_result_file_names_an_existing_script_and_each_script_writes_one():
    scripts = []
    for path in _results():
        assert path.suffix == ".json", f"{path.name}: results are JSON files"
        command = json.loads(path.read_text())["command"]
        found = COMMAND.search(command)
        assert found, f"{path.name}: its command {command!r} names no benchmark module"
        script = ROOT / (found.group(1).replace(".", "/") + ".py")
        assert script.is_file(), f"{path.name}: {script} does not exist"
        scripts.append(found.group(1))
    repeated = [s for s, n in Counter(scripts).items() if n > 1]
    assert not repeated, f"scripts with more than one result file: {repeated}"
