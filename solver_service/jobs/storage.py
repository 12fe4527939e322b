"""Storage faults of the data directory: a full disk or a read-only one, told apart from bugs.

Issue 26: a full or read-only data directory made a job fail on its checkpoint write, the
failure could not be recorded, and the job stayed ``running``; a submission got an opaque 500.
Here a storage fault is recognised (by ``errno`` for files, by SQLite's message for the
database) and becomes a :class:`StorageFault` carrying the status a client gets: **507
Insufficient Storage** for no space, **503 Service Unavailable** for a read-only or unwritable
directory, each with a sentence saying so. :func:`check` is the cheap check before work is
accepted or a checkpoint written: ``os.statvfs`` reports free space and the read-only mount flag
(root ignores file modes, but not a read-only mount).
"""

from __future__ import annotations

import errno
import os
import sqlite3
from pathlib import Path

NO_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
READ_ONLY = (errno.EROFS, errno.EACCES, errno.EPERM)


class StorageFault(Exception):
    """The data directory cannot take the write: ``status`` 507 (no space) or 503 (read-only)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.reason = "no space" if status == 507 else "read-only storage"


def _no_space(free: int | None = None) -> StorageFault:
    left = "" if free is None else f" ({free // 1024} KiB free)"
    return StorageFault(
        507,
        f"no space left in the service's data directory{left}; the job cannot be stored "
        "(free some space and try again)",
    )


def _read_only() -> StorageFault:
    return StorageFault(
        503, "the service's data directory is read-only or not writable; try again once it is writable"
    )


def classify(exc: BaseException) -> StorageFault | None:
    """The storage fault ``exc`` stands for, or None when it is something else (a bug).

    >>> classify(OSError(errno.ENOSPC, "No space left on device")).status
    507
    >>> classify(sqlite3.OperationalError("attempt to write a readonly database")).status
    503
    >>> classify(ValueError("x")) is None
    True
    """
    if isinstance(exc, StorageFault):
        return exc
    if isinstance(exc, sqlite3.OperationalError):
        text = str(exc).lower()
        if "full" in text:
            return _no_space()
        if "readonly" in text or "read-only" in text or "disk i/o error" in text:
            return _read_only()
        return None
    if isinstance(exc, OSError) and exc.errno is not None:
        if exc.errno in NO_SPACE:
            return _no_space()
        if exc.errno in READ_ONLY:
            return _read_only()
    return None


def check(root: str | Path, min_free_bytes: int) -> None:
    """Raise :class:`StorageFault` unless ``root`` is writable with ``min_free_bytes`` free."""
    try:
        st = os.statvfs(root)
    except OSError as exc:
        raise classify(exc) or _read_only() from None
    if st.f_flag & os.ST_RDONLY:
        raise _read_only()
    free = st.f_bavail * st.f_frsize
    if free < min_free_bytes:
        raise _no_space(free)
    if not os.access(root, os.W_OK):
        raise _read_only()


def as_os_error(fault: StorageFault) -> OSError:
    """The fault as the ``OSError`` a failed write raises (for code that handles ``OSError``)."""
    code = errno.ENOSPC if fault.status == 507 else errno.EROFS
    return OSError(code, fault.message)
