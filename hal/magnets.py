"""GpioMagnets: hal.ports.Magnets over gpiozero, one DigitalOutputDevice per foot, explicit pin factory.

Rules (hardware.md section 4):
- Only `set()` switches a magnet off, and the daemon calls it only for an explicit, interlock-checked
  release. Start-up claims both outputs ON; stop, e-stop, FAULT, SIGTERM, `close()`, garbage collection
  and interpreter exit leave them as they are.
- Claiming ON: gpiozero's default `output_with_state` claims the line as an output at LOW and then drives
  it high (a LOW blip on lgpio, hardware.md 4.3). For lgpio we use a pin class that claims the line once,
  already at the ON level (`lgpio.gpio_claim_output(handle, pin, level)`), and that skips LGPIOPin's
  initial claim as an input. Other factories get `initial_value=True` (RPi.GPIO's setup takes an
  initial level; the mock has no blip to speak of).
- Interpreter exit: gpiozero's atexit hook (`devices._shutdown`) closes every device reserved on the
  *default* factory `Device.pin_factory`, and `Device.__del__` closes a collected device. We neutralise
  both without touching gpiozero's private globals: (1) our devices are built on an explicit factory
  object that is never `Device.pin_factory`, so the hook never sees them; (2) our device subclass makes
  `close()` a no-op once constructed, so nothing (hook, __del__, context manager) can turn the pin into
  a floating input. Only `release_pins()` (tests, tooling) really closes them. `close()` parks the
  devices so they are never garbage-collected while the process lives.
- What software cannot do: when the process dies (SIGKILL, OOM, segfault, systemd watchdog abort) the
  kernel releases the lines. The wiring must make a floating/input pin mean "held" (README: external
  gate pull-up; `gpio=17,27=op,dh` in config.txt for the boot window).
"""

from __future__ import annotations

from typing import Any

import structlog
from gpiozero import Device, DigitalOutputDevice
from gpiozero.pins import Factory

from hal.errors import DeviceMissing
from hal.ports import FEET, MagnetState
from hal.settings import MagnetSettings

log = structlog.get_logger(__name__)


class HeldOutputDevice(DigitalOutputDevice):
    """A DigitalOutputDevice whose close() does nothing once constructed (see the module rules)."""

    _hold_on_close = False  # class default: a constructor that fails half way may still clean up

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._hold_on_close = True

    def close(self) -> None:
        if self._hold_on_close:
            return
        super().close()

    def really_close(self) -> None:
        """Give the pin back to gpiozero (it becomes an input): only for release_pins()."""
        self._hold_on_close = False
        super().close()


def make_pin_factory(name: str) -> Factory:
    """A fresh pin factory object for `MagnetSettings.pin_factory` (never the global default)."""
    if name == "lgpio":
        return _holding_lgpio_factory()
    if name == "rpigpio":
        from gpiozero.pins.rpigpio import RPiGPIOFactory

        return RPiGPIOFactory()
    if name == "native":
        from gpiozero.pins.native import NativeFactory

        return NativeFactory()
    if name == "mock":
        from gpiozero.pins.mock import MockFactory

        return MockFactory()
    raise ValueError(f"magnets.pin_factory: unknown factory {name!r}")


def _holding_lgpio_factory(chip: int | None = None) -> Factory:
    import lgpio  # imported here: only the Pi has it (extra "pi")
    from gpiozero.pins.lgpio import LGPIOFactory, LGPIOPin
    from gpiozero.pins.local import LocalPiPin

    class HoldingLGPIOPin(LGPIOPin):
        """LGPIOPin that claims an output once, at the requested level, and never as an input first."""

        def __init__(self, factory: Any, info: Any) -> None:
            LocalPiPin.__init__(self, factory, info)  # skip LGPIOPin's gpio_claim_input(PULL_NONE)
            self._pwm = None
            self._bounce = None
            self._callback = None
            self._edges = lgpio.BOTH_EDGES

        def output_with_state(self, state: bool) -> None:
            lgpio.gpio_claim_output(self.factory._handle, self._number, int(bool(state)))

    class HoldingLGPIOFactory(LGPIOFactory):
        def __init__(self, chip: int | None = None) -> None:
            super().__init__(chip)
            self.pin_class = HoldingLGPIOPin

    return HoldingLGPIOFactory(chip)


class GpioMagnets:
    """The two electromagnet driver outputs (front, hind)."""

    def __init__(self, settings: MagnetSettings, *, pin_factory: Factory | None = None) -> None:
        self._settings = settings
        self._factory = pin_factory
        self._devices: tuple[HeldOutputDevice, HeldOutputDevice] | None = None
        self._parked: tuple[HeldOutputDevice, HeldOutputDevice] | None = None

    def open(self) -> MagnetState:
        if self._devices is not None:
            return self.state()
        if self._parked is not None:  # reopened in the same process: the pins are still ours and held
            self._devices, self._parked = self._parked, None
            return self.state()
        if self._factory is None:
            try:
                self._factory = make_pin_factory(self._settings.pin_factory)
            except Exception as exc:  # gpiozero raises many types (BadPinFactory, ImportError, OSError...)
                raise DeviceMissing(
                    f"magnets.pin_factory: {self._settings.pin_factory} unavailable: {exc}"
                ) from exc
        if self._factory is Device.pin_factory:
            raise ValueError(
                "magnets: pass a dedicated pin factory, not gpiozero's global Device.pin_factory"
            )
        pins = (self._settings.front_pin, self._settings.hind_pin)
        devices = []
        try:
            for pin in pins:
                devices.append(
                    HeldOutputDevice(
                        pin,
                        active_high=self._settings.active_high,
                        initial_value=True,
                        pin_factory=self._factory,
                    )
                )
        except Exception as exc:  # GPIOPinInUse, PinInvalidPin, permission errors from the factory
            for dev in devices:
                dev.close()  # still ON: close() holds; the pin stays claimed and driven
            raise DeviceMissing(f"magnets: cannot claim GPIO {pins}: {exc}") from exc
        self._devices = (devices[0], devices[1])
        log.info(
            "magnets_open",
            front_pin=pins[0],
            hind_pin=pins[1],
            active_high=self._settings.active_high,
            factory=type(self._factory).__name__,
        )
        return self.state()

    def set(self, on: tuple[bool, bool]) -> None:
        devices = self._require_open()
        for foot, dev, want in zip(FEET, devices, on, strict=True):
            if bool(dev.value) != bool(want):
                dev.value = bool(want)
                log.info("magnet_set", foot=foot, on=bool(want))

    def state(self) -> MagnetState:
        devices = self._require_open()
        return MagnetState(on=(bool(devices[0].value), bool(devices[1].value)))

    def close(self) -> None:
        # Park, never close: the outputs keep their level and the pins stay claimed until the process ends.
        if self._devices is not None:
            self._parked, self._devices = self._devices, None

    def release_pins(self) -> None:
        """Really hand the pins back to gpiozero (they become inputs). Tests and bench tooling only."""
        for devices in (self._devices, self._parked):
            for dev in devices or ():
                dev.really_close()
        self._devices = self._parked = None

    def _require_open(self) -> tuple[HeldOutputDevice, HeldOutputDevice]:
        if self._devices is None:
            raise DeviceMissing("magnets are not open")
        return self._devices
