"""Speed, memory and reproducibility benchmarks; each prints a table and writes one result
file in ``benchmarks/results/``. Run from the project root as ``python -m benchmarks.NAME``."""
