"""Settings of the IAMNC controller ([controller] in config.toml). Placeholder: stream D replaces the content.

Rules: same metadata convention as hal/settings.py; the generic loader in avisd/config.py enforces it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ControllerSettings:
    """The IAMNC controller. No keys yet."""
