"""Hypothesis profiles of the reliability suite (limits keep the whole suite under ~2 minutes).

``reliability`` (default): derandomized, so every run tries the same examples; ``max_examples``
is set per test (30-60). ``reliability-thorough``: 10x the examples, random seeds. Choose with
``METRIC_PLANNER_FUZZ=thorough``; reproduce a reported failure with its ``@reproduce_failure`` blob.
"""
from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile('reliability', deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                                 HealthCheck.data_too_large, HealthCheck.filter_too_much])
settings.register_profile('reliability-thorough', parent=settings.get_profile('reliability'), derandomize=False)
THOROUGH = os.environ.get('METRIC_PLANNER_FUZZ') == 'thorough'
PROFILE = settings.get_profile('reliability-thorough' if THOROUGH else 'reliability')


def fuzz(max_examples: int) -> settings:
    """Settings for one property: ``max_examples`` (x10 in the thorough profile)."""
    return settings(PROFILE, max_examples=max_examples * (10 if THOROUGH else 1))
