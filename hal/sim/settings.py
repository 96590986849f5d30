"""Settings of the simulated world ([sim] in config.toml). Placeholder: stream C replaces the content.

Rules: same metadata convention as hal/settings.py; the generic loader in avisd/config.py enforces it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimSettings:
    """The simulated world (hal/sim). No keys yet."""
