"""The control socket: a Unix stream socket speaking newline-delimited JSON to avisctl and scripts.

Protocol (one JSON object per line, UTF-8, each line at most `max_line` bytes before the newline):
    request   {"id": 7, "method": "start", "params": {}}          id: int, string or null; params optional
    reply     {"id": 7, "result": {...}}
    error     {"id": 7, "error": {"code": 1, "message": "refused: ..."}}
Error codes: -32700 parse error, -32600 invalid request, -32601 unknown method, -32602 bad params,
1 refused (illegal transition, safety, busy), 2 internal error. Replies carry the request's id; an
estop's reply can overtake earlier replies, so clients match replies by id.

Rules:
- The server validates shape, never semantics. `methods` (default: status, start, stop, estop, reset,
  release) is a whitelist answered with -32601 before the handler runs; pass methods=None to hand
  every method to the handler, which then raises RequestError(-32601, ...) itself.
- Requests run one at a time, in arrival order, from one bounded queue. "estop" is the exception
  (Klipper's M112 idea): every line is parsed as it arrives and an estop is dispatched at once, ahead
  of anything queued from any client, even while another request is in the handler. So the handler
  must accept an estop concurrently with one other call.
- A request received in full is executed even if its client then goes away (its reply is dropped);
  a partial line at disconnect is discarded and never executed.
- Abuse costs a client its connection, never the loop: lines over max_line get an error, then a
  disconnect (the reader never buffers more than about 2 x max_line); non-UTF-8, non-JSON, non-object
  JSON and bad fields get an error reply, and max_errors of them a disconnect; a client idle for
  idle_timeout_s with nothing pending is disconnected; a client beyond max_clients evicts the
  connection idle the longest (nothing pending), or, if every client has a request pending, is told
  "busy" and disconnected; a client that does not read its replies is disconnected once
  max_write_buffer bytes are waiting; a handler that does not answer within request_timeout_s gets an
  internal error.
- Nothing here raises into the event loop; nothing blocks it (no blocking I/O on the loop).
- Every command is logged once (structlog "control.request") with the peer's SO_PEERCRED pid, uid and
  gid; status queries log at debug level because `avisctl status --watch` polls twice a second.
  Rejections and disconnects of misbehaving clients log at info at most once per 10 s per kind (the
  rest at debug, with a suppressed count), so a client in a reconnect loop cannot flood the journal.
- The socket file: created under a temporary name, given `mode` and `group`, then renamed into place,
  so it never exists with looser permissions; a stale socket file is removed at start (a live one is
  an error: another daemon is listening), and the file is removed at close if it is still ours.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import grp
import json
import math
import os
import socket
import stat
import struct
import time
from collections.abc import Awaitable, Callable, Collection
from dataclasses import dataclass, field
from typing import Any

import structlog

PARSE_ERROR = -32700
INVALID_REQUEST = -32600
METHOD_NOT_FOUND = -32601
INVALID_PARAMS = -32602
REFUSED = 1
INTERNAL_ERROR = 2

DEFAULT_METHODS: frozenset[str] = frozenset({"status", "start", "stop", "estop", "reset", "release"})
ESTOP_METHOD = "estop"
QUIET_METHODS: frozenset[str] = frozenset({"status"})  # logged at debug level (polled by --watch)
_REQUEST_KEYS = frozenset({"id", "method", "params"})
_SUN_PATH_MAX = 107  # sockaddr_un.sun_path is 108 bytes including the terminating NUL
_PEERCRED = struct.Struct("3i")  # struct ucred {pid_t pid; uid_t uid; gid_t gid;}


@dataclass(frozen=True)
class PeerCred:
    """Who is on the other end of a connection (SO_PEERCRED); -1 where the kernel did not say."""

    pid: int
    uid: int
    gid: int


UNKNOWN_PEER = PeerCred(-1, -1, -1)

RequestHandler = Callable[[str, dict[str, Any], PeerCred], Awaitable[dict[str, Any]]]


class RequestError(Exception):
    """Raised by a handler to refuse a request; becomes {"error": {"code", "message"}}."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


