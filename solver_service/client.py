"""A small Python client (httpx) for scripts: submit, wait with progress, fetch results.

>>> from solver_service.client import ServiceClient          # doctest: +SKIP
>>> with ServiceClient("http://127.0.0.1:8000") as svc:      # doctest: +SKIP
...     job = svc.submit(request_dict)
...     final = svc.wait(job, progress=print)
...     solution = svc.result(job)                            # the solution document dict
...     svc.download(job, "vtu", "inflation.vtu")
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, cast

import httpx

from shared.document_files import dumps_json, loads_npz

FINAL = ("succeeded", "failed", "cancelled")
DOWNLOADS = {
    "json": "result",
    "npz": "result",
    "vtu": "result.vtu",
    "xdmf": "result.xdmf",
    "csv": "series.csv",
    "cycle_csv": "cycle.csv",
}


class ServiceError(Exception):
    """The service refused a request; ``status`` is the HTTP code, ``detail`` its explanation."""

    def __init__(self, status: int, detail: Any) -> None:
        self.status = status
        self.detail = detail
        super().__init__(f"HTTP {status}: {detail}")


def _document(doc: Any) -> dict[str, Any]:
    return cast(dict[str, Any], doc.to_dict() if hasattr(doc, "to_dict") else doc)


class ServiceClient:
    def __init__(
        self, base_url: str = "http://127.0.0.1:8000", *, token: str | None = None, timeout_s: float = 60.0
    ) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout_s)

    def __enter__(self) -> ServiceClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _check(self, r: httpx.Response) -> httpx.Response:
        if r.status_code >= 400:
            try:
                detail = r.json().get("detail", r.text)
            except (ValueError, AttributeError):
                detail = r.text
            raise ServiceError(r.status_code, detail)
        return r

    def _post(self, url: str, doc: Any, **params: Any) -> dict[str, Any]:
        body = dumps_json(_document(doc))
        r = self.http.post(url, content=body, headers={"Content-Type": "application/json"}, params=params)
        return cast(dict[str, Any], self._check(r).json())

    # ------------------------------------------------------------------ submit
    def upload_mesh(self, mesh: Any) -> str:
        """Store a mesh (MeshDocument or its dict); returns the id to use as ``mesh_id``."""
        return str(self._post("/v1/meshes", mesh)["id"])

    def submit(self, request: Any, *, reuse: bool = True) -> str:
        """Queue a simulation request (document or dict); returns the job id."""
        return str(self._post("/v1/simulations", request, reuse=str(reuse).lower())["id"])

    def sweep(self, request: Any, grid: dict[str, list[Any]], *, reuse: bool = True) -> dict[str, Any]:
        """Queue ``request`` for every combination of ``grid`` values; returns the group status."""
        return self._post(
            "/v1/sweeps", {"request": _document(request), "grid": grid}, reuse=str(reuse).lower()
        )

    # ------------------------------------------------------------------ follow
    def status(self, job_id: str) -> dict[str, Any]:
        return cast(dict[str, Any], self._check(self.http.get(f"/v1/simulations/{job_id}")).json())

    def sweep_status(self, sweep_id: str) -> dict[str, Any]:
        return cast(dict[str, Any], self._check(self.http.get(f"/v1/sweeps/{sweep_id}")).json())

    def events(self, job_id: str) -> Iterator[dict[str, Any]]:
        """Status dicts from the server-sent event stream, until the job is final."""
        for status in self._stream(job_id):
            if status is not None:
                yield status

    def _stream(self, job_id: str) -> Iterator[dict[str, Any] | None]:
        """:meth:`events`, with None for each keep-alive comment (so a wait can see its deadline)."""
        with self.http.stream("GET", f"/v1/simulations/{job_id}/events", timeout=None) as r:
            if r.status_code >= 400:
                r.read()
                self._check(r)
            event, data = "message", []
            for line in r.iter_lines():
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
        progress: Callable[[dict[str, Any]], None] | None = None,
        timeout_s: float | None = None,
    ) -> dict[str, Any]:
        """Follow the events until the job is final; returns its last status. Falls back to polling."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        last: dict[str, Any] = {}
        try:
            for status in self._stream(job_id):
                if status is not None:
                    last = status
                    if progress is not None:
                        progress(status)
                    if status["state"] in FINAL:
                        break
                if deadline is not None and time.monotonic() > deadline:
                    break  # a job that never changes sends only keep-alives: the deadline still holds
        except httpx.TransportError:
            pass  # the stream broke (server restart): poll instead
        while not last or last["state"] not in FINAL:
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {last.get('state')} after {timeout_s} s")
            try:
                last = self.status(job_id)
            except httpx.TransportError:
                time.sleep(0.5)
                continue
            if last["state"] not in FINAL:
                time.sleep(0.25)
        return last

    # ------------------------------------------------------------------ results
    def result(self, job_id: str, *, npz: bool = False) -> dict[str, Any]:
        """The solution document as a plain dict (validate with ``SolutionDocument.from_dict``)."""
        accept = "application/x-npz" if npz else "application/json"
        r = self._check(self.http.get(f"/v1/simulations/{job_id}/result", headers={"Accept": accept}))
        return loads_npz(r.content) if npz else r.json()

    def partial(self, job_id: str) -> dict[str, Any]:
        """Results so far, also while the job runs (``GET …/partial``: source, a beat's PV series, beats)."""
        return self._check(self.http.get(f"/v1/simulations/{job_id}/partial")).json()

    def download(self, job_id: str, kind: str, path: str | Path | None = None) -> bytes:
        """Raw bytes of ``kind`` (json, npz, vtu, xdmf, csv, cycle_csv); also written to ``path`` if given."""
        if kind not in DOWNLOADS:
            raise ValueError(f"kind must be one of {sorted(DOWNLOADS)}, got {kind!r}")
        headers = {"Accept": "application/x-npz"} if kind == "npz" else {}
        blob = self._check(
            self.http.get(f"/v1/simulations/{job_id}/{DOWNLOADS[kind]}", headers=headers)
        ).content
        if path is not None:
            Path(path).write_bytes(blob)
        return blob

    def cancel(self, job_id: str) -> dict[str, Any] | None:
        """Cancel an active job (returns its status) or delete a finished one (returns None)."""
        r = self._check(self.http.delete(f"/v1/simulations/{job_id}"))
        return None if r.status_code == 204 else r.json()
