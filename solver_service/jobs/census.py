"""How many jobs are queued and running, counted by a thread so that ``/healthz`` never waits.

Issue 26: under a crowd of 30 clients ``/healthz`` took 50–250 ms, nearly all of it in two
trips through the API's thread pool (its count queries and its sync route), where every trip
waits for the GIL behind the crowd's threads. A :class:`JobCensus` counts in its own thread
every ``interval_s`` and the route reads the latest count on the event loop. It still says
whether the database answers: a count older than ``stale_s`` (the thread is stuck on the
database, or has died) makes the service unhealthy.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

from .store import JobStore

log = logging.getLogger("hermite_heart.service")


@dataclass(frozen=True)
class Count:
    """One census: job counts and when they were taken (``time.monotonic()``, s)."""

    queued: int
    running: int
    at: float


class JobCensus:
    """Counts queued and running jobs in ``store`` every ``interval_s`` seconds, in a daemon thread."""

    def __init__(self, store: JobStore, interval_s: float = 0.5, stale_s: float = 10.0) -> None:
        self.store = store
        self.interval_s = interval_s
        self.stale_s = stale_s
        self._latest: Count | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="job-census", daemon=True)

    def start(self) -> JobCensus:
        self.count()  # the first count before the service answers
        self._thread.start()
        return self

    def count(self) -> Count:
        """Count now (two indexed queries) and keep the result as the latest."""
        latest = Count(self.store.count("queued"), self.store.count("running"), time.monotonic())
        self._latest = latest  # one reference assignment: readers see the old count or the new
        return latest

    def _loop(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self.count()
            except Exception as exc:  # the database is unreadable: the count goes stale
                log.warning("job census: the job database did not answer (%s)", exc)

    def latest(self) -> Count | None:
        """The latest count, or None if it is older than ``stale_s`` (or none was taken)."""
        latest = self._latest
        if latest is None or time.monotonic() - latest.at > self.stale_s:
            return None
        return latest

    def age_s(self) -> float | None:
        """Seconds since the latest count, None before the first."""
        latest = self._latest
        return None if latest is None else time.monotonic() - latest.at

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
