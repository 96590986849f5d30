"""sd_notify against a real AF_UNIX datagram socket (filesystem path and abstract namespace)."""

from __future__ import annotations

import os
import select
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from avisd import sdnotify
from avisd.sdnotify import Notifier


class FakeSystemd:
    """A datagram server standing in for systemd's notify socket."""

    def __init__(self, sock: socket.socket, env_value: str) -> None:
        self.sock = sock
        self.env_value = env_value

    def receive(self) -> str:
        return self.sock.recv(4096).decode()

    def pending(self) -> bool:
        readable, _, _ = select.select([self.sock], [], [], 0)
        return bool(readable)


@pytest.fixture
def path_systemd(tmp_path: Path) -> Iterator[FakeSystemd]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = tmp_path / "notify"
    sock.bind(str(path))
    sock.settimeout(2.0)
    yield FakeSystemd(sock, str(path))
    sock.close()


@pytest.fixture
def abstract_systemd() -> Iterator[FakeSystemd]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    name = f"avisd-test-{uuid.uuid4().hex}"
    sock.bind(b"\0" + name.encode())
    sock.settimeout(2.0)
    yield FakeSystemd(sock, "@" + name)
    sock.close()


def test_ready_datagram_carries_ready_and_status_at_a_filesystem_path(path_systemd: FakeSystemd) -> None:
    with Notifier({"NOTIFY_SOCKET": path_systemd.env_value}) as notifier:
        assert notifier.ready("HOLD: robot held") is True
    assert path_systemd.receive() == "READY=1\nSTATUS=HOLD: robot held"


def test_abstract_namespace_socket_receives_the_datagram(abstract_systemd: FakeSystemd) -> None:
    with Notifier({"NOTIFY_SOCKET": abstract_systemd.env_value}) as notifier:
        assert notifier.status("RUN") is True
    assert abstract_systemd.receive() == "STATUS=RUN"


def test_stopping_sends_stopping_1(path_systemd: FakeSystemd) -> None:
    with Notifier({"NOTIFY_SOCKET": path_systemd.env_value}) as notifier:
        notifier.stopping()
    assert path_systemd.receive() == "STOPPING=1"


def test_status_with_newlines_is_sent_as_one_line(path_systemd: FakeSystemd) -> None:
    with Notifier({"NOTIFY_SOCKET": path_systemd.env_value}) as notifier:
        notifier.status("FAULT\nservo M2 overload")
    assert path_systemd.receive() == "STATUS=FAULT servo M2 overload"


def test_extend_timeout_sends_microseconds(path_systemd: FakeSystemd) -> None:
    with Notifier({"NOTIFY_SOCKET": path_systemd.env_value}) as notifier:
        notifier.extend_timeout(2.5)
    assert path_systemd.receive() == "EXTEND_TIMEOUT_USEC=2500000"


def test_without_notify_socket_nothing_is_sent_and_false_is_returned() -> None:
    notifier = Notifier({})
    assert notifier.enabled is False
    assert notifier.ready("x") is False
    assert notifier.notify(STATUS="x") is False
    assert notifier.sent == 0


def test_watchdog_is_not_sent_without_watchdog_usec(path_systemd: FakeSystemd) -> None:
    with Notifier({"NOTIFY_SOCKET": path_systemd.env_value}) as notifier:
        assert notifier.watchdog_enabled() is None
        assert notifier.watchdog() is False
    assert path_systemd.pending() is False


def test_watchdog_is_sent_when_watchdog_usec_is_set(path_systemd: FakeSystemd) -> None:
    env = {"NOTIFY_SOCKET": path_systemd.env_value, "WATCHDOG_USEC": "2000000"}
    with Notifier(env) as notifier:
        assert notifier.watchdog_enabled() == 2.0
        assert notifier.watchdog() is True
    assert path_systemd.receive() == "WATCHDOG=1"


def test_watchdog_for_another_pid_is_ignored(path_systemd: FakeSystemd) -> None:
    env = {
        "NOTIFY_SOCKET": path_systemd.env_value,
        "WATCHDOG_USEC": "2000000",
        "WATCHDOG_PID": str(os.getpid() + 1),
    }
    with Notifier(env) as notifier:
        assert notifier.watchdog_enabled() is None
        assert notifier.watchdog() is False


def test_watchdog_for_our_pid_is_enabled() -> None:
    env = {"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid())}
    assert Notifier(env).watchdog_enabled() == 0.5


def test_send_to_a_vanished_socket_returns_false_without_raising(tmp_path: Path) -> None:
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    assert notifier.status("x") is False
    assert notifier.failed == 1
    assert notifier.last_error is not None


def test_bad_key_is_rejected() -> None:
    with pytest.raises(ValueError, match="upper-case"):
        sdnotify.format_payload({"ready": 1})


def test_module_notify_uses_the_environment(
    path_systemd: FakeSystemd, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NOTIFY_SOCKET", path_systemd.env_value)
    assert sdnotify.notify(READY=1, STATUS="held") is True
    assert path_systemd.receive() == "READY=1\nSTATUS=held"


def test_module_watchdog_enabled_reads_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("WATCHDOG_USEC", raising=False)
    assert sdnotify.watchdog_enabled() is None
    monkeypatch.setenv("WATCHDOG_USEC", "3000000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    assert sdnotify.watchdog_enabled() == 3.0


def test_module_helpers_return_false_without_notify_socket(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    assert sdnotify.ready("x") is False
    assert sdnotify.status("x") is False
    assert sdnotify.stopping() is False
    assert sdnotify.watchdog() is False
