"""Fuzzing a real Daemon's control socket: abusive clients get answers or a disconnect; the loop ticks on.

Rules:
- The server is stream B's ControlServer as the Daemon starts it (socket_path), over the scripted fake
  HAL and controller (tests/fakes.py) on a VirtualClock: no real sleeps, no timing asserted.
- Each generated client runs a script (random bytes, random lines, random JSON requests, lines over
  max_line, a request dribbled one byte per loop turn, a flood it never reads, an abort) and then
  half-closes its side; it must then read to EOF: every line it gets is a JSON reply with an id and
  either a result or an error, and the server closes the connection (no hang: a safety timeout).
- While the abuse runs the loop keeps its deadlines: on the virtual clock zero overruns and zero
  skipped slots, the tick count moves during the abuse, and a well-behaved client is still answered.
- Seeded in CI (profile "avisd-fuzz-ci", fewer examples: each one starts a daemon); AVISD_FUZZ=long
  for more.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given
from hypothesis import strategies as st

from avisd.clock import VirtualClock
from avisd.config import Config
from avisd.daemon import Daemon
from avisd.sdnotify import Notifier
from tests.conftest import run
from tests.fakes import FakeController, make_fake_hal
from tests.fuzzing import fuzz_profile

FUZZ = fuzz_profile(
    "avisd-fuzz-control", ci_examples=60, long_examples=500, health_checks=[HealthCheck.data_too_large]
)
MAX_LINE = 1024
SAFETY_S = 10.0  # a hung client fails the example; not a timed assert

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)
requests = st.fixed_dictionaries(
    {},
    optional={
        "id": st.one_of(st.integers(), st.text(max_size=8), st.none(), json_values),
        # estop, stop, start and release are allowed: the daemon must take them in any order
        "method": st.one_of(
            st.sampled_from(["status", "start", "stop", "estop", "reset", "release"]), st.text(max_size=8)
        ),
        "params": st.one_of(
            st.dictionaries(
                st.sampled_from(["foot", "confirm", "force", "reason", "x"]), json_values, max_size=3
            ),
            json_values,
        ),
        "extra": json_values,
    },
)
actions = st.one_of(
    st.tuples(st.just("bytes"), st.binary(max_size=400)),
    st.tuples(st.just("line"), st.binary(max_size=200).map(lambda b: b.replace(b"\n", b"") + b"\n")),
    st.tuples(st.just("json"), requests.map(lambda r: json.dumps(r).encode() + b"\n")),
    st.tuples(st.just("huge"), st.integers(MAX_LINE + 1, 8 * MAX_LINE).map(lambda n: b"x" * n + b"\n")),
    st.tuples(st.just("huge_unterminated"), st.integers(MAX_LINE + 1, 8 * MAX_LINE).map(lambda n: b"{" * n)),
    st.tuples(st.just("dribble"), st.just(b'{"id": "slow", "method": "status"}\n')),
    st.tuples(st.just("flood"), st.integers(10, 200).map(lambda n: b'{"id": 1, "method": "status"}\n' * n)),
    st.tuples(st.just("abort"), st.just(b"")),
)
scripts = st.lists(st.lists(actions, min_size=1, max_size=5), min_size=1, max_size=4)


def _config() -> Config:
    cfg = Config()
    return dataclasses.replace(
        cfg,
        hal=dataclasses.replace(cfg.hal, kind="sim"),
        control=dataclasses.replace(cfg.control, max_line_bytes=MAX_LINE, idle_timeout_s=SAFETY_S),
    )


@contextlib.contextmanager
def _sock_dir() -> Any:
    path = Path(tempfile.mkdtemp(prefix="avf", dir="/tmp"))  # short: sun_path is 107 bytes
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


async def _client(path: str, script: list[tuple[str, bytes]]) -> list[dict[str, Any]]:
    """Run one script, half-close, read to EOF; -> the replies (asserting each is well formed)."""
    reader, writer = await asyncio.open_unix_connection(path, limit=1 << 22)
    replies: list[dict[str, Any]] = []
    try:
        for kind, data in script:
            if kind == "abort":
                writer.transport.abort()
                return replies
            if kind == "dribble":
                for i in range(len(data)):
                    writer.write(data[i : i + 1])
                    await asyncio.sleep(0)  # one loop turn per byte: slower than any tick
            else:
                writer.write(data)
            with contextlib.suppress(ConnectionError):
                await writer.drain()
        with contextlib.suppress(ConnectionError, OSError):
            writer.write_eof()  # half-open: we say no more, we still read
        buf = b""
        while True:
            try:
                chunk = await asyncio.wait_for(reader.read(1 << 16), SAFETY_S)
            except ConnectionError:
                break
            if not chunk:
                break
            buf += chunk
        for line in buf.split(b"\n"):
            if not line:
                continue
            reply = json.loads(line)
            assert isinstance(reply, dict) and "id" in reply, reply
            assert ("result" in reply) != ("error" in reply), reply
            if "error" in reply:
                assert isinstance(reply["error"]["code"], int) and isinstance(reply["error"]["message"], str)
            replies.append(reply)
        return replies
    finally:
        writer.close()
        with contextlib.suppress(ConnectionError, OSError):
            await writer.wait_closed()


async def _good_status(path: str) -> dict[str, Any]:
    reader, writer = await asyncio.open_unix_connection(path, limit=1 << 22)
    try:
        writer.write(b'{"id": "good", "method": "status"}\n')
        await writer.drain()
        return json.loads(await asyncio.wait_for(reader.readline(), SAFETY_S))
    finally:
        writer.close()
        with contextlib.suppress(ConnectionError, OSError):
            await writer.wait_closed()


async def _abuse(script_list: list[list[tuple[str, bytes]]]) -> dict[str, Any]:
    with _sock_dir() as d:
        path = str(d / "control.sock")
        clock = VirtualClock()
        fake = make_fake_hal(clock.now)
        daemon = Daemon(
            _config(),
            fake.as_hal(),
            clock,
            controller=FakeController(),
            notifier=Notifier(environ={}),
            socket_path=path,
            bus_deadline_s=5.0,
        )
        done = asyncio.Event()
        try:
            await daemon.open()
            runner = asyncio.create_task(daemon.run(stop_when=lambda rec: done.is_set()))
            await asyncio.sleep(0)
            ticks_before = daemon.status()["tick"]
            results = await asyncio.gather(*(_client(path, s) for s in script_list))
            good = await _good_status(path)
            ticks_during = daemon.status()["tick"] - ticks_before
            done.set()
            await asyncio.wait_for(runner, SAFETY_S)
            status = daemon.status()
        finally:
            await daemon.close()
        return {
            "results": results,
            "good": good,
            "ticks_during": ticks_during,
            "status": status,
            "magnets_off": fake.magnets.switched_off(),
        }


def _check(out: dict[str, Any]) -> None:
    assert out["good"]["id"] == "good" and "mode" in out["good"]["result"], out["good"]
    loop = out["status"]["loop"]
    assert loop["overruns"] == 0 and loop["skipped_slots"] == 0, loop
    assert out["ticks_during"] > 0  # the loop ticked while the clients were at it


@FUZZ
@given(script_list=scripts)
def test_abusive_clients_get_answers_or_disconnects_and_the_loop_keeps_ticking(script_list):
    out = run(_abuse(script_list))
    _check(out)


def test_lines_over_max_line_are_refused_and_disconnected_while_the_loop_ticks():
    out = run(
        _abuse([[("huge", b"x" * (4 * MAX_LINE) + b"\n"), ("json", b'{"id": 2, "method": "status"}\n')]])
    )
    _check(out)
    (replies,) = out["results"]
    assert replies and all("error" in r for r in replies)  # only the refusal: then the disconnect
    assert out["status"]["control"]["disconnect_overlong"] == 1


def test_a_dribbling_client_is_answered_while_the_loop_ticks():
    out = run(_abuse([[("dribble", b'{"id": "slow", "method": "status"}\n')]]))
    _check(out)
    assert [r["id"] for r in out["results"][0]] == ["slow"]


def test_a_half_line_then_half_close_is_discarded_not_executed():
    out = run(_abuse([[("bytes", b'{"id": 9, "method": "estop"')]]))
    _check(out)
    assert out["results"] == [[]]
    assert out["status"]["mode"] == "HOLD"  # the torn estop never ran
    assert out["status"]["control"]["partial_lines"] == 1


def test_random_bytes_never_switch_a_magnet_off():
    out = run(_abuse([[("bytes", bytes(range(256)) * 4)], [("line", b"\xff\xfe release front\n")]]))
    _check(out)
    assert not out["magnets_off"]
