"""The bus worker: ONE thread that runs every blocking ServoBus call, awaited with a deadline.

Rules:
- dynamixel-sdk busy-waits on the serial port, so no ServoBus method ever runs on the event loop:
  `await worker.call(fn, *args, deadline_s=...)` submits it to the single worker thread and waits
  at most `deadline_s` (None = no deadline), so a hung call costs the tick its deadline, not the loop.
- A call that misses its deadline raises `hal.errors.DeadlineExceeded` (a CommError, so the daemon
  counts it against the bus's error budget). The call keeps running in the thread, since a thread
  cannot be killed; until it returns, every further call fails fast with DeadlineExceeded
  ("busy") instead of queueing behind it, so stale goals never pile up on the bus.
- One thread, so calls never interleave on the wire. The thread is a daemon thread: a call hung in
  the kernel can never keep the process from exiting within the stop timeout.
- Magnet and sensor-board calls never block and stay on the loop; they do not come here.
- `inline=True` (virtual time only, chosen by `avisd sim`): calls run on the loop thread with no
  deadline. In virtual time the "bus" is the physics engine, which cannot hang on a wire and whose
  time does not pass while it computes; it saves two thread hand-offs per tick (about 20 % of a
  simulated tick on this 2-core machine).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import queue
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from hal.errors import DeadlineExceeded

T = TypeVar("T")

_Job = tuple[Callable[..., Any], tuple[Any, ...], "concurrent.futures.Future[Any]"]


def _name(fn: Callable[..., Any]) -> str:
    return getattr(fn, "__name__", None) or repr(fn)


def _retrieve(fut: asyncio.Future[Any]) -> None:
    # A timed-out call may still fail later; read its exception so asyncio does not warn about it.
    if not fut.cancelled():
        fut.exception()


class BusWorker:
    """A single worker thread with per-call deadlines and fail-fast while a timed-out call runs."""

    def __init__(self, name: str = "avisd-bus", *, inline: bool = False) -> None:
        self.name = name
        self.inline = inline
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        if not inline:
            self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
            self._thread.start()
        self._stuck: concurrent.futures.Future[Any] | None = None
        self._stuck_name = ""
        self._closed = False
        self.calls = 0
        self.deadline_exceeded = 0
        self.busy_refused = 0

    def _serve(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            fn, args, fut = job
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                result = fn(*args)
            except BaseException as exc:  # handed to the awaiting coroutine, never lost in the thread
                fut.set_exception(exc)
            else:
                fut.set_result(result)

    @property
    def busy(self) -> bool:
        """True while a call that missed its deadline is still running in the thread."""
        return self._stuck is not None and not self._stuck.done()

    async def call(self, fn: Callable[..., T], *args: Any, deadline_s: float | None) -> T:
        """Run fn(*args) in the worker thread; raise DeadlineExceeded after deadline_s."""
        # fn's name only on the error paths (it used to be built, repr() included, on every call).
        if self._closed:
            raise DeadlineExceeded(f"bus worker closed, {_name(fn)} not run")
        if self.busy:
            self.busy_refused += 1
            raise DeadlineExceeded(
                f"bus busy: {self._stuck_name} is still running past its deadline, {_name(fn)} not run"
            )
        self._stuck = None
        self.calls += 1
        if self.inline:
            return fn(*args)
        cf: concurrent.futures.Future[T] = concurrent.futures.Future()
        self._jobs.put((fn, args, cf))
        fut = asyncio.wrap_future(cf)
        fut.add_done_callback(_retrieve)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), deadline_s)
        except TimeoutError:
            self.deadline_exceeded += 1
            self._stuck = cf
            self._stuck_name = _name(fn)
            raise DeadlineExceeded(f"{self._stuck_name} did not finish within {deadline_s:.3f} s") from None

    def stats(self) -> dict[str, Any]:
        return {
            "calls": self.calls,
            "deadline_exceeded": self.deadline_exceeded,
            "busy_refused": self.busy_refused,
            "busy": self.busy,
            "inline": self.inline,
        }

    def close(self) -> None:
        """Stop the thread after the queued calls; never waits for a hung one."""
        if not self._closed:
            self._closed = True
            if self._thread is not None:
                self._jobs.put(None)
