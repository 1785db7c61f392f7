"""Benchmarks run by hand from the repository root: ``python -m benchmarks.<name> --help``.

Each writes its own section of docs/benchmarks.md through :func:`benchmarks.report.write_section`.
"""
