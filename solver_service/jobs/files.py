"""Server-made ids and atomic file writes: the only ways the service names and writes files.

An id is 128 random bits in hex; :func:`check_id` accepts nothing else, so no text from a
client (``../``, slashes, NUL, a trailing newline) can ever become part of a path.
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path

_ID = re.compile(r"[0-9a-f]{32}")


def new_id() -> str:
    """A random 128-bit id (hex): unguessable, and safe as a file name."""
    return secrets.token_hex(16)


def check_id(value: str) -> str:
    """Return ``value`` if it is a well-formed id, else raise ``ValueError`` (never a path)."""
    if not isinstance(value, str) or not _ID.fullmatch(value):
        raise ValueError(f"malformed id {value!r}")
    return value


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file, fsync and rename (all-or-nothing).

    On any failure the temporary file is removed and the error raised again.
    """
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        # A full disk fails mid-write: no half-written temporary file is left behind (issue 26).
        try:
            tmp.unlink(missing_ok=True)
        except OSError:  # a read-only directory cannot lose it either; nothing more to do
            pass
        raise
    # The rename itself is durable only once the directory is synced (power loss, not SIGKILL).
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
