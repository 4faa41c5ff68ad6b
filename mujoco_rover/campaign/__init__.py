"""Fault campaigns (issue 20): many runs over a grid of scenarios, faults, noise and seeds, each
scored by several detectors, summarised in ``metrics.json``, ``runs.csv`` and ``report.md``."""
