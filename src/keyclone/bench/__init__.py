"""Every measurement behind ``keyclone bench ...``: benchmarks, evaluation protocols on
recorded people, and the reference baselines used only for figures.

This package may import any stage; no stage imports it (``tests/test_architecture.py``
holds that). Figures it produces go in ``docs/benchmarks.md`` with their command.
"""
