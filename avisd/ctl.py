"""avisctl: the operator's command-line client for avisd's control socket.

    avisctl [--socket PATH] [--timeout S] status [--json] [--watch [--interval S] [--count N]]
    avisctl [--socket PATH] start | stop | estop | reset [--json]
    avisctl [--socket PATH] release --foot front|rear|hind [--confirm] [--force] [--json]

Rules:
- Exit codes: 0 done; 1 the daemon answered and did not do it (refused, busy, its internal error);
  2 usage (bad arguments here, or the daemon's "bad params"); 3 the daemon is not reachable (no socket,
  nobody listening, permission denied, no answer within --timeout, connection dropped). Every failure
  prints exactly one line on stderr.
- Human output by default; --json prints the daemon's result (or {"error": ...}) as JSON on stdout.
- The socket is --socket, else $AVISD_SOCKET, else /run/avisd/control.sock.
- Every wait is bounded by --timeout, so a hung daemon never hangs avisctl.
- `release --foot rear` is the paper's hind foot: it is sent as "hind". The daemon decides: without
  --confirm it refuses, and it refuses the last attached foot unless --force too.
- `status --watch` polls twice a second (absolute deadlines of time.monotonic; a slow answer skips
  frames, never bursts) and redraws in place on a terminal; off a terminal it prints one frame per
  poll (one JSON line per poll with --json). Keys the daemon does not report show as "-".
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any, NoReturn, TextIO

DEFAULT_SOCKET = "/run/avisd/control.sock"
DEFAULT_TIMEOUT_S = 6.0  # a little over the server's 5 s request timeout, so its answer wins
MAX_REPLY_BYTES = 16 * 1024 * 1024

EXIT_OK = 0
EXIT_REFUSED = 1
EXIT_USAGE = 2
EXIT_UNREACHABLE = 3

_INVALID_PARAMS = -32602
# avisctl says rear, the paper and the daemon say hind; both are accepted, hind is what is sent.
FOOT_WIRE_NAMES = {"front": "front", "rear": "hind", "hind": "hind"}

_ANSI_HOME = "\x1b[H"
_ANSI_CLEAR_LINE = "\x1b[K"
_ANSI_CLEAR_BELOW = "\x1b[J"
_ANSI_CLEAR_SCREEN = "\x1b[2J"


class CtlError(Exception):
    """A failure with its exit code and one line for stderr; `reply` is the daemon's error, if any."""

    def __init__(self, exit_code: int, message: str, reply: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.message = message
        self.reply = reply


class ControlClient:
    """One connection to the control socket; call() sends a request and waits for its reply."""

    def __init__(self, path: str, timeout_s: float) -> None:
        self.path = path
        self.timeout_s = timeout_s
        self._sock: socket.socket | None = None
        self._buffer = b""
        self._next_id = 0

    def connect(self) -> None:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(self.timeout_s)
        try:
            sock.connect(self.path)
        except FileNotFoundError:
            sock.close()
            raise CtlError(
                EXIT_UNREACHABLE,
                f"no control socket at {self.path} (is avisd running? systemctl status avisd)",
            ) from None
        except ConnectionRefusedError:
            sock.close()
            raise CtlError(
                EXIT_UNREACHABLE, f"nobody is listening on {self.path} (a stale socket: avisd is not running)"
            ) from None
        except PermissionError:
            sock.close()
            raise CtlError(
                EXIT_UNREACHABLE,
                f"permission denied on {self.path} (join the socket's group: sudo usermod -aG avisd $USER)",
            ) from None
        except TimeoutError:
            sock.close()
            raise CtlError(
                EXIT_UNREACHABLE, f"avisd at {self.path} did not accept within {self.timeout_s:g} s"
            ) from None
        except OSError as exc:
            sock.close()
            raise CtlError(
                EXIT_UNREACHABLE, f"cannot reach avisd at {self.path}: {exc.strerror or exc}"
            ) from None
        self._sock = sock

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> ControlClient:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def call(self, method: str, params: dict[str, Any] | None = None) -> dict[str, Any]:
        """The result dict; raises CtlError for an error reply or an unreachable daemon."""
        if self._sock is None:
            self.connect()
        assert self._sock is not None
        self._next_id += 1
        req_id = self._next_id
        line = json.dumps({"id": req_id, "method": method, "params": params or {}}).encode() + b"\n"
        deadline_s = time.monotonic() + self.timeout_s
        try:
            try:
                self._sock.sendall(line)
            except (BrokenPipeError, ConnectionResetError):
                # The server may have closed on us with a notice first (busy, closing): read it.
                deadline_s = min(deadline_s, time.monotonic() + 0.5)
            while True:
                reply = self._read_reply(deadline_s)
                if reply.get("id") in (req_id, None):
                    break  # id null: the server's own notice to this connection (busy, closing)
        except TimeoutError:
            raise CtlError(
                EXIT_UNREACHABLE, f"avisd at {self.path} did not answer {method} within {self.timeout_s:g} s"
            ) from None
        except OSError as exc:
            raise CtlError(EXIT_UNREACHABLE, f"connection to avisd lost: {exc.strerror or exc}") from None
        if "error" in reply:
            err = reply["error"] if isinstance(reply["error"], dict) else {}
            code = err.get("code")
            message = str(err.get("message", "error without a message"))
            if message.startswith("refused: "):
                message = message[len("refused: ") :]  # "start refused: refused: ..." reads badly
            exit_code = EXIT_USAGE if code == _INVALID_PARAMS else EXIT_REFUSED
            raise CtlError(exit_code, f"{method} refused: {message}", reply={"error": err})
        result = reply.get("result")
        if not isinstance(result, dict):
            raise CtlError(EXIT_UNREACHABLE, f"garbled reply from avisd to {method}: no result object")
        return result

    def _read_reply(self, deadline_s: float) -> dict[str, Any]:
        assert self._sock is not None
        while b"\n" not in self._buffer:
            remaining_s = deadline_s - time.monotonic()
            if remaining_s <= 0:
                raise TimeoutError
            self._sock.settimeout(remaining_s)
            chunk = self._sock.recv(65536)
            if not chunk:
                raise CtlError(EXIT_UNREACHABLE, "avisd closed the connection without answering")
            self._buffer += chunk
            if len(self._buffer) > MAX_REPLY_BYTES:
                raise CtlError(EXIT_UNREACHABLE, "reply from avisd is too large")
        raw, self._buffer = self._buffer.split(b"\n", 1)
        try:
            reply = json.loads(raw)
        except ValueError:
            raise CtlError(EXIT_UNREACHABLE, "garbled reply from avisd (not JSON)") from None
        if not isinstance(reply, dict):
            raise CtlError(EXIT_UNREACHABLE, "garbled reply from avisd (not an object)")
        return reply


# ------------------------------------------------------------------------------ rendering


def _get(data: Mapping[str, Any], path: str) -> Any:
    value: Any = data
    for part in path.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return None
        value = value[part]
    return value


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}{unit}" if abs(value) < 1000 else f"{value:.0f}{unit}"
    return f"{value}{unit}"


