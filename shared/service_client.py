"""The one Python client of the solver service's REST API (v1), standard library only.

Used by the Blender add-on (Blender ships no HTTP library beyond :mod:`urllib`), by
``tools/headless.py`` and by scripts and tests::

    from shared.service_client import ServiceClient

    with ServiceClient("http://127.0.0.1:8000") as svc:
        job = svc.submit(request)                # a SimulationRequest or its dict
        final = svc.wait(job, on_status=print)   # polls; stream=True follows the event stream
        solution = svc.result(job)               # the solution document as a dict
        svc.download(job, "vtu", "inflation.vtu")

The API: ``POST /v1/simulations`` (simulation request) → 202 ``{id}``; ``GET /v1/simulations/{id}``
→ state, progress, failure, links; ``…/events`` (server-sent events); ``…/result`` (JSON or NPZ);
``…/partial`` (results so far, also while it runs); ``…/cycle.csv``; ``…/result.vtu`` and
``.xdmf``; ``DELETE /v1/simulations/{id}`` cancels (or deletes a finished job); ``/v1/meshes``
stores a mesh; ``/v1/sweeps`` queues a grid of requests; ``/healthz``.

Network use honours Blender's "Allow Online Access": the add-on passes
``online_access=bpy.app.online_access`` and a non-loopback URL is refused while it is off
(``../shared/docs/ecosystem.md`` §(c) "Network access"); a loopback service is always allowed.
Every failure is a :class:`ServiceError` whose ``status`` is the HTTP code (0: no reply) and
whose message is the service's own explanation (field paths included), never a traceback.
"""

from __future__ import annotations

import ipaddress
import json
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from .documents.document_files import dumps_json, loads_npz

FINAL_STATES = ("succeeded", "failed", "cancelled")
#: what :meth:`ServiceClient.download` fetches: kind -> the job's sub-resource
DOWNLOADS = {
    "json": "result",
    "npz": "result",
    "vtu": "result.vtu",
    "xdmf": "result.xdmf",
    "csv": "series.csv",
    "cycle_csv": "cycle.csv",
}
NPZ = "application/x-npz"


class ServiceError(RuntimeError):
    """The service refused a request or could not be reached.

    ``status`` is the HTTP code (0: no reply), ``detail`` the service's ``detail`` as it sent it
    (a string, or a list of ``{"path", "message"}`` for a refused document; None without one).
    """

    def __init__(self, status: int, message: str, detail: Any = None) -> None:
        super().__init__(f"HTTP {status}: {message}" if status else message)
        self.status = status
        self.detail = detail if detail is not None else message


class ServiceTimeout(ServiceError, TimeoutError):
    """:meth:`ServiceClient.wait` ran out of time (the job itself goes on)."""


def is_loopback(url: str) -> bool:
    """True for http(s) URLs on localhost / 127.0.0.0/8 / ::1."""
    host = urllib.parse.urlsplit(url).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _error(status: int, body: bytes) -> ServiceError:
    """A ServiceError from an error reply: the ``detail`` in words, field paths first."""
    try:
        detail = json.loads(body).get("detail")
    except (ValueError, AttributeError):
        return ServiceError(status, body.decode("utf-8", "replace")[:500])
    if isinstance(detail, list):
        text = "; ".join(
            f"{d.get('path', '$')}: {d.get('message', d)}" if isinstance(d, dict) else str(d) for d in detail
        )
    else:
        text = str(detail)
    return ServiceError(status, text, detail)


def _document(doc: Any) -> dict[str, Any]:
    """A document's dict (``to_dict()``) or the dict itself."""
    return cast(dict[str, Any], doc.to_dict() if hasattr(doc, "to_dict") else doc)


def _quote(job_id: str) -> str:
    return urllib.parse.quote(job_id, safe="")


