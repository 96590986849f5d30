"""avisd: the AVIS-II control daemon (loop, supervisor, control socket, CLI, wiring).

Rules: `avisd` orchestrates and never imports a device library; it imports `hal` and `controller`,
never the other way round.
"""

__version__ = "0.1.0"
