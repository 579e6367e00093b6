"""One writer per output split: an exclusive lock on ``OUT/<split>/.lock``.

The lock is an ``flock`` on that file, so the kernel drops it when its holder exits in any
way (SIGKILL included): a lock left behind by a dead process is simply taken over. The file
names its holder (pid, host, start time, command) for the message a second writer gets.
``flock`` is per host: two machines writing one split on a network file system are not
kept apart by it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from ..core.errors import DatasetError

LOCK_NAME = ".lock"


class SplitLocked(DatasetError):
    """Another process is writing the split."""


def _holder(fd: int) -> dict:
    try:
        return json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        return {}


def describe(holder: dict) -> str:
    if not holder:
        return "another render"
    return (f"another render (pid {holder.get('pid')} on {holder.get('host')}, started {holder.get('started')}: "
            f"{holder.get('command')})")


@contextlib.contextmanager
def split_lock(folder: str | Path, wait: bool = False, log: Callable[[str], None] = lambda _: None
               ) -> Iterator[Path]:
    """Hold the write lock of ``folder`` (created if missing) for the ``with`` block.

    Held by another process: :class:`SplitLocked` at once naming the holder, or with
    ``wait`` block until it is free (``log`` says who it waits for). The lock file is
    removed on release.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            if not wait:
                os.close(fd)
                raise SplitLocked(f"{describe(holder)} is writing {folder}; wait for it to finish "
                                  f"(or pass --wait to queue behind it)") from None
            log(f"waiting for {describe(holder)} to finish writing {folder}")
            fcntl.flock(fd, fcntl.LOCK_EX)
        try:   # the holder we waited for removes the file on release: lock the file that is there now
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    stale = _holder(fd)
    if stale:   # its holder died without releasing (e.g. SIGKILL): the kernel released the lock
        log(f"taking over the lock of {describe(stale)}, which is no longer running")
    me = {"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv)[:300],
          "started": time.strftime("%Y-%m-%d %H:%M:%S %z")}
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
    try:
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)
