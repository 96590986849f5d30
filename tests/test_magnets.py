"""GpioMagnets on gpiozero's MockFactory: the pin state history for every path. Only set() switches a
magnet off; open claims ON; close, garbage collection and interpreter exit (normal, sys.exit, uncaught
exception, SIGTERM -> sys.exit) leave both outputs driven ON."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import textwrap
import types
from collections.abc import Iterator

import pytest
from gpiozero import Device
from gpiozero.pins.mock import MockFactory

from hal.errors import DeviceMissing
from hal.magnets import GpioMagnets
from hal.settings import MagnetSettings

FRONT, HIND = 17, 27


@pytest.fixture
def factory() -> Iterator[MockFactory]:
    f = MockFactory(revision="c03111")  # a Pi 4B
    yield f
    f.reset()


def history(factory: MockFactory, pin: int) -> list[bool]:
    return [bool(s.state) for s in factory.pin(pin).states]


@pytest.fixture
def magnets(factory: MockFactory) -> Iterator[GpioMagnets]:
    m = GpioMagnets(MagnetSettings(pin_factory="mock"), pin_factory=factory)
    m.open()
    yield m
    m.release_pins()


def test_open_claims_both_outputs_on(magnets, factory):
    assert magnets.state().on == (True, True)
    assert history(factory, FRONT) == [False, True]  # the mock's idle input level, then driven ON
    assert history(factory, HIND) == [False, True]
    assert factory.pin(FRONT).function == "output"


def test_open_active_low_never_drives_the_off_level(factory):
    m = GpioMagnets(MagnetSettings(active_high=False, pin_factory="mock"), pin_factory=factory)
    m.open()
    assert history(factory, FRONT) == [False]  # ON = LOW: claimed low, never high
    assert m.state().on == (True, True)
    m.release_pins()


def test_set_releases_only_the_requested_foot(magnets, factory):
    magnets.set((True, False))
    assert history(factory, FRONT) == [False, True]
    assert history(factory, HIND) == [False, True, False]
    assert magnets.state().on == (True, False)


def test_set_reengages_a_released_foot(magnets, factory):
    magnets.set((True, False))
    magnets.set((True, True))
    assert history(factory, HIND) == [False, True, False, True]


def test_set_to_the_current_state_does_not_touch_the_pins(magnets, factory):
    magnets.set((True, True))
    assert history(factory, FRONT) == [False, True]


def test_close_leaves_both_outputs_on(magnets, factory):
    magnets.close()
    assert history(factory, FRONT) == [False, True] and history(factory, HIND) == [False, True]
    assert factory.pin(FRONT).function == "output" and factory.pin(HIND).function == "output"


def test_close_then_garbage_collection_leaves_both_outputs_on(factory):
    m = GpioMagnets(MagnetSettings(pin_factory="mock"), pin_factory=factory)
    m.open()
    m.close()
    del m
    gc.collect()
    assert history(factory, FRONT) == [False, True]
    assert factory.pin(FRONT).function == "output"


def test_a_device_deleted_without_close_keeps_its_pin_on(factory):
    m = GpioMagnets(MagnetSettings(pin_factory="mock"), pin_factory=factory)
    m.open()
    devices = m._devices
    del m, devices
    gc.collect()  # gpiozero's Device.__del__ calls close()
    assert history(factory, HIND) == [False, True]
    assert factory.pin(HIND).function == "output"


def test_reopen_in_the_same_process_adopts_the_held_pins(magnets, factory):
    magnets.close()
    assert magnets.open().on == (True, True)
    assert history(factory, FRONT) == [False, True]


def test_gpiozero_atexit_hook_leaves_the_outputs_on(magnets, factory):
    import gpiozero.devices

    gpiozero.devices._shutdown()  # what atexit runs at interpreter exit
    assert history(factory, FRONT) == [False, True] and history(factory, HIND) == [False, True]
    assert factory.pin(FRONT).function == "output"
    magnets.set((False, True))  # the devices are still usable: nothing closed them
    assert history(factory, FRONT) == [False, True, False]


def test_open_refuses_gpiozeros_global_default_factory(factory, monkeypatch):
    monkeypatch.setattr(Device, "pin_factory", factory)
    m = GpioMagnets(MagnetSettings(pin_factory="mock"), pin_factory=factory)
    with pytest.raises(ValueError, match="dedicated pin factory"):
        m.open()


def test_open_builds_its_own_factory_from_the_settings():
    m = GpioMagnets(MagnetSettings(pin_factory="mock"))
    m.open()
    assert m._factory is not None and m._factory is not Device.pin_factory
    m.release_pins()


def test_a_pin_in_use_is_device_missing(factory):
    other = factory.pin(FRONT)
    other.function = "output"
    from gpiozero import DigitalOutputDevice

    holder = DigitalOutputDevice(FRONT, pin_factory=factory)
    m = GpioMagnets(MagnetSettings(pin_factory="mock"), pin_factory=factory)
    with pytest.raises(DeviceMissing, match="cannot claim"):
        m.open()
    holder.close()


def test_methods_before_open_raise_device_missing(factory):
    with pytest.raises(DeviceMissing):
        GpioMagnets(MagnetSettings(), pin_factory=factory).state()


# ---- interpreter exit, in a child process -------------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import atexit, json, signal, sys
    # Registered BEFORE gpiozero is imported, so it runs AFTER gpiozero's own atexit hook (LIFO).
    def report():
        print(json.dumps({
            "front": [bool(s.state) for s in factory.pin(17).states],
            "hind": [bool(s.state) for s in factory.pin(27).states],
            "function": [factory.pin(17).function, factory.pin(27).function],
        }))
        sys.stdout.flush()
    atexit.register(report)
    from gpiozero.pins.mock import MockFactory
    from hal.magnets import GpioMagnets
    from hal.settings import MagnetSettings
    factory = MockFactory(revision="c03111")
    magnets = GpioMagnets(MagnetSettings(pin_factory="mock"), pin_factory=factory)
    magnets.open()
    how = sys.argv[1]
    if how == "exit":
        sys.exit(3)
    if how == "raise":
        raise RuntimeError("boom")
    if how == "sigterm":
        signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))
        signal.raise_signal(signal.SIGTERM)
    if how == "close":
        magnets.close()
    """
)