def _foot(status: Mapping[str, Any], foot: str) -> str:
    magnet = _get(status, f"feet.{foot}.magnet_on")
    if magnet is None:
        magnet = _get(status, f"magnets.{foot}")
    steel = _get(status, f"feet.{foot}.steel")
    att = _get(status, f"feet.{foot}.attached")
    magnet_text = "-" if magnet is None else ("on" if magnet else "OFF")
    att_text = "-" if att is None else ("attached" if att else "NOT attached")
    return f"{foot}: magnet {magnet_text}, steel {_fmt(steel)}, {att_text}"


def render_status(status: Mapping[str, Any]) -> list[str]:
    """The human status, one string per line; missing keys show as '-'."""
    lines = []
    reason = _get(status, "reason")
    mode = _fmt(_get(status, "mode"))
    lines.append(f"mode       {mode}" + (f"  ({reason})" if reason else ""))
    lines.append(f"OM         {_fmt(_get(status, 'om'))}")
    sisn = f"SISN state {_fmt(_get(status, 'sisn_state'))}"
    active = _get(status, "sisn_active")
    if isinstance(active, list) and active:
        sisn += (
            "  (active: " + ", ".join(str(a) for a in active[:6]) + (", ..." if len(active) > 6 else "") + ")"
        )
    lines.append(sisn)
    if _get(status, "loco_roll_hold"):
        lines.append("LoCo       HOLDING both feet: rolled off the crown (controller.loco_roll_hold_rad)")
    period_s = _get(status, "loop.period_s")
    period = "-" if not isinstance(period_s, int | float) else f"{period_s * 1e3:.1f} ms"
    lines.append(
        f"ticks      {_fmt(_get(status, 'tick'))} (loop {_fmt(_get(status, 'loop.ticks'))})"
        f"  overruns {_fmt(_get(status, 'loop.overruns'))}"
        f"  skipped {_fmt(_get(status, 'loop.skipped_slots'))}  period {period}"
    )
    lines.append(
        f"lateness   p50 {_fmt(_get(status, 'loop.lateness.p50_ms'), ' ms')}"
        f"  p99 {_fmt(_get(status, 'loop.lateness.p99_ms'), ' ms')}"
        f"  max {_fmt(_get(status, 'loop.lateness.max_ms'), ' ms')}"
    )
    lines.append(f"feet       {_foot(status, 'front')}")
    lines.append(f"           {_foot(status, 'hind')}")
    interventions = _get(status, "interlock.interventions")
    if isinstance(interventions, Mapping):
        total = sum(v for v in interventions.values() if isinstance(v, int))
        top = sorted(interventions.items(), key=lambda kv: -kv[1] if isinstance(kv[1], int) else 0)[:4]
        detail = ", ".join(f"{k} {v}" for k, v in top)
        inter = f"{total}" + (f" ({detail})" if detail else "")
    else:
        inter = "-"
    lines.append(f"interlock  refusals {_fmt(_get(status, 'interlock.refusals'))}  interventions {inter}")
    faults = _get(status, "faults")
    if isinstance(faults, list):
        fault_text = str(len(faults))
        if faults and isinstance(faults[-1], Mapping):
            last = faults[-1]
            fault_text += (
                f"  last: {_fmt(last.get('cause'))}: {_fmt(last.get('reason'))}"
                f" at t {_fmt(last.get('t_s'), ' s')}"
            )
    else:
        fault_text = "-"
    lines.append(f"faults     {fault_text}")
    causes = _get(status, "fault_causes")
    if isinstance(causes, Mapping) and causes:
        lines.append("causes     " + "; ".join(f"{k}: {v}" for k, v in causes.items()))
    lines.append(
        f"bus        open {_fmt(_get(status, 'bus.open'))}"
        f"  watchdog armed {_fmt(_get(status, 'bus.watchdog_armed'))}"
        f"  comm errors {_fmt(_get(status, 'bus.comm_errors'))}"
    )
    lines.append(
        f"control    clients {_fmt(_get(status, 'control.clients'))}"
        f"  requests {_fmt(_get(status, 'control.requests'))}"
        f"  estops {_fmt(_get(status, 'control.estops'))}"
        f"  bad {_fmt(_get(status, 'control.protocol_errors'))}"
    )
    return lines


