"""The package version (one place, read by the package, model manifests and reports) and the
machine it runs on."""

__version__ = "0.1.0"


def machine() -> str:
    """The processor this runs on, as reports name it: its model (from ``/proc/cpuinfo`` where
    there is one), architecture and the cores this process may use."""
    import os
    import platform
    from pathlib import Path

    model = platform.processor() or ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        named = [ln for ln in cpuinfo.read_text().splitlines() if ln.startswith("model name")]
        model = named[0].split(":", 1)[1].strip() if named else model
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{model or 'unknown processor'} ({platform.machine()}, {cores} cores)"
