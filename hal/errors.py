"""The HAL's exception tree; every driver translates its library's failures into these at the boundary.

    HalError                      anything the HAL reports
    ├── DeviceMissing             a device is absent or cannot be opened (port, servo id, pin)
    ├── ConfigMismatch            the device answers but its settings differ from the config (EEPROM, model)
    ├── CommError                 a transient communication failure (timeout, CRC, short frame): counted
    │   └── DeadlineExceeded      a blocking call did not finish within its per-tick deadline
    ├── DeviceFault               a latched device fault (servo hardware error, sensor board fault)
    └── SafetyRefused             the HAL refused an unsafe action (e.g. releasing the last foot)

Rules: CommError is transient and budgeted by the caller; DeviceFault and DeviceMissing latch FAULT.
Communication errors are not motor errors: a bad CRC is a CommError, an overload is a DeviceFault.
"""

from __future__ import annotations


class HalError(Exception):
    """Base of every error the HAL raises."""


class DeviceMissing(HalError):
    """A device is absent or cannot be opened."""


class ConfigMismatch(HalError):
    """A device answers, but its settings differ from what the config expects."""


class CommError(HalError):
    """A transient communication failure; the caller counts it against a budget."""


class DeadlineExceeded(CommError):
    """A blocking device call did not finish within its deadline."""


class DeviceFault(HalError):
    """A latched device fault with a human-readable reason."""


class SafetyRefused(HalError):
    """The HAL refused an action that would leave the robot unsafe."""
