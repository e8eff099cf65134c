"""Hypothesis settings shared by the property tests (tests/test_properties_*.py).

By default (CI) every property runs a modest, derandomized set of examples: the same inputs on
every run and machine, so a red run reproduces.  ``LJW_PROPERTIES=explore`` draws fresh random
examples, ten times as many (and keeps hypothesis's example database), to hunt for new
counterexamples; each one found is then kept as an explicit test beside its property.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

EXPLORE = os.environ.get("LJW_PROPERTIES") == "explore"


def examples(n: int) -> settings:
    """Settings of a property checked on ``n`` examples (``10 n`` when exploring)."""
    return settings(max_examples=10 * n if EXPLORE else n, deadline=None, derandomize=not EXPLORE,
                    database=settings.default.database if EXPLORE else None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
