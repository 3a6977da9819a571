"""Stage 1, the world: scenes (discs, start, goal, bounds), exact disc geometry, the exact shortest path.

Imports nothing of the package above it (metric, plan, research); numpy, scipy and PyYAML only.
"""
