"""avisctl against a real ControlServer with a fake handler: output, exit codes 0/1/2/3, --watch."""

from __future__ import annotations

import asyncio
import io
import json
import shutil
import socket
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from avisd import ctl
from avisd.control import INVALID_PARAMS, REFUSED, ControlServer, PeerCred, RequestError

STATUS: dict[str, Any] = {
    "mode": "RUN",
    "reason": "started by request",
    "tick": 1234,
    "om": 3,
    "sisn_state": "sisn0.s12",
    "sisn_active": ["sisn0.s12", "sisn2.n4"],
    "faults": [{"cause": "bus.comm", "reason": "CRC error", "t_s": 12.5}],
    "fault_causes": {},
    "interlock": {"refusals": 2, "interventions": {"clamp.M2": 5, "rate.M3": 1}},
    "feet": {
        "front": {"magnet_on": True, "steel": True, "attached": True},
        "hind": {"magnet_on": True, "steel": False, "attached": False},
    },
    "loop": {
        "period_s": 1 / 30,
        "ticks": 1234,
        "overruns": 1,
        "skipped_slots": 0,
        "lateness": {"p50_ms": 0.2, "p99_ms": 1.5, "max_ms": 4.0},
    },
}


class FakeDaemon:
    """The handler avisctl talks to: records calls, refuses or stalls on demand."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any]]] = []
        self.status: dict[str, Any] = dict(STATUS)
        self.refuse: set[str] = set()

    async def __call__(self, method: str, params: dict[str, Any], peer: PeerCred) -> dict[str, Any]:
        self.calls.append((method, params))
        if method in self.refuse:
            raise RequestError(REFUSED, f"refused: {method} not allowed in ESTOP")
        if method == "status":
            return self.status
        if method == "release":
            if not params.get("confirm"):
                raise RequestError(
                    REFUSED, "refused: release switches a magnet off: repeat with confirm=true"
                )
            if params.get("foot") not in ("front", "hind"):
                raise RequestError(INVALID_PARAMS, "release takes foot (front|rear)")
        return {
            "mode": {"estop": "ESTOP", "start": "RUN"}.get(method, "HOLD"),
            "reason": f"{method} by request",
        }


class ServerThread:
    """A ControlServer on its own event loop in a thread (avisctl is synchronous)."""

    def __init__(self, path: str, handler: FakeDaemon) -> None:
        self.path = path
        self.loop = asyncio.new_event_loop()
        self.server = ControlServer(path, handler, idle_timeout_s=5.0)
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)

    def __enter__(self) -> ServerThread:
        self.thread.start()
        asyncio.run_coroutine_threadsafe(self.server.start(), self.loop).result(5.0)
        return self

    def __exit__(self, *exc: object) -> None:
        asyncio.run_coroutine_threadsafe(self.server.close(), self.loop).result(5.0)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5.0)
        self.loop.close()


@pytest.fixture
def sock_dir() -> Iterator[Path]:
    path = Path(tempfile.mkdtemp(prefix="avt", dir="/tmp"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def daemon() -> FakeDaemon:
    return FakeDaemon()


@pytest.fixture
def sock_path(sock_dir: Path, daemon: FakeDaemon) -> Iterator[str]:
    path = str(sock_dir / "control.sock")
    with ServerThread(path, daemon):
        yield path


def avisctl(*argv: str, tty: bool = False) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    args = ctl.build_parser().parse_args(list(argv))
    code = ctl.run(args, out=out, err=err, tty=tty)
    return code, out.getvalue(), err.getvalue()


# ---------------------------------------------------------------- exit 0


def test_status_prints_human_output_and_exits_0(sock_path: str) -> None:
    code, out, err = avisctl("--socket", sock_path, "status")
    assert code == 0 and err == ""
    assert "mode       RUN  (started by request)" in out
    assert "SISN state sisn0.s12  (active: sisn0.s12, sisn2.n4)" in out
    assert "OM         3" in out
    assert "p99 1.5 ms" in out
    assert "hind: magnet on, steel no, NOT attached" in out
    assert "interventions 6 (clamp.M2 5, rate.M3 1)" in out


def test_status_says_when_loco_holds_both_feet_rolled_off_the_crown() -> None:
    assert not any("HOLDING" in line for line in ctl.render_status(STATUS))
    lines = ctl.render_status({**STATUS, "loco_roll_hold": True})
    assert any(line.startswith("LoCo       HOLDING both feet") for line in lines)


def test_status_json_prints_the_daemon_dict(sock_path: str) -> None:
    code, out, _ = avisctl("--socket", sock_path, "status", "--json")
    assert code == 0
    assert json.loads(out)["sisn_state"] == "sisn0.s12"


def test_json_is_accepted_before_the_command_too(sock_path: str) -> None:
    code, out, _ = avisctl("--socket", sock_path, "--json", "start")
    assert code == 0
    assert json.loads(out)["mode"] == "RUN"


@pytest.mark.parametrize("command", ["start", "stop", "estop", "reset"])
def test_command_is_sent_and_exits_0(sock_path: str, daemon: FakeDaemon, command: str) -> None:
    code, out, err = avisctl("--socket", sock_path, command)
    assert code == 0 and err == ""
    assert out.startswith(f"{command}: ok, mode ")
    assert daemon.calls == [(command, {})]


def test_release_rear_is_sent_as_hind(sock_path: str, daemon: FakeDaemon) -> None:
    code, _, _ = avisctl("--socket", sock_path, "release", "--foot", "rear", "--confirm")
    assert code == 0
    assert daemon.calls == [("release", {"foot": "hind", "confirm": True, "force": False})]


def test_release_hind_is_accepted_as_the_papers_name(sock_path: str, daemon: FakeDaemon) -> None:
    code, _, _ = avisctl("--socket", sock_path, "release", "--foot", "hind", "--confirm")
    assert code == 0
    assert daemon.calls[0][1]["foot"] == "hind"


def test_release_force_is_passed_on(sock_path: str, daemon: FakeDaemon) -> None:
    avisctl("--socket", sock_path, "release", "--foot", "front", "--confirm", "--force")
    assert daemon.calls == [("release", {"foot": "front", "confirm": True, "force": True})]


def test_socket_defaults_to_avisd_socket_env(
    sock_path: str, daemon: FakeDaemon, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("AVISD_SOCKET", sock_path)
    code, _, _ = avisctl("estop")
    assert code == 0
    assert daemon.calls == [("estop", {})]


def test_missing_status_keys_render_as_dashes(sock_path: str, daemon: FakeDaemon) -> None:
    daemon.status = {"mode": "HOLD"}
    code, out, _ = avisctl("--socket", sock_path, "status")
    assert code == 0
    assert "OM         -" in out
    assert "SISN state -" in out
    assert "p99 -" in out
    assert "front: magnet -, steel -, -" in out


# ---------------------------------------------------------------- exit 1


def test_refused_command_exits_1_with_one_line(sock_path: str, daemon: FakeDaemon) -> None:
    daemon.refuse.add("start")
    code, out, err = avisctl("--socket", sock_path, "start")
    assert code == 1
    assert out == ""
    assert err == "avisctl: start refused: start not allowed in ESTOP\n"


def test_refused_command_with_json_prints_the_error_object(sock_path: str, daemon: FakeDaemon) -> None:
    daemon.refuse.add("reset")
    code, out, _ = avisctl("--socket", sock_path, "reset", "--json")
    assert code == 1
    assert json.loads(out)["error"]["code"] == REFUSED


def test_release_without_confirm_is_refused_with_a_hint(sock_path: str) -> None:
    code, _, err = avisctl("--socket", sock_path, "release", "--foot", "front")
    assert code == 1
    assert err.count("\n") == 1
    assert "add --confirm" in err


def test_busy_notice_from_a_full_daemon_exits_1(sock_dir: Path) -> None:
    path = str(sock_dir / "full.sock")
    full = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    full.bind(path)
    full.listen(1)

    def serve() -> None:  # what ControlServer does when every client slot is busy
        conn, _ = full.accept()
        conn.sendall(b'{"id": null, "error": {"code": 1, "message": "busy: at most 16 clients"}}\n')
        conn.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        code, _, err = avisctl("--socket", path, "estop")
    finally:
        t.join(5.0)
        full.close()
    assert code == 1
    assert err == "avisctl: estop refused: busy: at most 16 clients\n"


# ---------------------------------------------------------------- exit 2


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["launch"],
        ["release"],
        ["release", "--foot", "middle", "--confirm"],
        ["status", "--interval", "0"],
        ["start", "--bogus"],
    ],
    ids=["no-command", "unknown-command", "release-no-foot", "bad-foot", "zero-interval", "unknown-flag"],
)
def test_usage_error_exits_2_with_one_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ctl.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("avisctl")


def test_bad_params_reported_by_the_daemon_exit_2(sock_dir: Path) -> None:
    class BadParams(FakeDaemon):
        async def __call__(self, method: str, params: dict[str, Any], peer: PeerCred) -> dict[str, Any]:
            raise RequestError(INVALID_PARAMS, "release takes foot (front|rear)")

    path = str(sock_dir / "c.sock")
    with ServerThread(path, BadParams()):
        code, _, err = avisctl("--socket", path, "release", "--foot", "front", "--confirm")
    assert code == 2
    assert err.count("\n") == 1


# ---------------------------------------------------------------- exit 3


def test_missing_socket_exits_3(sock_dir: Path) -> None:
    code, out, err = avisctl("--socket", str(sock_dir / "none.sock"), "status")
    assert code == 3 and out == ""
    assert err.count("\n") == 1
    assert "no control socket" in err


def test_stale_socket_exits_3(sock_dir: Path) -> None:
    path = str(sock_dir / "stale.sock")
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(path)
    stale.close()
    code, _, err = avisctl("--socket", path, "estop")
    assert code == 3
    assert "nobody is listening" in err


def test_hung_daemon_exits_3_after_the_timeout(sock_dir: Path) -> None:
    path = str(sock_dir / "hung.sock")
    hung = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    hung.bind(path)
    hung.listen(1)  # accepts into the backlog, never answers
    try:
        code, _, err = avisctl("--socket", path, "--timeout", "0.05", "status")
    finally:
        hung.close()
    assert code == 3
    assert "did not answer status within 0.05 s" in err


def test_daemon_closing_without_answer_exits_3(sock_dir: Path) -> None:
    path = str(sock_dir / "rude.sock")
    rude = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    rude.bind(path)
    rude.listen(1)

    def serve() -> None:
        conn, _ = rude.accept()
        conn.recv(4096)
        conn.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        code, _, err = avisctl("--socket", path, "--timeout", "5", "start")
    finally:
        t.join(5.0)
        rude.close()
    assert code == 3
    assert "closed the connection" in err


def test_main_returns_3_when_unreachable(sock_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert ctl.main(["--socket", str(sock_dir / "none.sock"), "status"]) == 3
    assert capsys.readouterr().err.count("\n") == 1


# ---------------------------------------------------------------- watch


class FakeTime:
    def __init__(self) -> None:
        self.now_s = 100.0
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.now_s

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now_s += s


def test_watch_redraws_in_place_on_a_terminal(sock_path: str, daemon: FakeDaemon) -> None:
    fake = FakeTime()
    out = io.StringIO()
    with ctl.ControlClient(sock_path, 5.0) as client:
        code = ctl.watch(
            client, interval_s=0.5, count=3, as_json=False, out=out, tty=True, now=fake.now, sleep=fake.sleep
        )
    assert code == 0
    text = out.getvalue()
    assert text.count("\x1b[H") == 3  # cursor home once per frame
    assert text.count("SISN state sisn0.s12") == 3
    assert fake.sleeps == [0.5, 0.5]
    assert [m for m, _ in daemon.calls] == ["status"] * 3  # one connection, three polls


def test_watch_skips_missed_frames_after_a_slow_answer(sock_path: str) -> None:
    fake = FakeTime()

    def slow_sleep(s: float) -> None:
        fake.sleep(s)
        fake.now_s += 1.2  # the next answer arrives late

    with ctl.ControlClient(sock_path, 5.0) as client:
        ctl.watch(
            client,
            interval_s=0.5,
            count=3,
            as_json=False,
            out=io.StringIO(),
            tty=False,
            now=fake.now,
            sleep=slow_sleep,
        )
    assert fake.sleeps == [0.5, 0.0]  # no burst of catch-up frames


def test_watch_off_a_terminal_prints_frames_without_ansi(sock_path: str) -> None:
    fake = FakeTime()
    out = io.StringIO()
    with ctl.ControlClient(sock_path, 5.0) as client:
        ctl.watch(
            client, interval_s=0.5, count=2, as_json=False, out=out, tty=False, now=fake.now, sleep=fake.sleep
        )
    assert "\x1b" not in out.getvalue()
    assert out.getvalue().count("mode       RUN") == 2


def test_watch_json_prints_one_line_per_frame(sock_path: str) -> None:
    fake = FakeTime()
    out = io.StringIO()
    with ctl.ControlClient(sock_path, 5.0) as client:
        ctl.watch(
            client, interval_s=0.5, count=2, as_json=True, out=out, tty=True, now=fake.now, sleep=fake.sleep
        )
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert json.loads(lines[1])["om"] == 3


def test_watch_cli_with_count_exits_0(sock_path: str) -> None:
    code, out, _ = avisctl("--socket", sock_path, "status", "--watch", "--interval", "0.01", "--count", "2")
    assert code == 0
    assert out.count("mode       RUN") == 2


def test_watch_exits_3_when_the_daemon_goes_away(sock_dir: Path, daemon: FakeDaemon) -> None:
    path = str(sock_dir / "w.sock")
    fake = FakeTime()
    server = ServerThread(path, daemon)
    with server, ctl.ControlClient(path, 5.0) as client:
        client.call("status")

        def stop_daemon(s: float) -> None:
            asyncio.run_coroutine_threadsafe(server.server.close(), server.loop).result(5.0)

        with pytest.raises(ctl.CtlError) as exc:
            ctl.watch(
                client,
                interval_s=0.5,
                count=None,
                as_json=False,
                out=io.StringIO(),
                tty=False,
                now=fake.now,
                sleep=stop_daemon,
            )
    assert exc.value.exit_code == 3