class ControlSocketError(RuntimeError):
    """The socket file cannot be set up (missing group, live daemon, bad path); the message says why."""


def read_peer_cred(sock: Any) -> PeerCred:
    """SO_PEERCRED of a connected AF_UNIX socket (Linux), or UNKNOWN_PEER."""
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, _PEERCRED.size)
    except (OSError, AttributeError):
        return UNKNOWN_PEER
    pid, uid, gid = _PEERCRED.unpack(raw)
    return PeerCred(pid, uid, gid)


def _json_default(value: Any) -> Any:
    # numpy scalars and arrays, tuples of them: what a status dict may carry.
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, set | frozenset):
        return sorted(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _finite(value: Any) -> Any:
    """The same structure with NaN and infinities replaced by None (strict JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def encode_line(message: dict[str, Any]) -> bytes:
    """One reply line; raises TypeError for values JSON cannot carry."""
    try:
        text = json.dumps(message, separators=(",", ":"), allow_nan=False, default=_json_default)
    except ValueError:
        text = json.dumps(
            _finite(json.loads(json.dumps(message, default=_json_default))),
            separators=(",", ":"),
            allow_nan=False,
        )
    return text.encode() + b"\n"


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def error_reply(req_id: Any, code: int, message: str) -> dict[str, Any]:
    return {"id": req_id, "error": {"code": code, "message": message}}


@dataclass
class _Request:
    id: Any
    method: str
    params: dict[str, Any]
    conn: _Connection


@dataclass(eq=False)
class _Connection:
    number: int
    reader: asyncio.StreamReader
    writer: asyncio.StreamWriter
    peer: PeerCred
    pending: int = 0  # requests received and not yet answered (queued or in the handler)
    errors: int = 0
    estops: int = 0  # estops from this client in the handler right now
    last_active_s: float = field(default_factory=time.monotonic)  # last line received or reply sent
    idle: asyncio.Event = field(default_factory=asyncio.Event)
    task: asyncio.Task[None] | None = None

    def __post_init__(self) -> None:
        self.idle.set()

    def begin(self) -> None:
        self.pending += 1
        self.idle.clear()

    def done(self) -> None:
        self.pending -= 1
        if self.pending <= 0:
            self.pending = 0
            self.idle.set()


class ControlServer:
    """asyncio Unix-socket server; `handler(method, params, peer)` does the work (the Daemon's request)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        handler: RequestHandler,
        *,
        mode: int = 0o660,
        group: str | int | None = None,
        max_line: int = 4096,
        idle_timeout_s: float = 30.0,
        max_clients: int = 16,
        max_queue: int = 64,
        max_pending_per_client: int = 8,
        max_errors: int = 8,
        request_timeout_s: float = 5.0,
        max_write_buffer: int = 256 * 1024,
        close_timeout_s: float = 1.0,
        abuse_log_interval_s: float = 10.0,
        methods: Collection[str] | None = DEFAULT_METHODS,
    ) -> None:
        self.path = os.fspath(path)
        self._handler = handler
        self._mode = mode
        self._group = group
        self._max_line = max_line
        self._idle_timeout_s = idle_timeout_s
        self._max_clients = max_clients
        self._max_queue = max_queue
        self._max_pending = max_pending_per_client
        self._max_errors = max_errors
        self._request_timeout_s = request_timeout_s
        self._max_write_buffer = max_write_buffer
        self._close_timeout_s = close_timeout_s
        self._abuse_log_interval_s = abuse_log_interval_s
        self._abuse_logged_s: dict[str, float] = {}  # event -> when it was last logged at info
        self._abuse_suppressed: dict[str, int] = {}  # event -> how many were not logged since
        self._methods = None if methods is None else frozenset(methods)
        self._log = structlog.get_logger("avisd.control")
        self._server: asyncio.AbstractServer | None = None
        self._queue: asyncio.Queue[_Request] | None = None
        self._dispatcher: asyncio.Task[None] | None = None
        self._conns: set[_Connection] = set()
        self._tasks: set[asyncio.Task[Any]] = set()  # estop runs and client tasks: keep references
        self._inode: tuple[int, int] | None = None
        self._closed = False
        self._next_conn = 0
        self._stats: dict[str, int] = {
            "connections": 0,
            "rejected_clients": 0,
            "evicted_idle": 0,
            "requests": 0,
            "estops": 0,
            "protocol_errors": 0,
            "refused_busy": 0,
            "handler_errors": 0,
            "handler_timeouts": 0,
            "disconnect_idle": 0,
            "disconnect_overlong": 0,
            "disconnect_errors": 0,
            "disconnect_slow_reader": 0,
            "partial_lines": 0,
        }

    # ---------------------------------------------------------------- lifecycle

    async def start(self) -> None:
        """Create the socket file (mode, group), start serving. Raises ControlSocketError."""
        if self._server is not None:
            return
        gid = self._resolve_group()
        sock = self._bind(gid)
        try:
            self._server = await asyncio.start_unix_server(
                self._on_client, sock=sock, limit=self._max_line, backlog=self._max_clients
            )
        except OSError as exc:
            sock.close()
            self._unlink_if_ours()
            raise ControlSocketError(f"control socket {self.path}: cannot serve: {exc}") from exc
        self._queue = asyncio.Queue(maxsize=self._max_queue)
        self._dispatcher = asyncio.create_task(self._dispatch_loop(), name="control-dispatch")
        self._log.info("control.listening", path=self.path, mode=oct(self._mode), group=self._group)

    async def close(self) -> None:
        """Stop accepting, drop every client and queued request, remove the socket file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._server is not None:
            self._server.close()
        tasks: list[asyncio.Task[Any]] = []
        if self._dispatcher is not None:
            self._dispatcher.cancel()
            tasks.append(self._dispatcher)
        for conn in list(self._conns):
            conn.writer.close()
            if conn.task is not None and conn.task is not asyncio.current_task():
                conn.task.cancel()
                tasks.append(conn.task)
        for task in list(self._tasks):
            task.cancel()
            tasks.append(task)
        if tasks:
            await asyncio.wait(tasks, timeout=self._close_timeout_s)
        if self._server is not None:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._server.wait_closed(), self._close_timeout_s)
        self._unlink_if_ours()
        self._log.info("control.closed", path=self.path)

    def stats(self) -> dict[str, int]:
        out = dict(self._stats)
        out["clients"] = len(self._conns)
        out["queued"] = self._queue.qsize() if self._queue is not None else 0
        return out

    # ---------------------------------------------------------------- socket file

    def _resolve_group(self) -> int:
        if self._group is None:
            return -1
        if isinstance(self._group, int):
            return self._group
        try:
            return grp.getgrnam(self._group).gr_gid
        except KeyError:
            raise ControlSocketError(
                f"control socket {self.path}: group {self._group!r} does not exist "
                f"(create it with `groupadd {self._group}` or set [control] group)"
            ) from None

    def _bind(self, gid: int) -> socket.socket:
        tmp = self.path + ".new"
        if len(os.fsencode(tmp)) > _SUN_PATH_MAX:
            raise ControlSocketError(
                f"control socket {self.path}: path too long for a Unix socket "
                f"(at most {_SUN_PATH_MAX - 4} bytes)"
            )
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise ControlSocketError(
                f"control socket {self.path}: directory {parent} does not exist "
                "(systemd's RuntimeDirectory=avisd creates /run/avisd)"
            )
        self._remove_stale(self.path)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)  # our own leftover from a crash between bind and rename
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(tmp)
            os.chmod(tmp, self._mode)
            if gid not in (-1, os.stat(tmp).st_gid):  # chown(2) only when it changes something
                try:
                    os.chown(tmp, -1, gid)
                except PermissionError as exc:
                    raise ControlSocketError(
                        f"control socket {self.path}: cannot give it to group {self._group!r}: {exc} "
                        "(the daemon's user must be a member of that group)"
                    ) from exc
            os.rename(tmp, self.path)
            st = os.stat(self.path)
            self._inode = (st.st_dev, st.st_ino)
        except ControlSocketError:
            sock.close()
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        except OSError as exc:
            sock.close()
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise ControlSocketError(f"control socket {self.path}: {exc}") from exc
        return sock

    def _remove_stale(self, path: str) -> None:
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(st.st_mode):
            raise ControlSocketError(f"control socket {path}: exists and is not a socket; not removing it")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        probe.setblocking(False)  # connect() on a Unix socket answers at once; never wait here
        try:
            rc = probe.connect_ex(path)
        finally:
            probe.close()
        if rc in (0, errno.EAGAIN, errno.EINPROGRESS):
            raise ControlSocketError(
                f"control socket {path}: another process is listening on it (is avisd already running?)"
            )
        if rc not in (errno.ECONNREFUSED, errno.ENOENT):
            raise ControlSocketError(f"control socket {path}: cannot probe it: {os.strerror(rc)}")
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        self._log.info("control.stale_socket_removed", path=path)

    def _unlink_if_ours(self) -> None:
        if self._inode is None:
            return
        try:
            st = os.lstat(self.path)
            if (st.st_dev, st.st_ino) == self._inode:
                os.unlink(self.path)
        except FileNotFoundError:
            pass
        except OSError as exc:
            self._log.warning("control.unlink_failed", path=self.path, error=str(exc))
        self._inode = None

    # ---------------------------------------------------------------- connections

    async def _on_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        # The boundary between asyncio and us: nothing may escape into the event loop.
        conn: _Connection | None = None
        try:
            peer = read_peer_cred(writer.get_extra_info("socket"))
            self._next_conn += 1
            conn = _Connection(self._next_conn, reader, writer, peer, task=asyncio.current_task())
            if not self._closed and len(self._conns) >= self._max_clients:
                self._evict_idle()
            if self._closed or len(self._conns) >= self._max_clients:
                self._stats["rejected_clients"] += 1
                reason = "closing" if self._closed else f"busy: at most {self._max_clients} clients"
                self._abuse_log("control.rejected", reason, peer)
                self._send(conn, error_reply(None, REFUSED, reason))
                return
            self._stats["connections"] += 1
            self._conns.add(conn)
            await self._serve(conn)
        except asyncio.CancelledError:
            pass  # close() cancels clients
        except Exception:  # one catch-all at the connection boundary: log it, drop the client
            self._log.exception("control.client_crashed")
        finally:
            if conn is not None:
                self._conns.discard(conn)
            await self._close_writer(writer)

    def _evict_idle(self) -> None:
        """Make room by closing the connection idle the longest (nothing pending), if there is one.

        Without this, max_clients silent connections would lock the operator (and an estop) out until
        the idle timeout; a newcomer is the youngest, so it is the last to be evicted.
        """
        idle = [c for c in self._conns if c.pending == 0]
        if not idle:
            return
        victim = min(idle, key=lambda c: c.last_active_s)
        self._conns.discard(victim)
        self._stats["evicted_idle"] += 1
        self._abuse_log("control.evicted", "idle the longest while the client limit was reached", victim.peer)
        self._send(victim, error_reply(None, REFUSED, "closing: too many clients, idle connections go first"))
        victim.writer.close()

    async def _serve(self, conn: _Connection) -> None:
        while True:
            try:
                line = await asyncio.wait_for(conn.reader.readline(), self._idle_timeout_s)
            except TimeoutError:
                if conn.pending:
                    continue  # waiting for its answer is not idling
                self._stats["disconnect_idle"] += 1
                self._disconnect(conn, "idle", f"idle for {self._idle_timeout_s:g} s: closing")
                return
            except ValueError:  # StreamReader limit: the line is longer than max_line
                self._stats["disconnect_overlong"] += 1
                self._disconnect(
                    conn, "overlong", f"request line longer than {self._max_line} bytes: closing"
                )
                return
            except (ConnectionError, OSError):
                return  # the client vanished
            if not line:
                await self._finish_pending(conn)  # EOF: answer what we have, then close
                return
            if not line.endswith(b"\n"):
                self._stats["partial_lines"] += 1  # vanished mid-request: never execute half a line
                self._abuse_log("control.partial_line", f"{len(line)} bytes", conn.peer)
                await self._finish_pending(conn)
                return
            conn.last_active_s = time.monotonic()
            self._on_line(conn, line)
            if conn.errors >= self._max_errors:
                self._stats["disconnect_errors"] += 1
                self._disconnect(conn, "errors", f"{conn.errors} bad requests: closing")
                return
            if conn.writer.is_closing():
                return

    async def _finish_pending(self, conn: _Connection) -> None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(conn.idle.wait(), self._request_timeout_s + self._close_timeout_s)

    def _disconnect(self, conn: _Connection, reason: str, message: str) -> None:
        self._abuse_log("control.disconnect", reason, conn.peer)
        self._send(conn, error_reply(None, INVALID_REQUEST if reason != "idle" else REFUSED, message))

    async def _close_writer(self, writer: asyncio.StreamWriter) -> None:
        with contextlib.suppress(ConnectionError, OSError, TimeoutError, RuntimeError):
            if not writer.is_closing():
                await asyncio.wait_for(writer.drain(), self._close_timeout_s)
        writer.close()
        with contextlib.suppress(ConnectionError, OSError, TimeoutError, RuntimeError):
            await asyncio.wait_for(writer.wait_closed(), self._close_timeout_s)

    def _abuse_log(self, event: str, reason: str, peer: PeerCred) -> None:
        """Log a rejection or disconnect at info at most once per interval per event (a misbehaving
        client reconnecting in a loop must not flood the journal); the rest go to debug, counted."""
        now_s = time.monotonic()
        last_s = self._abuse_logged_s.get(event)
        if last_s is not None and now_s - last_s < self._abuse_log_interval_s:
            self._abuse_suppressed[event] = self._abuse_suppressed.get(event, 0) + 1
            self._log.debug(event, reason=reason, **_peer_fields(peer))
            return
        self._abuse_logged_s[event] = now_s
        suppressed = self._abuse_suppressed.pop(event, 0)
        self._log.info(event, reason=reason, suppressed_since_last=suppressed, **_peer_fields(peer))

    # ---------------------------------------------------------------- requests

    def _on_line(self, conn: _Connection, line: bytes) -> None:
        """Parse and validate one line; dispatch an estop now, queue anything else."""
        if not line.strip():
            return  # blank lines are keep-alives
        req = self._parse(conn, line)
        if req is None:
            return
        self._stats["requests"] += 1
        if req.method == ESTOP_METHOD:
            self._stats["estops"] += 1
            if conn.estops >= self._max_pending:
                # A flood of estops from one client: some are already in hand, so this one adds nothing.
                self._stats["refused_busy"] += 1
                self._send(conn, error_reply(req.id, REFUSED, "busy: estop already in progress"))
                return
            conn.begin()
            conn.estops += 1
            task = asyncio.create_task(self._run(req), name="control-estop")
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
            return
        assert self._queue is not None
        if conn.pending >= self._max_pending or self._queue.full():
            self._stats["refused_busy"] += 1
            self._send(conn, error_reply(req.id, REFUSED, "busy: too many queued requests, try again"))
            return
        conn.begin()
        self._queue.put_nowait(req)

    def _parse(self, conn: _Connection, line: bytes) -> _Request | None:
        def bad(req_id: Any, code: int, message: str) -> None:
            conn.errors += 1
            self._stats["protocol_errors"] += 1
            self._log.debug("control.bad_request", code=code, message=message, **_peer_fields(conn.peer))
            self._send(conn, error_reply(req_id, code, message))

        try:
            obj = json.loads(line.decode("utf-8"), parse_constant=_reject_constant)
        except UnicodeDecodeError:
            bad(None, PARSE_ERROR, "parse error: not UTF-8")
            return None
        except RecursionError:
            bad(None, PARSE_ERROR, "parse error: nested too deeply")
            return None
        except ValueError as exc:
            bad(None, PARSE_ERROR, f"parse error: {exc}")
            return None
        if not isinstance(obj, dict):
            bad(None, INVALID_REQUEST, f"invalid request: expected a JSON object, got {type(obj).__name__}")
            return None
        req_id = obj.get("id")
        if isinstance(req_id, bool) or not (req_id is None or isinstance(req_id, int | str)):
            bad(None, INVALID_REQUEST, "invalid request: id must be an integer, a string or null")
            return None
        unknown = sorted(set(obj) - _REQUEST_KEYS)
        if unknown:
            bad(req_id, INVALID_REQUEST, f"invalid request: unknown key {unknown[0]!r} (id, method, params)")
            return None
        method = obj.get("method")
        if not isinstance(method, str) or not method:
            bad(req_id, INVALID_REQUEST, "invalid request: method must be a non-empty string")
            return None
        params = obj.get("params", {})
        if params is None:
            params = {}
        if not isinstance(params, dict):
            bad(req_id, INVALID_PARAMS, "bad params: params must be a JSON object")
            return None
        if self._methods is not None and method not in self._methods:
            known = ", ".join(sorted(self._methods))
            bad(req_id, METHOD_NOT_FOUND, f"unknown method {method[:64]!r} (one of: {known})")
            return None
        return _Request(req_id, method, params, conn)

    async def _dispatch_loop(self) -> None:
        assert self._queue is not None
        while True:
            req = await self._queue.get()
            await self._run(req)

    async def _run(self, req: _Request) -> None:
        """Call the handler for one request and send its reply; never raises (except cancellation)."""
        started_s = time.monotonic()
        reply: dict[str, Any]
        outcome: object
        message: str | None = None
        try:
            result = await asyncio.wait_for(
                self._handler(req.method, req.params, req.conn.peer), self._request_timeout_s
            )
            if not isinstance(result, dict):
                raise TypeError(f"handler returned {type(result).__name__}, not a dict")
            reply = {"id": req.id, "result": result}
            outcome = "ok"
        except RequestError as exc:
            reply = error_reply(req.id, int(exc.code), str(exc.message))
            outcome = exc.code
            message = str(exc.message)
        except TimeoutError:
            self._stats["handler_timeouts"] += 1
            reply = error_reply(
                req.id, INTERNAL_ERROR, f"internal error: no answer within {self._request_timeout_s:g} s"
            )
            outcome = INTERNAL_ERROR
        except Exception as exc:  # the handler's bug must not take the server down
            self._stats["handler_errors"] += 1
            self._log.exception("control.handler_error", method=req.method)
            reply = error_reply(req.id, INTERNAL_ERROR, f"internal error: {type(exc).__name__}: {exc}")
            outcome = INTERNAL_ERROR
        finally:
            req.conn.done()
            if req.method == ESTOP_METHOD:
                req.conn.estops -= 1
        log = self._log.debug if req.method in QUIET_METHODS and outcome == "ok" else self._log.info
        log(
            "control.request",
            method=req.method,
            id=req.id,
            outcome=outcome,
            duration_ms=round((time.monotonic() - started_s) * 1000.0, 2),
            **({"message": message} if message is not None else {}),
            **_peer_fields(req.conn.peer),
        )
        self._send(req.conn, reply)

    def _send(self, conn: _Connection, message: dict[str, Any]) -> None:
        """Queue one reply line on the client's transport; never waits, never raises."""
        writer = conn.writer
        if writer.is_closing():
            return
        try:
            data = encode_line(message)
        except (TypeError, ValueError) as exc:
            data = encode_line(
                error_reply(
                    message.get("id"), INTERNAL_ERROR, f"internal error: unserialisable result: {exc}"
                )
            )
        conn.last_active_s = time.monotonic()
        try:
            writer.write(data)
        except (ConnectionError, OSError, RuntimeError):
            writer.close()
            return
        if writer.transport.get_write_buffer_size() > self._max_write_buffer:
            # The client does not read its replies; do not let its backlog grow in our memory.
            self._stats["disconnect_slow_reader"] += 1
            self._abuse_log("control.disconnect", "slow reader", conn.peer)
            writer.transport.abort()


def _peer_fields(peer: PeerCred) -> dict[str, int]:
    return {"peer_pid": peer.pid, "peer_uid": peer.uid, "peer_gid": peer.gid}