@dataclass(frozen=True)
class ServiceClient:
    """Talks to one service.

    Parameters
    ----------
    base_url : str
        ``http://host:port`` of the service.
    token : str
        Bearer token (empty: none sent).
    timeout_s : float
        Seconds to wait for each reply (s); a job's own duration is bounded by :meth:`wait`.
    online_access : bool
        ``bpy.app.online_access`` in Blender (True elsewhere): when False, only loopback.
    """

    base_url: str = "http://127.0.0.1:8000"
    token: str | None = ""
    timeout_s: float = 60.0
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

    def __enter__(self) -> ServiceClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Nothing to release (every request opens its own connection); for ``with`` blocks."""

    # ------------------------------------------------------------------ transport
    def _open(
        self,
        method: str,
        path: str,
        body: Any = None,
        *,
        params: Mapping[str, str] | None = None,
        accept: str = "application/json",
        timeout_s: float | None = None,
    ) -> Any:
        """The open reply (an ``http.client.HTTPResponse``) of one request; errors as ServiceError."""
        url = self.base_url.rstrip("/") + path
        if params:
            url += "?" + urllib.parse.urlencode(params)
        data = None if body is None else dumps_json(_document(body)).encode()
        req = urllib.request.Request(url, data=data, method=method)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        req.add_header("Accept", accept)
        if self.token:
            req.add_header("Authorization", f"Bearer {self.token}")
        try:
            return urllib.request.urlopen(req, timeout=self.timeout_s if timeout_s is None else timeout_s)
        except urllib.error.HTTPError as exc:
            raise _error(exc.code, exc.read()) from None
        except (urllib.error.URLError, OSError) as exc:
            raise ServiceError(0, f"cannot reach {self.base_url}: {getattr(exc, 'reason', exc)}") from None

    def request(
        self,
        method: str,
        path: str,
        body: Any = None,
        *,
        params: Mapping[str, str] | None = None,
        accept: str = "application/json",
    ) -> tuple[int, bytes]:
        """(HTTP status, body bytes) of one request; any status ≥ 400 raises :class:`ServiceError`."""
        with self._open(method, path, body, params=params, accept=accept) as resp:
            try:
                return int(resp.status), resp.read()
            except OSError as exc:  # the reply broke off (a restart)
                raise ServiceError(0, f"{self.base_url} stopped answering: {exc}") from None

    def _json(self, method: str, path: str, body: Any = None, **params: str) -> Any:
        return json.loads(self.request(method, path, body, params=params or None)[1] or b"null")

    # ------------------------------------------------------------------ submit
    def health(self) -> dict[str, Any]:
        return cast(dict[str, Any], self._json("GET", "/healthz"))

    def upload_mesh(self, mesh: Any) -> str:
        """Store a mesh (MeshDocument or its dict); returns the id to use as ``mesh_id``."""
        return str(self._json("POST", "/v1/meshes", mesh)["id"])

    def submit(self, request: Any, *, reuse: bool = True) -> str:
        """Queue a simulation request (document or dict); returns the job id.

        ``reuse``: an identical finished request's result may be returned instead of a new solve.
        """
        return str(self._json("POST", "/v1/simulations", request, reuse=str(reuse).lower())["id"])

    def sweep(self, request: Any, grid: dict[str, list[Any]], *, reuse: bool = True) -> dict[str, Any]:
        """Queue ``request`` for every combination of ``grid`` values; returns the group status."""
        body = {"request": _document(request), "grid": grid}
        return cast(dict[str, Any], self._json("POST", "/v1/sweeps", body, reuse=str(reuse).lower()))

    # ------------------------------------------------------------------ follow
    def status(self, job_id: str) -> dict[str, Any]:
        return cast(dict[str, Any], self._json("GET", f"/v1/simulations/{_quote(job_id)}"))

    def sweep_status(self, sweep_id: str) -> dict[str, Any]:
        return cast(dict[str, Any], self._json("GET", f"/v1/sweeps/{_quote(sweep_id)}"))

    def events(self, job_id: str) -> Iterator[dict[str, Any]]:
        """Status dicts from the server-sent event stream, until the job is final."""
        for status in self._stream(job_id):
            if status is not None:
                yield status

    def _stream(self, job_id: str, timeout_s: float | None = None) -> Iterator[dict[str, Any] | None]:
        """:meth:`events`, with None for each keep-alive comment (so a wait can see its deadline).

        ``timeout_s`` bounds each read (the service sends a keep-alive every 15 s).
        """
        path = f"/v1/simulations/{_quote(job_id)}/events"
        with self._open("GET", path, accept="text/event-stream", timeout_s=timeout_s) as resp:
            event, data = "message", []
            for raw in resp:
                line = raw.decode("utf-8").rstrip("\r\n")
                if line.startswith(":"):
                    yield None
                elif line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].strip())
                elif line == "" and data:
                    if event == "status":
                        yield json.loads("\n".join(data))
                    elif event in ("end", "deleted"):
                        return
                    event, data = "message", []

    def wait(
        self,
        job_id: str,
        *,
        on_status: Callable[[dict[str, Any]], None] | None = None,
        timeout_s: float | None = None,
        poll_s: float = 0.25,
        reconnect_s: float = 0.0,
        stream: bool = False,
    ) -> dict[str, Any]:
        """Follow the job until it is final; returns its last status.

        Parameters
        ----------
        on_status : callable, optional
            Called with every status seen (``{"state": "reconnecting", …}`` while the service
            does not answer).
        timeout_s : float, optional
            Give up after this long (s) with :class:`ServiceTimeout`; None: no limit.
        poll_s : float
            Seconds between two status requests.
        reconnect_s : float
            A service that stops answering (a restart) is asked again for this long (s) since its
            last answer; the job itself resumes from its checkpoint on the restarted service.
        stream : bool
            Follow the server-sent event stream (a status per change) instead of polling; a
            broken stream falls back to polling.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s

        def expired() -> bool:
            return deadline is not None and time.monotonic() > deadline

        last: dict[str, Any] = {}
        if stream:
            try:
                for st in self._stream(job_id, timeout_s=max(self.timeout_s, 20.0)):
                    if st is not None:
                        last = st
                        if on_status is not None:
                            on_status(st)
                        if st.get("state") in FINAL_STATES:
                            return st
                    if expired():
                        break  # a job that never changes sends only keep-alives: the deadline holds
            except ServiceError as exc:
                if exc.status != 0:
                    raise
            except OSError:
                pass  # the stream broke off (a restart): poll instead
        last_answer = time.monotonic()
        while True:
            if last and expired():
                raise ServiceTimeout(
                    0, f"job {job_id} did not finish within {timeout_s:g} s (state {last.get('state')})"
                )
            try:
                st = self.status(job_id)
                last_answer = time.monotonic()
            except ServiceError as exc:
                if exc.status != 0 or time.monotonic() - last_answer > reconnect_s:
                    raise
                st = {"id": job_id, "state": "reconnecting", "note": str(exc)}
            last = st
            if on_status is not None:
                on_status(st)
            if st.get("state") in FINAL_STATES:
                return st
            time.sleep(poll_s)

    # ------------------------------------------------------------------ results
    def result(self, job_id: str, *, npz: bool = False) -> dict[str, Any]:
        """The solution document of a finished job as a plain dict (``SolutionDocument.from_dict``)."""
        path = f"/v1/simulations/{_quote(job_id)}/result"
        body = self.request("GET", path, accept=NPZ if npz else "application/json")[1]
        return loads_npz(body) if npz else cast(dict[str, Any], json.loads(body))

    def partial(self, job_id: str) -> dict[str, Any]:
        """Results so far, also while the job runs: ``source`` (result | checkpoint | none), a beat's
        ``t`` (s) and per FE chamber ``p_mmHg`` / ``V_mL`` per accepted step, ``beats`` (metrics of
        the finished beats), ``progress``."""
        return cast(dict[str, Any], self._json("GET", f"/v1/simulations/{_quote(job_id)}/partial"))

    def cycle_csv(self, job_id: str) -> str:
        """A finished beat's cycle table (CSV text: t, p, V per chamber, every compartment, flows,
        valves); HTTP 409 (ServiceError) for a static run."""
        return self.download(job_id, "cycle_csv").decode()

    def download(self, job_id: str, kind: str, path: str | Path | None = None) -> bytes:
        """Raw bytes of ``kind`` (json, npz, vtu, xdmf, csv, cycle_csv); also written to ``path`` if given."""
        if kind not in DOWNLOADS:
            raise ValueError(f"kind must be one of {sorted(DOWNLOADS)}, got {kind!r}")
        accept = NPZ if kind == "npz" else "*/*"
        blob = self.request("GET", f"/v1/simulations/{_quote(job_id)}/{DOWNLOADS[kind]}", accept=accept)[1]
        if path is not None:
            Path(path).write_bytes(blob)
        return blob

    def cancel(self, job_id: str) -> dict[str, Any] | None:
        """Cancel an active job (returns its status) or delete a finished one (returns None)."""
        code, body = self.request("DELETE", f"/v1/simulations/{_quote(job_id)}")
        return None if code == 204 or not body else cast(dict[str, Any], json.loads(body))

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
