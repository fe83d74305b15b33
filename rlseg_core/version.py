"""The package version (one place, read by the package, model manifests and reports)."""

__version__ = "0.1.0"
