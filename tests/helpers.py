"""Helpers shared by the test modules: copies of the bundled sample, plugin installs."""

import os
from pathlib import Path


def copy_sample(sample_path, tmp_path, frames=("0003", "0060"), rename=None):
    """A NYUv2 folder under ``tmp_path`` holding ``frames`` of the sample (ids mapped by ``rename``)."""
    rename = rename or {}
    dst = tmp_path / "nyu"
    for sub in ("rgb", "depth", "label40"):
        (dst / sub).mkdir(parents=True)
    for name in ("intrinsics.json", "classes40.txt"):
        (dst / name).write_bytes((sample_path / name).read_bytes())
    lines = ["index,split,scene"]
    for fid in frames:
        new = rename.get(fid, fid)
        for sub, ext in (("rgb", "jpg"), ("depth", "png"), ("label40", "png")):
            (dst / sub / f"{new}.{ext}").write_bytes((sample_path / sub / f"{fid}.{ext}").read_bytes())
        lines.append(f"{int(new)},train,")
    (dst / "frames.csv").write_text("\n".join(lines) + "\n")
    return dst


def install_plugin(folder: Path, module: str, source: str, distribution: str, version: str) -> dict:
    """Install a plugin module as a distribution with an ``rlseg`` entry point under ``folder``;
    returns the environment that makes a subprocess see it."""
    (folder / f"{module}.py").write_text(source)
    info = folder / f"{distribution.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {distribution}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(f"[rlseg]\n{module.removeprefix('rlseg_')} = {module}\n")
    return {**os.environ, "PYTHONPATH": str(folder)}
