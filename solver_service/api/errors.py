"""Exception handlers: every bad input is a 4xx with a field path and a plain message, never a 500.

``DocumentError`` (from shared/ and the solver's ``validate_request``) → 422
``{"detail": [{"path", "message"}]}`` (a :class:`~solver_service.limits.LimitError` may name several
fields, e.g. every factor of an over-budget cost estimate); FastAPI's own validation errors are
reshaped the same way, so a client handles one error format. Anything else is a bug: a 500
``{"detail": "internal error", "incident": "<id>"}``, the traceback in the server log under
the same id (:mod:`solver_service.jobs.incidents`); no traceback or path reaches a client.
"""

from __future__ import annotations

import logging
import sqlite3

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.requests import ClientDisconnect

from shared.documents.errors import DocumentError
from solver_service.limits import LimitError

from ..jobs.incidents import record, scrub
from ..jobs.intake import QueueFull
from ..jobs.storage import StorageFault, classify
from ..jobs.validator import ValidationIncident

log = logging.getLogger("hermite_heart.api")


def _loc(loc: tuple[object, ...] | list[object]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "$"


def install(app: FastAPI) -> None:
    @app.exception_handler(DocumentError)
    async def document_error(_: Request, exc: DocumentError) -> JSONResponse:
        items = exc.to_list() if isinstance(exc, LimitError) else [exc.to_dict()]
        for item in items:  # messages may quote client values; keep them short
            item["message"] = scrub(str(item["message"]), 500)
            item["path"] = str(item["path"])[:300]
        return JSONResponse({"detail": items}, status_code=422)

    @app.exception_handler(QueueFull)
    async def queue_full(_: Request, exc: QueueFull) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=429, headers={"Retry-After": "30"})

    @app.exception_handler(ValidationIncident)
    async def validation_incident(_: Request, exc: ValidationIncident) -> JSONResponse:
        # Logged with its traceback by the helper process under the same id.
        return JSONResponse(
            {"detail": f"internal error (incident {exc.incident})", "incident": exc.incident},
            status_code=500,
        )

    @app.exception_handler(RequestValidationError)
    async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        items = [
            {"path": _loc(e.get("loc", ()))[:300], "message": scrub(str(e.get("msg", "invalid")))}
            for e in exc.errors()
        ]
        return JSONResponse(
            {"detail": items or [{"path": "$", "message": "invalid request"}]}, status_code=422
        )

    def storage(fault: StorageFault) -> JSONResponse:
        return JSONResponse(
            {"detail": fault.message, "reason": fault.reason},
            status_code=fault.status,
            headers={"Retry-After": "60"},
        )

    @app.exception_handler(StorageFault)
    async def storage_fault(_: Request, exc: StorageFault) -> JSONResponse:
        return storage(exc)

    # OSError and SQLite errors get their own handlers (not the catch-all below): a full or
    # read-only disk is a 507/503 with a sentence, and Starlette re-raises what reaches the
    # catch-all, after which uvicorn drops the connection, resetting a client's next pooled
    # request (issue 26).
    @app.exception_handler(OSError)
    @app.exception_handler(sqlite3.Error)
    async def os_error(request: Request, exc: Exception) -> JSONResponse:
        fault = classify(exc)
        if fault is not None:
            log.warning("%s %s: %s (%s)", request.method, request.url.path, fault.reason, exc)
            return storage(fault)
        incident = record(f"{request.method} {request.url.path}", exc)
        return JSONResponse(
            {"detail": f"internal error (incident {incident})", "incident": incident}, status_code=500
        )

    @app.exception_handler(ClientDisconnect)
    async def client_gone(request: Request, _: ClientDisconnect) -> Response:
        # The client left mid-upload: nobody reads the answer, and it is no incident.
        log.info("%s %s: the client disconnected before its body was read", request.method, request.url.path)
        return Response(status_code=400)

    @app.exception_handler(Exception)
    async def unexpected(request: Request, exc: Exception) -> JSONResponse:
        # A bug, not bad input: the traceback goes to the log under an id the client can quote.
        incident = record(f"{request.method} {request.url.path}", exc)
        return JSONResponse(
            {"detail": f"internal error (incident {incident})", "incident": incident}, status_code=500
        )
