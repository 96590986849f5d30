"""The service's garbage-collector freeze: what open() loaded is out of the collector's generations."""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator

import pytest

from avisd.daemon import Daemon
from tests.conftest import run
from tests.fakes import FakeController, FakeHal

MakeDaemon = Callable[..., tuple[Daemon, FakeHal, FakeController]]


@pytest.fixture
def unfrozen() -> Iterator[None]:
    gc.unfreeze()
    yield
    gc.unfreeze()  # give the objects back to the collector: the test process goes on


def test_open_with_freeze_gc_freezes_what_start_up_loaded(make_daemon: MakeDaemon, unfrozen: None) -> None:
    d, _, _ = make_daemon(freeze_gc=True)
    run(d.open())
    # Nearly everything the process holds is frozen; the generations keep only what came after.
    assert gc.get_freeze_count() > max(1000, len(gc.get_objects()))


def test_open_leaves_the_collector_alone_by_default(make_daemon: MakeDaemon, unfrozen: None) -> None:
    d, _, _ = make_daemon()
    run(d.open())
    assert gc.get_freeze_count() == 0
