"""The control socket server: protocol, abuse resistance, estop priority, peer credentials, socket file."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import grp
import json
import os
import shutil
import socket
import stat
import tempfile
from collections.abc import Awaitable, Callable, Coroutine, Iterator
from pathlib import Path
from typing import Any

import pytest
import structlog

from avisd.control import (
    INTERNAL_ERROR,
    INVALID_PARAMS,
    INVALID_REQUEST,
    METHOD_NOT_FOUND,
    PARSE_ERROR,
    REFUSED,
    ControlServer,
    ControlSocketError,
    PeerCred,
    RequestError,
)

WAIT_S = 5.0  # safety bound on every wait, so a broken server fails a test instead of hanging it


def run_async(fn: Callable[..., Coroutine[Any, Any, None]]) -> Callable[..., None]:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> None:
        asyncio.run(asyncio.wait_for(fn(*args, **kwargs), 20.0))

    return wrapper


class FakeHandler:
    """Scripted request handler: params {"behave": ...} selects refuse, crash, hang, gate, nondict, nan."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any], PeerCred]] = []
        self.gate = asyncio.Event()
        self.gate.set()
        self.called = asyncio.Event()

    async def __call__(self, method: str, params: dict[str, Any], peer: PeerCred) -> dict[str, Any]:
        self.calls.append((method, params, peer))
        self.called.set()
        behave = params.get("behave")
        if behave == "gate":
            await self.gate.wait()
        elif behave == "refuse":
            raise RequestError(REFUSED, "refused: not in HOLD")
        elif behave == "crash":
            raise RuntimeError("boom")
        elif behave == "hang":
            await asyncio.Event().wait()
        elif behave == "nondict":
            return [1, 2]  # type: ignore[return-value]
        elif behave == "nan":
            return {"p99_ms": float("nan")}
        elif behave == "big":
            return {"blob": "x" * 2_000_000}
        return {"method": method, "mode": "HOLD"}

    @property
    def methods(self) -> list[str]:
        return [m for m, _, _ in self.calls]

    async def wait_calls(self, n: int) -> None:
        async def _wait() -> None:
            while len(self.calls) < n:
                self.called.clear()
                await self.called.wait()

        await asyncio.wait_for(_wait(), WAIT_S)


class Client:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader = reader
        self.writer = writer

    @classmethod
    async def connect(cls, path: str) -> Client:
        reader, writer = await asyncio.open_unix_connection(path, limit=8 * 1024 * 1024)
        return cls(reader, writer)

    async def send_raw(self, data: bytes) -> None:
        self.writer.write(data)
        await self.writer.drain()

    async def send(self, message: Any) -> None:
        await self.send_raw(json.dumps(message).encode() + b"\n")

    async def recv(self) -> dict[str, Any]:
        line = await asyncio.wait_for(self.reader.readline(), WAIT_S)
        assert line, "server closed the connection"
        reply = json.loads(line)
        assert isinstance(reply, dict)
        return reply

    async def call(
        self, method: str, params: dict[str, Any] | None = None, req_id: Any = 1
    ) -> dict[str, Any]:
        await self.send({"id": req_id, "method": method, "params": params or {}})
        return await self.recv()

    async def closed_by_server(self) -> bool:
        """Read until EOF; True if the server closed the connection (a TimeoutError fails the test)."""
        while True:
            try:
                data = await asyncio.wait_for(self.reader.read(65536), WAIT_S)
            except ConnectionError:
                return True
            if not data:
                return True

    async def close(self) -> None:
        self.writer.close()
        with contextlib.suppress(ConnectionError, OSError):
            await self.writer.wait_closed()


