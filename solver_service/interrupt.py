"""Ctrl-C as a request to stop between steps, so that a long run keeps what converged.

Within :class:`StopOnInterrupt` the first SIGINT only sets a flag: a solver polling
``should_stop`` (``run_simulation(..., should_stop=stop.requested)``) or a client following a
service job (which then cancels it) ends at its next step and keeps its converged part; the
caller exits with :data:`EXIT_INTERRUPTED`. A second Ctrl-C raises ``KeyboardInterrupt`` at
once. Outside the block, and off the main thread, SIGINT behaves as before.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any, TextIO

EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a Ctrl-C'd command


class StopOnInterrupt:
    """Context manager: the first Ctrl-C asks to stop (``requested()``), the second interrupts."""

    def __init__(self, message: str = "", stream: TextIO | None = None) -> None:
        self.message = message or "stopping after the current step (Ctrl-C again to abort at once)"
        self.stream = stream
        self._event = threading.Event()
        self._previous: Any = None
        self._installed = False
        self._callbacks: list[Callable[[], None]] = []

    def requested(self) -> bool:
        """True once Ctrl-C was pressed (the ``should_stop`` of a solver)."""
        return self._event.is_set()

    def request(self) -> None:
        """Ask to stop, as a Ctrl-C would (for callers that stop for another reason)."""
        self._event.set()
        for callback in self._callbacks:
            callback()

    def on_request(self, callback: Callable[[], None]) -> None:
        """Also call ``callback()`` when a stop is asked (e.g. to set a worker processes' event)."""
        self._callbacks.append(callback)
        if self._event.is_set():
            callback()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self._event.is_set():
            raise KeyboardInterrupt
        print(f"\n{self.message}", file=self.stream or sys.stderr, flush=True)
        self.request()

    def __enter__(self) -> StopOnInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            self._installed = False
