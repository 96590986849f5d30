"""The IAMNC (Inchworm-inspired Adaptive Multimodal Neural Control): MoSe, LoCo and TraCo, pure numpy.

Rules:
- No asyncio, no clock, no logging, no I/O beyond loading the shipped weight files in `load_params`.
- `step(params, state, obs) -> (state, command, trace)` never mutates its inputs; same inputs, same outputs.
- `controller` never imports `avisd` or `hal`.
"""

from controller.api import Command, Obs, Trace

__all__ = ["Command", "Obs", "Trace"]