@pytest.mark.parametrize("how", ["normal", "exit", "raise", "sigterm", "close"])
def test_interpreter_exit_leaves_both_outputs_on(how):
    out = subprocess.run([sys.executable, "-c", CHILD, how], capture_output=True, text=True, timeout=60)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report == {"front": [False, True], "hind": [False, True], "function": ["output", "output"]}


# ---- lgpio: the claim at the ON level in one step ----------------------------------------------------


class FakeLgpio(types.ModuleType):
    """Records the lgpio calls gpiozero's LGPIO pins make (no hardware)."""

    SET_PULL_NONE, SET_PULL_UP, SET_PULL_DOWN = 0x80, 0x20, 0x40
    SET_BIAS_DISABLE, SET_BIAS_PULL_UP, SET_BIAS_PULL_DOWN = 0x80, 0x20, 0x40
    BOTH_EDGES, RISING_EDGE, FALLING_EDGE = 3, 1, 2

    class error(Exception):  # lgpio spells it this way
        pass

    def __init__(self) -> None:
        super().__init__("lgpio")
        self.calls: list[tuple] = []
        self.level: dict[int, int] = {}
        self.mode: dict[int, int] = {}

    def gpiochip_open(self, chip):
        self.calls.append(("open", chip))
        return 7

    def gpiochip_close(self, handle):
        self.calls.append(("close", handle))

    def gpio_claim_input(self, handle, gpio, flags=0):
        self.calls.append(("claim_input", gpio))
        self.mode[gpio] = 0

    def gpio_claim_output(self, handle, gpio, level=0, flags=0):
        self.calls.append(("claim_output", gpio, level))
        self.mode[gpio], self.level[gpio] = 2, level

    def gpio_write(self, handle, gpio, level):
        self.calls.append(("write", gpio, int(level)))
        self.level[gpio] = int(level)

    def gpio_read(self, handle, gpio):
        return self.level.get(gpio, 0)

    def gpio_get_mode(self, handle, gpio):
        return self.mode.get(gpio, 0)

    def gpio_free(self, handle, gpio):
        self.calls.append(("free", gpio))


@pytest.fixture
def fake_lgpio(monkeypatch) -> FakeLgpio:
    fake = FakeLgpio()
    monkeypatch.setitem(sys.modules, "lgpio", fake)
    monkeypatch.delitem(sys.modules, "gpiozero.pins.lgpio", raising=False)
    import gpiozero.pins.local

    monkeypatch.setattr(gpiozero.pins.local, "get_pi_revision", lambda: 0xC03111)
    yield fake
    sys.modules.pop("gpiozero.pins.lgpio", None)


def test_lgpio_claims_the_magnet_pin_once_at_the_on_level(fake_lgpio):
    from hal.magnets import make_pin_factory

    m = GpioMagnets(MagnetSettings(pin_factory="lgpio"), pin_factory=make_pin_factory("lgpio"))
    m.open()
    front = [c for c in fake_lgpio.calls if len(c) > 1 and c[1] == FRONT]
    assert front == [("claim_output", FRONT, 1)]  # no input claim, no claim at LOW, no LOW write


def test_lgpio_close_and_exit_hook_make_no_calls(fake_lgpio):
    import gpiozero.devices

    from hal.magnets import make_pin_factory

    m = GpioMagnets(MagnetSettings(pin_factory="lgpio"), pin_factory=make_pin_factory("lgpio"))
    m.open()
    n = len(fake_lgpio.calls)
    m.close()
    gpiozero.devices._shutdown()
    assert fake_lgpio.calls[n:] == []
