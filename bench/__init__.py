"""Benchmarks of the learned-metric planner against its peers (``python -m bench``, issue 5).

Writes docs/PERFORMANCE.md (tables, a plot in docs/figures/) and the raw figures as JSON.
"""
