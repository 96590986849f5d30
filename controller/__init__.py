"""The IAMNC (Inchworm-inspired Adaptive Multimodal Neural Control): MoSe, LoCo and TraCo, pure numpy.

Rules:
- No asyncio, no clock, no logging, no I/O beyond loading the shipped weight files in `load_params`.
- `step(params, state, obs) -> (state, command, trace)` never mutates its inputs; same inputs, same outputs.
- `controller` never imports `avisd` or `hal`.
"""

from controller.api import Command, Obs, Trace
from controller.core import State, initial_state, step
from controller.params import Params, WeightsError, load_params
from controller.settings import ControllerSettings

__all__ = [
    "Command",
    "ControllerSettings",
    "Obs",
    "Params",
    "State",
    "Trace",
    "WeightsError",
    "initial_state",
    "load_params",
    "step",
]
