"""Standard-library HTTP client for the solver service, and a worker thread that follows one job.

Blender ships no HTTP library beyond :mod:`urllib`, and the add-on needs nothing else. API v1
(issue 5): ``POST /v1/simulations`` (simulation request document) → 202 ``{id}``;
``GET /v1/simulations/{id}`` → state, progress, failure, ``links``; ``GET .../result`` → the
solution document; ``GET .../partial`` → results so far (a beat's PV series and finished beats'
metrics, also while it runs); ``GET .../cycle.csv`` → a beat's table per time step;
``DELETE /v1/simulations/{id}`` cancels.

Network use honours Blender's "Allow Online Access" (``bpy.app.online_access``): the caller
passes the flag, and a non-loopback URL is refused while it is off
(``../shared/docs/ecosystem.md`` §(c) "Network access"). A loopback solver is always allowed.
No bpy here: :class:`JobFollower` runs requests on its own thread and only puts plain
messages on a queue, which the modal operator drains on Blender's main thread.
"""

from __future__ import annotations

import ipaddress
import json
import queue
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from typing import Any

from .shared import document_files

FINAL_STATES = ("succeeded", "failed", "cancelled")


class ServiceError(RuntimeError):
    """The service refused a request or could not be reached; ``status`` is the HTTP code (0: no reply)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(f"HTTP {status}: {message}" if status else message)
        self.status = status


def is_loopback(url: str) -> bool:
    """True for http(s) URLs on localhost / 127.0.0.0/8 / ::1."""
    host = urllib.parse.urlsplit(url).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _error_text(body: bytes) -> str:
    try:
        detail = json.loads(body).get("detail")
    except (ValueError, AttributeError):
        return body.decode("utf-8", "replace")[:500]
    if isinstance(detail, list):
        return "; ".join(
            f"{d.get('path', '$')}: {d.get('message', d)}" if isinstance(d, dict) else str(d) for d in detail
        )
    return str(detail)


@dataclass(frozen=True)
class ServiceClient:
    """Talks to one service. ``online_access`` is ``bpy.app.online_access`` (True outside Blender)."""

    base_url: str
    token: str = ""
    timeout_s: float = 30.0
    online_access: bool = True

    def __post_init__(self) -> None:
        scheme = urllib.parse.urlsplit(self.base_url).scheme
        if scheme not in ("http", "https"):
            raise ServiceError(0, f"service URL must start with http:// or https://, got {self.base_url!r}")
        if not self.online_access and not is_loopback(self.base_url):
            raise ServiceError(
                0,
                f"{self.base_url} is not a loopback address and online access is off "
                "(Preferences > System > Network > Allow Online Access)",
            )

    def request(self, method: str, path: str, body: dict[str, Any] | None = None) -> tuple[int, bytes]:
        data = None if body is None else document_files.dumps_json(body).encode()
        req = urllib.request.Request(self.base_url.rstrip("/") + path, data=data, method=method)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        req.add_header("Accept", "application/json")
        if self.token:
            req.add_header("Authorization", f"Bearer {self.token}")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                return resp.status, resp.read()
        except urllib.error.HTTPError as exc:
            raise ServiceError(exc.code, _error_text(exc.read())) from None
        except (urllib.error.URLError, OSError) as exc:
            raise ServiceError(0, f"cannot reach {self.base_url}: {getattr(exc, 'reason', exc)}") from None

    def _json(self, method: str, path: str, body: dict[str, Any] | None = None) -> Any:
        return json.loads(self.request(method, path, body)[1] or b"null")

    def health(self) -> dict[str, Any]:
        return self._json("GET", "/healthz")

    def submit(self, request_document: dict[str, Any]) -> str:
        """Queue a simulation request; returns the job id."""
        return str(self._json("POST", "/v1/simulations", request_document)["id"])

    def status(self, job_id: str) -> dict[str, Any]:
        return self._json("GET", f"/v1/simulations/{urllib.parse.quote(job_id, safe='')}")

    def result(self, job_id: str) -> dict[str, Any]:
        """The solution document of a finished job, as a plain mapping."""
        return self._json("GET", f"/v1/simulations/{urllib.parse.quote(job_id, safe='')}/result")

    def partial(self, job_id: str) -> dict[str, Any]:
        """Results so far, also while the job runs: ``source`` (result | checkpoint | none), a beat's
        ``t`` (s) and per FE chamber ``p_mmHg`` / ``V_mL`` per accepted step, ``beats`` (metrics of
        the finished beats), ``progress``."""
        return self._json("GET", f"/v1/simulations/{urllib.parse.quote(job_id, safe='')}/partial")

    def cycle_csv(self, job_id: str) -> str:
        """A finished beat's cycle table (CSV text: t, p, V per chamber, every compartment, flows,
        valves); HTTP 409 (ServiceError) for a static run."""
        path = f"/v1/simulations/{urllib.parse.quote(job_id, safe='')}/cycle.csv"
        return self.request("GET", path)[1].decode()

    def cancel(self, job_id: str) -> None:
        self.request("DELETE", f"/v1/simulations/{urllib.parse.quote(job_id, safe='')}")

    def wait(
        self,
        job_id: str,
        poll_s: float = 0.25,
        timeout_s: float = 600.0,
        on_status: Any = None,
        reconnect_s: float = 0.0,
    ) -> dict[str, Any]:
        """Poll until the job reaches a final state; returns its last status.

        ``reconnect_s`` > 0: a service that stops answering (a restart) is asked again for that
        long since its last answer; meanwhile ``on_status`` gets ``{"state": "reconnecting"}``
        (the job itself resumes from its checkpoint on the restarted service).
        """
        deadline = time.monotonic() + timeout_s
        last_answer = time.monotonic()
        while True:
            try:
                st = self.status(job_id)
                last_answer = time.monotonic()
            except ServiceError as exc:
                if exc.status != 0 or time.monotonic() - last_answer > reconnect_s:
                    raise
                st = {"id": job_id, "state": "reconnecting", "note": str(exc)}
            if on_status is not None:
                on_status(st)
            if st.get("state") in FINAL_STATES:
                return st
            if time.monotonic() > deadline:
                raise ServiceError(
                    0, f"job {job_id} did not finish within {timeout_s:.0f} s (state {st.get('state')})"
                )
            time.sleep(poll_s)

    def converged_part(self, job_id: str) -> dict[str, Any] | None:
        """The solution document of a stopped (cancelled or failed) job, or None when it kept
        no converged state (no result, or a result without states)."""
        try:
            solution = self.result(job_id)
        except ServiceError as exc:
            if exc.status in (404, 409):
                return None
            raise
        params = solution.get("parameters") if isinstance(solution, dict) else None
        return solution if params is not None and len(params) > 0 else None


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
                self.job_id,
                poll_s=self.poll_s,
                timeout_s=float("inf"),
                on_status=note,
                reconnect_s=self.reconnect_s,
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