@pytest.fixture
def sock_dir() -> Iterator[Path]:
    # pytest's tmp_path can exceed the 107-byte limit of a Unix socket path; use a short one.
    path = Path(tempfile.mkdtemp(prefix="avc", dir="/tmp"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def sock_path(sock_dir: Path) -> str:
    return str(sock_dir / "control.sock")


def make_server(
    path: str, handler: FakeHandler | None = None, **kwargs: Any
) -> tuple[ControlServer, FakeHandler]:
    handler = handler or FakeHandler()
    kwargs.setdefault("idle_timeout_s", WAIT_S)
    return ControlServer(path, handler, **kwargs), handler


async def served(server: ControlServer, body: Callable[[], Awaitable[None]]) -> None:
    await server.start()
    try:
        await body()
    finally:
        await server.close()


async def still_serves(path: str) -> None:
    """A well-behaved client gets its answer."""
    good = await Client.connect(path)
    reply = await good.call("status", req_id="good")
    assert reply == {"id": "good", "result": {"method": "status", "mode": "HOLD"}}
    await good.close()


# ---------------------------------------------------------------- protocol


@run_async
async def test_status_request_gets_a_result_with_its_id(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        assert await client.call("status", req_id=7) == {
            "id": 7,
            "result": {"method": "status", "mode": "HOLD"},
        }
        await client.close()

    await served(server, body)


@run_async
async def test_params_may_be_omitted_and_id_defaults_to_null(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.send({"method": "status"})
        assert (await client.recv())["id"] is None
        assert handler.calls[0][1] == {}
        await client.close()

    await served(server, body)


@run_async
async def test_handler_receives_the_peer_credentials(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.call("start")
        assert handler.calls[0][2] == PeerCred(os.getpid(), os.getuid(), os.getgid())
        await client.close()

    await served(server, body)


@run_async
async def test_every_command_is_logged_with_the_peer_credentials(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        with structlog.testing.capture_logs() as logs:
            await client.call("start")
        await client.close()
        events = [e for e in logs if e["event"] == "control.request"]
        assert len(events) == 1
        assert events[0]["method"] == "start"
        assert (events[0]["peer_pid"], events[0]["peer_uid"], events[0]["peer_gid"]) == (
            os.getpid(),
            os.getuid(),
            os.getgid(),
        )

    await served(server, body)


@run_async
async def test_refusal_from_the_handler_becomes_an_error_reply(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        reply = await client.call("start", {"behave": "refuse"}, req_id=3)
        assert reply == {"id": 3, "error": {"code": REFUSED, "message": "refused: not in HOLD"}}
        await client.close()

    await served(server, body)


@run_async
async def test_handler_crash_is_an_internal_error_and_the_server_keeps_serving(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        reply = await client.call("start", {"behave": "crash"})
        assert reply["error"]["code"] == INTERNAL_ERROR
        assert "boom" in reply["error"]["message"]
        await still_serves(sock_path)
        await client.close()

    await served(server, body)


@run_async
async def test_handler_that_never_answers_times_out_with_an_internal_error(sock_path: str) -> None:
    server, _ = make_server(sock_path, request_timeout_s=0.05)

    async def body() -> None:
        client = await Client.connect(sock_path)
        reply = await client.call("start", {"behave": "hang"})
        assert reply["error"]["code"] == INTERNAL_ERROR
        await still_serves(sock_path)
        assert server.stats()["handler_timeouts"] == 1
        await client.close()

    await served(server, body)


@run_async
async def test_handler_returning_a_non_dict_is_an_internal_error(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        assert (await client.call("status", {"behave": "nondict"}))["error"]["code"] == INTERNAL_ERROR
        await client.close()

    await served(server, body)


@run_async
async def test_nan_in_a_result_is_sent_as_null(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        assert (await client.call("status", {"behave": "nan"}))["result"] == {"p99_ms": None}
        await client.close()

    await served(server, body)


@run_async
async def test_unknown_method_is_refused_without_calling_the_handler(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        reply = await client.call("launch_missiles")
        assert reply["error"]["code"] == METHOD_NOT_FOUND
        assert handler.calls == []
        await client.close()

    await served(server, body)


@run_async
async def test_without_a_whitelist_every_method_reaches_the_handler(sock_path: str) -> None:
    server, handler = make_server(sock_path, methods=None)

    async def body() -> None:
        client = await Client.connect(sock_path)
        assert "result" in await client.call("calibrate")
        assert handler.methods == ["calibrate"]
        await client.close()

    await served(server, body)


@run_async
async def test_blank_lines_are_ignored(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.send_raw(b"\n\r\n   \n")
        assert (await client.call("status", req_id=2))["id"] == 2
        await client.close()

    await served(server, body)


# ---------------------------------------------------------------- abuse


@pytest.mark.parametrize(
    ("line", "code"),
    [
        (b"\xff\xfe\x00garbage\n", PARSE_ERROR),
        (b"this is not json\n", PARSE_ERROR),
        (b'{"id": 1, "method": "status"\n', PARSE_ERROR),
        (b'{"id": 1, "method": "status", "params": {"x": NaN}}\n', PARSE_ERROR),
        (b"[" * 2000 + b"]" * 2000 + b"\n", PARSE_ERROR),
        (b"[1, 2, 3]\n", INVALID_REQUEST),
        (b'"status"\n', INVALID_REQUEST),
        (b"42\n", INVALID_REQUEST),
        (b"null\n", INVALID_REQUEST),
        (b'{"id": true, "method": "status"}\n', INVALID_REQUEST),
        (b'{"id": 1.5, "method": "status"}\n', INVALID_REQUEST),
        (b'{"id": {}, "method": "status"}\n', INVALID_REQUEST),
        (b'{"id": 1}\n', INVALID_REQUEST),
        (b'{"id": 1, "method": 5}\n', INVALID_REQUEST),
        (b'{"id": 1, "method": ""}\n', INVALID_REQUEST),
        (b'{"id": 1, "method": "status", "parms": {}}\n', INVALID_REQUEST),
        (b'{"id": 1, "method": "status", "params": [1]}\n', INVALID_PARAMS),
        (b'{"id": 1, "method": "status", "params": "x"}\n', INVALID_PARAMS),
    ],
    ids=lambda v: v.decode("latin-1")[:30] if isinstance(v, bytes) else str(v),
)
@run_async
async def test_bad_line_gets_an_error_and_the_connection_keeps_serving(
    sock_path: str, line: bytes, code: int
) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.send_raw(line)
        reply = await client.recv()
        assert reply["error"]["code"] == code
        assert handler.calls == []
        assert (await client.call("status", req_id="after"))["id"] == "after"
        await client.close()

    await served(server, body)


@run_async
async def test_line_over_the_limit_gets_an_error_then_a_disconnect(sock_path: str) -> None:
    server, handler = make_server(sock_path, max_line=4096)

    async def body() -> None:
        client = await Client.connect(sock_path)
        request = json.dumps({"id": 1, "method": "status", "params": {"pad": "x" * 5000}})
        await client.send_raw(request.encode() + b"\n")
        reply = await client.recv()
        assert reply["error"]["code"] == INVALID_REQUEST
        assert "longer than 4096" in reply["error"]["message"]
        assert await client.closed_by_server()
        assert handler.calls == []
        await still_serves(sock_path)
        assert server.stats()["disconnect_overlong"] == 1

    await served(server, body)


@run_async
async def test_endless_line_without_newline_is_cut_off(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_line=4096)

    async def body() -> None:
        client = await Client.connect(sock_path)
        chunk = b"A" * 65536
        with contextlib.suppress(ConnectionError, OSError):
            for _ in range(64):  # 4 MiB offered; the server must stop reading long before
                client.writer.write(chunk)
                await asyncio.wait_for(client.writer.drain(), WAIT_S)
        assert await client.closed_by_server()
        await still_serves(sock_path)

    await served(server, body)


@run_async
async def test_line_of_exactly_the_limit_is_accepted(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_line=4096)

    async def body() -> None:
        client = await Client.connect(sock_path)
        head = '{"id": 1, "method": "status", "params": {"pad": "'
        tail = '"}}'
        line = head + "x" * (4096 - len(head) - len(tail)) + tail
        assert len(line) == 4096
        await client.send_raw(line.encode() + b"\n")
        assert "result" in await client.recv()
        await client.close()

    await served(server, body)


@run_async
async def test_too_many_bad_lines_get_a_disconnect(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_errors=3)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.send_raw(b"junk\n" * 3)
        for _ in range(3):
            assert (await client.recv())["error"]["code"] == PARSE_ERROR
        final = await client.recv()
        assert "bad requests" in final["error"]["message"]
        assert await client.closed_by_server()
        await still_serves(sock_path)

    await served(server, body)


@run_async
async def test_silent_client_is_disconnected_after_the_idle_timeout(sock_path: str) -> None:
    server, _ = make_server(sock_path, idle_timeout_s=0.05)

    async def body() -> None:
        silent = await Client.connect(sock_path)
        assert await silent.closed_by_server()
        assert server.stats()["disconnect_idle"] == 1
        await still_serves(sock_path)

    await served(server, body)


@run_async
async def test_waiting_for_a_slow_answer_is_not_idling(sock_path: str) -> None:
    server, handler = make_server(sock_path, idle_timeout_s=0.02)

    async def body() -> None:
        handler.gate.clear()
        client = await Client.connect(sock_path)
        await client.send({"id": 1, "method": "start", "params": {"behave": "gate"}})
        await handler.wait_calls(1)
        await asyncio.sleep(0.1)  # several idle timeouts pass while the request is in the handler
        handler.gate.set()
        assert (await client.recv())["id"] == 1
        await client.close()

    await served(server, body)


@run_async
async def test_client_vanishing_mid_line_is_never_executed(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.send_raw(b'{"id": 1, "method": "sta')
        await client.close()
        await still_serves(sock_path)
        assert handler.methods == ["status"]  # only the good client's request
        assert server.stats()["partial_lines"] == 1

    await served(server, body)


@run_async
async def test_request_received_in_full_runs_even_if_the_client_then_vanishes(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        await client.send({"id": 1, "method": "stop"})
        await client.close()
        await handler.wait_calls(1)
        assert handler.methods == ["stop"]
        await still_serves(sock_path)

    await served(server, body)


@run_async
async def test_client_that_vanishes_while_its_request_runs_does_not_hurt_the_server(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        handler.gate.clear()
        client = await Client.connect(sock_path)
        await client.send({"id": 1, "method": "start", "params": {"behave": "gate"}})
        await handler.wait_calls(1)
        client.writer.transport.abort()
        await asyncio.sleep(0)
        handler.gate.set()  # the reply now goes to a closed connection
        await still_serves(sock_path)

    await served(server, body)


@run_async
async def test_good_client_is_served_while_abusers_are_connected(sock_path: str) -> None:
    server, handler = make_server(sock_path, max_line=4096, max_errors=1000)

    async def body() -> None:
        silent = await Client.connect(sock_path)  # says nothing
        slow = await Client.connect(sock_path)  # half a request, never finished
        await slow.send_raw(b'{"id": 1, "method": "st')
        noisy = await Client.connect(sock_path)  # a stream of garbage lines
        good = await Client.connect(sock_path)
        for i in range(20):
            await noisy.send_raw(b"\x00\xffnot json at all\n" * 10)
            assert (await good.call("status", req_id=i))["id"] == i
        assert handler.methods == ["status"] * 20
        for _ in range(200):  # every garbage line got its own error reply
            assert (await noisy.recv())["error"]["code"] == PARSE_ERROR
        assert server.stats()["protocol_errors"] == 200
        for c in (silent, slow, noisy, good):
            await c.close()

    await served(server, body)


@run_async
async def test_client_beyond_the_limit_evicts_the_longest_idle_connection(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_clients=2)

    async def body() -> None:
        oldest = await Client.connect(sock_path)
        assert "result" in await oldest.call("status")
        newer = await Client.connect(sock_path)
        assert "result" in await newer.call("status")
        operator = await Client.connect(sock_path)  # e.g. avisctl estop while two scripts sit idle
        assert "result" in await operator.call("estop")
        notice = await oldest.recv()
        assert notice["error"]["code"] == REFUSED and "too many clients" in notice["error"]["message"]
        assert await oldest.closed_by_server()
        assert "result" in await newer.call("status")  # the others keep being served
        assert server.stats()["evicted_idle"] == 1
        await newer.close()
        await operator.close()

    await served(server, body)


@run_async
async def test_client_beyond_the_limit_is_told_busy_when_nobody_is_idle(sock_path: str) -> None:
    server, handler = make_server(sock_path, max_clients=2)

    async def body() -> None:
        handler.gate.clear()
        first = await Client.connect(sock_path)
        second = await Client.connect(sock_path)
        await first.send({"id": 1, "method": "start", "params": {"behave": "gate"}})
        await second.send({"id": 2, "method": "status"})  # queued behind the gated start
        await handler.wait_calls(1)
        while server.stats()["queued"] < 1:
            await asyncio.sleep(0.001)
        third = await Client.connect(sock_path)
        reply = await third.recv()
        assert reply["error"]["code"] == REFUSED
        assert "busy" in reply["error"]["message"]
        assert await third.closed_by_server()
        handler.gate.set()
        assert (await first.recv())["id"] == 1  # the connected ones keep being served
        assert (await second.recv())["id"] == 2
        assert server.stats()["rejected_clients"] == 1
        await first.close()
        await second.close()

    await served(server, body)


@run_async
async def test_many_clients_at_once_are_all_answered(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_clients=16)

    async def one(i: int) -> None:
        client = await Client.connect(sock_path)
        assert (await client.call("status", req_id=i))["id"] == i
        await client.close()

    async def body() -> None:
        await asyncio.gather(*(one(i) for i in range(12)))

    await served(server, body)


@run_async
async def test_client_flooding_requests_is_told_busy(sock_path: str) -> None:
    server, handler = make_server(sock_path, max_pending_per_client=2)

    async def body() -> None:
        handler.gate.clear()
        client = await Client.connect(sock_path)
        await client.send({"id": 0, "method": "start", "params": {"behave": "gate"}})
        await handler.wait_calls(1)
        for i in range(1, 4):
            await client.send({"id": i, "method": "status"})
        reply = await client.recv()  # id 1 is queued (2 pending), id 2 and 3 are refused
        assert reply == {"id": 2, "error": {"code": REFUSED, "message": reply["error"]["message"]}}
        assert "busy" in reply["error"]["message"]
        assert (await client.recv())["id"] == 3
        handler.gate.set()
        assert {(await client.recv())["id"], (await client.recv())["id"]} == {0, 1}
        await client.close()

    await served(server, body)


@run_async
async def test_client_that_does_not_read_its_replies_is_disconnected(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_write_buffer=64 * 1024)

    async def body() -> None:
        _reader, writer = await asyncio.open_unix_connection(sock_path)
        writer.write(b'{"id": 1, "method": "status", "params": {"behave": "big"}}\n')
        await writer.drain()
        for _ in range(500):  # up to WAIT_S
            if server.stats()["disconnect_slow_reader"]:
                break
            await asyncio.sleep(0.01)
        assert server.stats()["disconnect_slow_reader"] == 1
        writer.close()
        await still_serves(sock_path)

    await served(server, body)


# ---------------------------------------------------------------- estop priority


@run_async
async def test_estop_queued_behind_other_requests_is_handled_first(sock_path: str) -> None:
    server, handler = make_server(sock_path)

    async def body() -> None:
        handler.gate.clear()
        client = await Client.connect(sock_path)
        lines = [
            {"id": 1, "method": "start", "params": {"behave": "gate"}},
            {"id": 2, "method": "status"},
            {"id": 3, "method": "reset"},
            {"id": 4, "method": "estop"},
        ]
        await client.send_raw(b"".join(json.dumps(m).encode() + b"\n" for m in lines))
        await handler.wait_calls(2)
        assert handler.methods == ["start", "estop"]  # ahead of status and reset, while start still runs
        assert (await client.recv())["id"] == 4  # its reply overtakes the earlier ones
        handler.gate.set()
        await handler.wait_calls(4)
        assert handler.methods == ["start", "estop", "status", "reset"]
        assert sorted([(await client.recv())["id"] for _ in range(3)]) == [1, 2, 3]
        await client.close()

    await served(server, body)


@run_async
async def test_estop_from_another_client_overtakes_a_full_queue(sock_path: str) -> None:
    server, handler = make_server(sock_path, max_queue=4)

    async def body() -> None:
        handler.gate.clear()
        busy = await Client.connect(sock_path)
        await busy.send({"id": 0, "method": "start", "params": {"behave": "gate"}})
        await handler.wait_calls(1)
        for i in range(1, 5):
            await busy.send({"id": i, "method": "status"})
        operator = await Client.connect(sock_path)
        reply = await operator.call("estop", req_id="stop!")
        assert reply["id"] == "stop!" and "result" in reply
        assert handler.methods == ["start", "estop"]
        handler.gate.set()
        await handler.wait_calls(6)
        await busy.close()
        await operator.close()

    await served(server, body)


# ---------------------------------------------------------------- socket file


@run_async
async def test_socket_file_gets_the_configured_mode_and_group(sock_path: str) -> None:
    group = grp.getgrgid(os.getgid()).gr_name
    server, _ = make_server(sock_path, mode=0o660, group=group)

    async def body() -> None:
        st = os.stat(sock_path)
        assert stat.S_ISSOCK(st.st_mode)
        assert stat.S_IMODE(st.st_mode) == 0o660
        assert st.st_gid == os.getgid()

    await served(server, body)


@pytest.mark.skipif(os.geteuid() != 0, reason="chown to a group we are not in needs root")
@run_async
async def test_socket_file_is_given_to_another_group_by_name(sock_path: str) -> None:
    other = next(g for g in grp.getgrall() if g.gr_gid != os.getgid())
    server, _ = make_server(sock_path, group=other.gr_name)

    async def body() -> None:
        assert os.stat(sock_path).st_gid == other.gr_gid

    await served(server, body)


@run_async
async def test_repeated_disconnects_are_logged_once_per_interval(sock_path: str) -> None:
    server, _ = make_server(sock_path, max_errors=1, abuse_log_interval_s=3600.0)

    async def body() -> None:
        with structlog.testing.capture_logs() as logs:
            for _ in range(5):
                client = await Client.connect(sock_path)
                await client.send_raw(b"junk\n")
                assert await client.closed_by_server()
        info = [e for e in logs if e["event"] == "control.disconnect" and e["log_level"] == "info"]
        debug = [e for e in logs if e["event"] == "control.disconnect" and e["log_level"] == "debug"]
        assert (len(info), len(debug)) == (1, 4)
        assert server.stats()["disconnect_errors"] == 5

    await served(server, body)


@run_async
async def test_refusals_are_logged_with_their_message(sock_path: str) -> None:
    server, _ = make_server(sock_path)

    async def body() -> None:
        client = await Client.connect(sock_path)
        with structlog.testing.capture_logs() as logs:
            await client.call("start", {"behave": "refuse"})
        await client.close()
        (event,) = [e for e in logs if e["event"] == "control.request"]
        assert (event["outcome"], event["message"]) == (REFUSED, "refused: not in HOLD")

    await served(server, body)


@run_async
async def test_missing_group_is_a_clear_error(sock_path: str) -> None:
    server, _ = make_server(sock_path, group="no-such-group-avisd")
    with pytest.raises(ControlSocketError, match="group 'no-such-group-avisd' does not exist"):
        await server.start()
    assert not os.path.exists(sock_path)


@run_async
async def test_stale_socket_file_is_removed_at_start(sock_path: str) -> None:
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(sock_path)
    stale.close()  # the file stays, nobody listens: what a crashed daemon leaves
    server, _ = make_server(sock_path)
    await served(server, lambda: still_serves(sock_path))


@run_async
async def test_live_socket_is_not_taken_over(sock_path: str) -> None:
    first, _ = make_server(sock_path)
    await first.start()
    second, _ = make_server(sock_path)
    with pytest.raises(ControlSocketError, match="another process is listening"):
        await second.start()
    await still_serves(sock_path)
    await first.close()


@run_async
async def test_regular_file_at_the_socket_path_is_not_removed(sock_path: str) -> None:
    Path(sock_path).write_text("precious")
    server, _ = make_server(sock_path)
    with pytest.raises(ControlSocketError, match="not a socket"):
        await server.start()
    assert Path(sock_path).read_text() == "precious"


@run_async
async def test_missing_directory_is_a_clear_error(sock_dir: Path) -> None:
    server, _ = make_server(str(sock_dir / "nope" / "control.sock"))
    with pytest.raises(ControlSocketError, match="does not exist"):
        await server.start()


@run_async
async def test_socket_file_is_removed_at_close_even_with_clients_connected(sock_path: str) -> None:
    server, handler = make_server(sock_path)
    await server.start()
    handler.gate.clear()
    client = await Client.connect(sock_path)
    await client.send({"id": 1, "method": "start", "params": {"behave": "gate"}})
    await handler.wait_calls(1)
    idle = await Client.connect(sock_path)
    # Wait until the server has taken the connection in: in Python 3.11 a connection accepted in the
    # very iteration the server closes is dropped by asyncio itself (Server._attach asserts), and the
    # client then hangs until its own timeout (avisctl's is 5 s).
    while server.stats()["clients"] < 2:
        await asyncio.sleep(0.001)
    await server.close()
    await server.close()  # idempotent
    assert not os.path.exists(sock_path)
    assert await idle.closed_by_server()
    assert await client.closed_by_server()


@run_async
async def test_close_does_not_remove_a_socket_file_that_is_no_longer_ours(sock_path: str) -> None:
    server, _ = make_server(sock_path)
    await server.start()
    os.unlink(sock_path)
    newer = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    newer.bind(sock_path)  # another daemon took the path over
    await server.close()
    assert os.path.exists(sock_path)
    newer.close()
