"""One job record (:class:`Job`) as read from the job database, and the states it goes through."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from typing import Any

STATES = ("queued", "running", "succeeded", "failed", "cancelled")
ACTIVE = ("queued", "running")


@dataclass(frozen=True)
class Job:
    """One job record as read from the database."""

    id: str
    group_id: str | None
    state: str
    request_hash: str
    created: float
    started: float | None
    finished: float | None
    progress: dict[str, Any] | None
    failure: dict[str, Any] | None
    attempts: int
    note: str | None
    cancel_requested: bool
    reused_from: str | None
    parameters: dict[str, Any] | None
    seq: int
    # The job whose solve this record follows (an identical submission shares it); None: its own.
    compute_id: str | None = None

    @property
    def computation(self) -> str:
        """The id the solve runs under (files, executor): ``compute_id``, else the job's own."""
        return self.compute_id or self.id


def job_of(row: sqlite3.Row) -> Job:
    """The record of a ``jobs`` or ``job_changes`` row (JSON columns parsed)."""
    d = dict(row)
    for key in ("progress", "failure", "parameters"):
        d[key] = None if d[key] is None else json.loads(d[key])
    d["cancel_requested"] = bool(d["cancel_requested"])
    return Job(**d)