def _render_result(method: str, result: Mapping[str, Any]) -> str:
    mode = result.get("mode")
    text = f"{method}: ok"
    if mode is not None:
        text += f", mode {mode}"
    note = result.get("note") or result.get("reason")
    if note:
        text += f" ({note})"
    return text


# ------------------------------------------------------------------------------ watch


def watch(
    client: ControlClient,
    *,
    interval_s: float,
    count: int | None,
    as_json: bool,
    out: TextIO,
    tty: bool,
    now: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Poll status every interval_s until interrupted (or `count` frames); CtlError ends it."""
    next_s = now()
    frames = 0
    if tty and not as_json:
        out.write(_ANSI_CLEAR_SCREEN)
    try:
        while True:
            status = client.call("status")
            if as_json:
                out.write(json.dumps(status, separators=(",", ":")) + "\n")
            elif tty:
                lines = render_status(status)
                out.write(
                    _ANSI_HOME + "".join(line + _ANSI_CLEAR_LINE + "\n" for line in lines) + _ANSI_CLEAR_BELOW
                )
            else:
                out.write("\n".join(render_status(status)) + "\n\n")
            out.flush()
            frames += 1
            if count is not None and frames >= count:
                return EXIT_OK
            next_s += interval_s
            now_s = now()
            if next_s < now_s:
                next_s = now_s  # the answer came late: skip the missed frames, never burst
            sleep(next_s - now_s)
    except KeyboardInterrupt:
        out.write("\n")
        return EXIT_OK


# ------------------------------------------------------------------------------ CLI


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One clear line, exit 2 (argparse would also print the whole usage).
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="avisctl", description="Control the avisd daemon through its control socket.")
    parser.add_argument(
        "--socket",
        default=None,
        metavar="PATH",
        help=f"control socket (default: $AVISD_SOCKET or {DEFAULT_SOCKET})",
    )
    parser.add_argument(
        "--timeout",
        type=_positive_float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"give up on a daemon that does not answer within S seconds (default {DEFAULT_TIMEOUT_S:g})",
    )
    parser.add_argument("--json", action="store_true", help="print JSON (for scripts)")
    common = _Parser(add_help=False)
    common.add_argument(
        "--json", action="store_true", default=argparse.SUPPRESS, help="print JSON (for scripts)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    status = sub.add_parser("status", parents=[common], help="mode, OM, SISN state, loop, feet, faults")
    status.add_argument("--watch", action="store_true", help="refresh in place every --interval seconds")
    status.add_argument(
        "--interval", type=_positive_float, default=0.5, metavar="S", help="watch period (0.5)"
    )
    status.add_argument(
        "--count", type=_positive_int, default=None, metavar="N", help="watch: stop after N frames"
    )
    sub.add_parser("start", parents=[common], help="HOLD -> RUN: the controller drives")
    sub.add_parser("stop", parents=[common], help="RUN -> STOPPING -> HOLD once both feet are attached")
    sub.add_parser("estop", parents=[common], help="latch ESTOP now: servos hold, magnets unchanged")
    sub.add_parser("reset", parents=[common], help="ESTOP/FAULT -> HOLD, once the cause is gone")
    release = sub.add_parser(
        "release",
        parents=[common],
        help="switch one foot's magnet off (taking the robot off the pipe by hand)",
    )
    release.add_argument(
        "--foot", required=True, choices=("front", "rear", "hind"), help="rear is the paper's hind foot"
    )
    release.add_argument("--confirm", action="store_true", help="required: yes, switch this magnet off")
    release.add_argument(
        "--force", action="store_true", help="also allow the last attached foot (drops the robot)"
    )
    return parser


def _params(args: argparse.Namespace) -> dict[str, Any]:
    if args.command == "release":
        return {"foot": FOOT_WIRE_NAMES[args.foot], "confirm": bool(args.confirm), "force": bool(args.force)}
    return {}


def run(args: argparse.Namespace, *, out: TextIO, err: TextIO, tty: bool) -> int:
    path = args.socket or os.environ.get("AVISD_SOCKET") or DEFAULT_SOCKET
    client = ControlClient(path, args.timeout)
    try:
        with client:
            if args.command == "status" and args.watch:
                return watch(
                    client, interval_s=args.interval, count=args.count, as_json=args.json, out=out, tty=tty
                )
            result = client.call(args.command, _params(args))
    except CtlError as exc:
        if args.json and exc.reply is not None:
            out.write(json.dumps(exc.reply) + "\n")
        message = exc.message
        if "confirm=true" in message:
            message += " [avisctl: add --confirm]"
        elif "force=true" in message:
            message += " [avisctl: add --force]"
        err.write(f"avisctl: {message}\n")
        return exc.exit_code
    if args.json:
        out.write(json.dumps(result, indent=2 if tty else None) + "\n")
    elif args.command == "status":
        out.write("\n".join(render_status(result)) + "\n")
    else:
        out.write(_render_result(args.command, result) + "\n")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args, out=sys.stdout, err=sys.stderr, tty=sys.stdout.isatty())
    except KeyboardInterrupt:
        sys.stderr.write("avisctl: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
