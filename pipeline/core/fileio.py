"""Writing files so that a reader never sees half of one, and hashing them.

Every write goes to a hidden temp file beside the target (``.NAME.tmp``), is flushed
and fsynced, then renamed over the target (atomic on POSIX), and the folder is fsynced
so that the rename survives a crash.
"""

from __future__ import annotations

import csv
import errno
import hashlib
import io
import json
import os
import shutil
from pathlib import Path

from .errors import DiskFullError


class AtomicFile:
    """A file written under a temp name beside ``path`` and renamed over it by :meth:`commit`
    (fsynced first, and the folder after, unless ``durable=False``: for caches whose loss or
    damage after a power cut is detected and redone). :meth:`abort` removes the temp file.
    A full disk, at any point, is a :class:`DiskFullError` naming ``path``."""

    def __init__(self, path: str | Path, durable: bool = True):
        self.path, self.durable = Path(path), durable
        self.tmp = self.path.with_name(f".{self.path.name}.tmp")
        self.file = self.guard(lambda: open(self.tmp, "wb"))

    def guard(self, step):
        """Run ``step()``; on failure remove the temp file, and turn a full disk into DiskFullError."""
        try:
            return step()
        except BaseException as e:
            full = _disk_full(e)
            written = self.tmp.stat().st_size if full and self.tmp.exists() else 0
            self.abort()
            if full:
                raise DiskFullError(self.path, written, shutil.disk_usage(self.path.parent).free) from e
            raise

    def commit(self) -> Path:
        def finish():
            self.file.flush()
            if self.durable:
                os.fsync(self.file.fileno())
            self.file.close()
            os.replace(self.tmp, self.path)

        self.guard(finish)
        if self.durable:
            fsync_dir(self.path.parent)
        return self.path

    def abort(self) -> None:
        if getattr(self, "file", None) is not None and not self.file.closed:
            try:
                self.file.close()
            except OSError:   # flushing what is buffered can meet the full disk again
                pass
        self.tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, write, durable: bool = True) -> Path:
    """Call ``write(f)`` on a binary file object, then put the result at ``path`` atomically
    (:class:`AtomicFile`)."""
    af = AtomicFile(path, durable)
    af.guard(lambda: write(af.file))
    return af.commit()


def _disk_full(e: BaseException) -> bool:
    """Whether ``e`` (or what it wraps: pyarrow re-raises OSError text) says the disk is full."""
    if isinstance(e, DiskFullError):
        return False
    if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return "No space left on device" in str(e) or "Disk quota exceeded" in str(e)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write(path, lambda f: f.write(data))


def write_json(path: str | Path, obj) -> Path:
    """Atomically write JSON (sorted keys, 2-space indent, trailing newline)."""
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def write_csv(path: str | Path, header, rows) -> Path:
    """Atomically write a CSV file: one header row, then ``rows``."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return atomic_write_bytes(path, buf.getvalue().encode())


def fsync_dir(d: str | Path) -> None:
    """Make a rename durable: fsync the folder that holds it (POSIX; a no-op elsewhere)."""
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while b := f.read(chunk):
            h.update(b)
    return h.hexdigest()
