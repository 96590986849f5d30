"""Shared fixtures: a default config, a virtual clock, the scripted fake HAL and a daemon built over them.

Rules: no real sleeps (the virtual clock advances only when the loop sleeps); every daemon a test builds is
closed by the fixture; async tests run their coroutine with `run()` (asyncio.run with a safety timeout).
"""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Callable, Coroutine, Iterator
from typing import TYPE_CHECKING, Any

import pytest
import structlog

from avisd.clock import VirtualClock
from avisd.config import Config
from tests.fakes import FakeController, FakeHal, make_fake_hal

if TYPE_CHECKING:
    from avisd.daemon import Daemon

SAFETY_TIMEOUT_S = 30.0


def run(coro: Coroutine[Any, Any, Any]) -> Any:
    """Run one test coroutine; the timeout only guards against a hung test, it is not a timed assert."""
    return asyncio.run(asyncio.wait_for(coro, SAFETY_TIMEOUT_S))


@pytest.fixture(autouse=True)
def _restore_structlog() -> Iterator[None]:
    """A test that runs a command (`avisd sim`, `avisd run`) configures structlog for the process; put
    the previous configuration back so later tests (capture_logs at info level) are not filtered."""
    saved = structlog.get_config()
    yield
    structlog.configure(**saved)


@pytest.fixture
def config() -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, hal=dataclasses.replace(cfg.hal, kind="sim"))


@pytest.fixture
def vclock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def fake(vclock: VirtualClock) -> FakeHal:
    return make_fake_hal(vclock.now)


@pytest.fixture
def make_daemon(
    config: Config, vclock: VirtualClock, fake: FakeHal
) -> Iterator[Callable[..., tuple[Daemon, FakeHal, FakeController]]]:
    """make_daemon(**kw) -> (daemon, fake hal, fake controller); the bus deadline is generous by default."""
    # Imported here, not at the top: a broken daemon module then fails its own tests, not the collection
    # of every test in the repository.
    from avisd.daemon import Daemon
    from avisd.sdnotify import Notifier

    built: list[Daemon] = []

    def make(**kw: Any) -> tuple[Daemon, FakeHal, FakeController]:
        ctl = kw.pop("controller", None) or FakeController()
        kw.setdefault("bus_deadline_s", 5.0)
        kw.setdefault("notifier", Notifier(environ={}))
        d = Daemon(kw.pop("config", config), fake.as_hal(), kw.pop("clock", vclock), controller=ctl, **kw)
        built.append(d)
        return d, fake, ctl

    yield make
    for d in built:
        if not d._closed:
            asyncio.run(d.close())
