"""A pseudo-terminal pair for device emulators, optionally published at a stable symlink path.

Rules: the emulator owns both fds; it keeps the slave fd open (so a client closing and reopening the
port does not hang the pty up) and never reads it. The slave is put in raw mode before any client
opens it. `replace_link` swaps a symlink atomically (rename over it), so a client never sees a half-made
link.
"""

from __future__ import annotations

import contextlib
import os
import select
import tty


class PtyPair:
    def __init__(self) -> None:
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.slave_fd)
        os.set_blocking(self.master_fd, False)
        self.path = os.ttyname(self.slave_fd)

    def close(self) -> None:
        for fd in (self.master_fd, self.slave_fd):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master_fd = self.slave_fd = -1


def replace_link(target: str, link: str) -> None:
    tmp = f"{link}.tmp{os.getpid()}"
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
    os.symlink(target, tmp)
    os.replace(tmp, link)


def remove_link(link: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        if os.path.islink(link):
            os.unlink(link)


def write_all(fd: int, data: bytes, *, timeout_s: float = 0.05) -> bool:
    """Write every byte to a non-blocking master fd; give up (drop the rest) if the pty stays full.

    A pty holds a few KiB; with no client reading (a sensor board streaming to nobody) it fills, and an
    emulator must drop bytes then rather than block its thread.
    """
    view = memoryview(data)
    while view:
        try:
            n = os.write(fd, view)
        except BlockingIOError:
            _, writable, _ = select.select([], [fd], [], timeout_s)
            if not writable:
                return False
            continue
        view = view[n:]
    return True
