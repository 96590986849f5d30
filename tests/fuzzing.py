"""The fuzzers' hypothesis settings: short and seeded in CI, long and random with AVISD_FUZZ=long.

Rules: every fuzz test module takes its settings from `fuzz_profile` so the CI/long switch and the
AVISD_FUZZ_EXAMPLES override behave the same everywhere.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from hypothesis import HealthCheck, settings


def fuzz_profile(
    name: str, *, ci_examples: int, long_examples: int, health_checks: Sequence[HealthCheck] = ()
) -> settings:
    """Register `name`-ci and `name`-long and return the one AVISD_FUZZ selects."""
    suppress = [HealthCheck.too_slow, *health_checks]
    settings.register_profile(
        f"{name}-ci",
        max_examples=ci_examples,
        derandomize=True,
        deadline=None,
        suppress_health_check=suppress,
    )
    settings.register_profile(
        f"{name}-long",
        max_examples=int(os.environ.get("AVISD_FUZZ_EXAMPLES", str(long_examples))),
        derandomize=False,
        deadline=None,
        suppress_health_check=suppress,
    )
    return settings.get_profile(f"{name}-long" if os.environ.get("AVISD_FUZZ") == "long" else f"{name}-ci")
