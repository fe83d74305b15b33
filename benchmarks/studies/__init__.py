"""Accuracy studies: the validation runs on the NYUv2 train frames behind the measured
choices (``docs/measured_choices.md``); each writes one result file in
``benchmarks/studies/results/``. Run as ``python -m benchmarks.studies.NAME``."""
