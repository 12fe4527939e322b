"""Incidents: an unexpected error gets an opaque id; the client sees the id, the log the traceback.

Nothing a client can read (an HTTP response, a job's ``failure``) carries a traceback or a
server path (issue 14): :func:`record` writes the traceback to the server log under a fresh id
and returns that id; :func:`scrub` removes file paths from a message that is shown.
"""

from __future__ import annotations

import logging
import re
import secrets
import traceback

log = logging.getLogger("hermite_heart.incident")

# An absolute POSIX path of two or more parts, a Windows drive path, or a "File "…"" frame.
# The service's own URLs (/v1/..., /healthz) are not file paths and stay readable (issue 26).
_PATH = re.compile(r"""(?:[A-Za-z]:\\|(?<![\w.])/(?!v1/))(?:[^\s'"():,]+[/\\])+[^\s'"():,]*|File "[^"]*\"""")


def new_incident() -> str:
    """An opaque id (12 hex digits) to quote in a support request; says nothing about the server."""
    return secrets.token_hex(6)


def scrub(text: str, limit: int = 300) -> str:
    """``text`` with file paths replaced by ``<path>`` and cut to ``limit`` characters.

    >>> scrub("No such file: '/srv/data/results/x.npz' (see /tmp/a/b)")
    "No such file: '<path>' (see <path>)"
    >>> scrub("no mesh with that id; use the id POST /v1/meshes returned")
    'no mesh with that id; use the id POST /v1/meshes returned'
    """
    out = _PATH.sub("<path>", text)
    return out if len(out) <= limit else out[: limit - 1] + "…"


def record(where: str, exc: BaseException, incident: str | None = None) -> str:
    """Log ``exc`` with its traceback under an incident id (new unless given); return the id."""
    incident = incident or new_incident()
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    log.error("incident %s in %s: %s: %s\n%s", incident, where, type(exc).__name__, exc, tb)
    return incident
