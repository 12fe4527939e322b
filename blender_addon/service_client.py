"""Following one job of the solver service from Blender: a worker thread and the panel's texts.

The HTTP client itself is :class:`shared.service_client.ServiceClient` (standard library only,
the one client of the API, shared with ``tools/headless.py`` and scripts); it is re-exported
here for the add-on's modules. No bpy here: :class:`JobFollower` runs requests on its own
thread and only puts plain messages on a queue, which the modal operator drains on Blender's
main thread.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field
from typing import Any

from .shared.service_client import FINAL_STATES, ServiceClient, ServiceError, is_loopback

__all__ = [
    "FINAL_STATES",
    "JobFollower",
    "ServiceClient",
    "ServiceError",
    "describe_outcome",
    "final_message",
    "is_loopback",
    "progress_fraction",
    "progress_text",
    "shown_state",
]

ACTIVE_STATES = ("queued", "running")


def shown_state(status: dict[str, Any]) -> str:
    """The state the panel shows: ``resuming`` for an active job the service re-queued after a
    restart (``attempts`` > 0), else the service's own state (or ``reconnecting``)."""
    state = str(status.get("state", ""))
    if state in ACTIVE_STATES and int(status.get("attempts") or 0) > 0:
        return "resuming"
    return state


def progress_fraction(status: dict[str, Any], total_s: float | None = None) -> float:
    """0..1 from a status body: a beat's time over ``total_s`` (beats × cycle), else its load
    fraction; 1 when final."""
    if status.get("state") in FINAL_STATES:
        return 1.0
    prog = status.get("progress") or {}
    if total_s and isinstance(prog.get("t"), (int, float)):
        return float(min(max(prog["t"] / total_s, 0.0), 1.0))
    frac = prog.get("load_fraction")
    return float(frac) if isinstance(frac, (int, float)) else 0.0


def progress_text(status: dict[str, Any]) -> str:
    """One line for the panel: phase, beat, time in cycle, Newton iteration, cavity p/V."""
    prog = status.get("progress") or {}
    state = shown_state(status)
    if state == "reconnecting":
        return "the service does not answer; asking again (a restarted service resumes the job)"
    if state == "resuming" and status.get("state") == "queued":
        return f"resuming: {status.get('note') or 're-queued after a service restart'}"
    if "beat" in prog:
        parts = [f"beat {prog['beat']}"]
        if isinstance(prog.get("cycle_time"), (int, float)):
            parts.append(f"t {prog['cycle_time']:.3f} s")
        if prog.get("phase"):
            parts.append(str(prog["phase"]))
        if isinstance(prog.get("newton_iteration"), int):
            parts.append(f"Newton {prog['newton_iteration']}")
        for name, c in (prog.get("cavities") or {}).items():
            if isinstance(c, dict) and isinstance(c.get("p_mmHg"), (int, float)):
                v = f", {c['V_mL']:.0f} mL" if isinstance(c.get("V_mL"), (int, float)) else ""
                parts.append(f"{name.upper()} {c['p_mmHg']:.0f} mmHg{v}")
        return ", ".join(parts)
    if isinstance(prog.get("step"), int):
        text = f"{state}: step {prog['step']}"
        if isinstance(prog.get("newton_iteration"), int):
            text += f", Newton {prog['newton_iteration']}"
        return text
    return state


def describe_outcome(job_id: str, status: dict[str, Any]) -> str:
    """One line for a job that did not succeed: its state and the failure's reason, in words.

    The service's ``failure`` is a structured dict (reason, step, load fraction or time, worst
    element, incident id); a cancelled job has a ``note``. Never the raw dict.
    """
    state = status.get("state", "unknown")
    failure = status.get("failure")
    parts = [f"job {job_id[:12]} {state}"]
    if isinstance(failure, dict):
        reason = failure.get("message") or failure.get("reason")
        if reason:
            parts.append(str(reason))
        where = []
        for key, label in (
            ("step", "step"),
            ("beat", "beat"),
            ("time_s", "t (s)"),
            ("load_fraction", "load fraction"),
        ):
            if isinstance(failure.get(key), (int, float)):
                where.append(f"{label} {failure[key]:g}")
        if isinstance(failure.get("worst_element"), int) and failure["worst_element"] >= 0:
            where.append(f"worst element {failure['worst_element']}")
        if isinstance(failure.get("residual_element"), int) and failure["residual_element"] >= 0:
            where.append(f"largest residual in element {failure['residual_element']}")
        if where:
            parts.append(", ".join(where))
        if failure.get("incident"):
            parts.append(f"incident {failure['incident']}")
    elif failure:
        parts.append(str(failure))
    note = status.get("note")
    if note and not isinstance(failure, dict):
        parts.append(str(note))
    progress = status.get("progress") or {}
    if state == "cancelled" and isinstance(progress.get("load_fraction"), (int, float)):
        parts.append(f"stopped at load fraction {progress['load_fraction']:.2f}")
    return ": ".join(parts[:2]) + ("; " + "; ".join(parts[2:]) if len(parts) > 2 else "")


@dataclass
class JobFollower:
    """Submit one request (or follow the job ``job_id`` already running) on a worker thread.

    Messages on ``messages`` are ``("status", dict)``, then exactly one final message:
    ``("result", solution)`` (succeeded), ``("partial", (solution, outcome text))`` (cancelled or
    failed with converged states kept: they load like a result) or ``("error", str)``.
    ``cancel()`` asks the service to stop the job. A service that stops answering is asked again
    for ``reconnect_s`` (a restart: the job resumes there), with ``reconnecting`` statuses.
    """

    client: ServiceClient
    request_document: dict[str, Any] | None
    poll_s: float = 0.25
    reconnect_s: float = 120.0
    messages: queue.Queue = field(default_factory=queue.Queue)
    job_id: str = ""
    _cancel: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="hermite-heart-job", daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def _run(self) -> None:
        try:
            if not self.job_id:
                self.job_id = self.client.submit(self.request_document or {})
            cancel_sent = [False]

            def note(st: dict[str, Any]) -> None:
                if self._cancel.is_set() and not cancel_sent[0] and st.get("state") != "reconnecting":
                    self.client.cancel(self.job_id)
                    cancel_sent[0] = True
                self.messages.put(("status", st))

            st = self.client.wait(
                self.job_id, poll_s=self.poll_s, on_status=note, reconnect_s=self.reconnect_s
            )
            self.messages.put(final_message(self.client, self.job_id, st))
        except ServiceError as exc:
            self.messages.put(("error", str(exc)))


def final_message(client: ServiceClient, job_id: str, status: dict[str, Any]) -> tuple[str, Any]:
    """``("result", solution)``, ``("partial", (solution, text))`` or ``("error", text)`` for a
    job in a final state (see :class:`JobFollower`)."""
    if status["state"] == "succeeded":
        return "result", client.result(job_id)
    text = describe_outcome(job_id, status)
    part = client.converged_part(job_id)
    return ("error", text) if part is None else ("partial", (part, text))
